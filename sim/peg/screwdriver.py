"""The screwdriver of the insertion task: a thin shaft, the only part that can touch the board.

A tool pose ``[p, w u]`` (:mod:`cbnirl.sim.tool.space`) places the screwdriver with its tip at
``p`` and its axis ``u`` pointing from the handle towards the tip, so inserting means moving
along ``u``. The shaft is a capsule of radius :data:`SHAFT_RADIUS` whose surface spans exactly
:data:`SHAFT_LENGTH` back from the tip: its core segment runs from ``p - (L - r) u`` to
``p - r u``, so the rounded end touches the tip point. The handle sits beyond the shaft, more
than 10 cm from the tip, and never comes near the board in this task, so it is not modelled.
"""

from __future__ import annotations

import numpy as np

from cbnirl.sim.tool.space import unit

SHAFT_RADIUS = 0.004  # metres
SHAFT_LENGTH = 0.12  # metres from the tip back along the axis


def shaft_segments(tips: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The capsule core's end points ``(n, 3)`` each: the far (handle) end and the near (tip) end.

    Parameters
    ----------
    tips : numpy.ndarray
        (n, 3) tip positions.
    axes : numpy.ndarray
        (n, 3) tool axes (any length), from the handle towards the tip.
    """
    p = np.atleast_2d(np.asarray(tips, float))
    u = unit(np.atleast_2d(np.asarray(axes, float)))
    return p - (SHAFT_LENGTH - SHAFT_RADIUS) * u, p - SHAFT_RADIUS * u


def shaft_geom(prefix: str = "shaft") -> str:
    """The shaft's MJCF geoms in a body whose origin is the tip and whose z axis is the tool
    axis (the handle lies towards -z): a cylinder and a sphere at each end, exactly a capsule.

    Not a MuJoCo capsule: its capsule-box test misses deep overlaps (a capsule whose centre is
    inside a thin box), and a shaft poking through the board is exactly such a case.
    Cylinder-box goes through the general convex solver and sphere-box is exact; the contacts
    are held against the exact distance in tests/sim/peg/test_board.py.
    """
    far, near = -(SHAFT_LENGTH - SHAFT_RADIUS), -SHAFT_RADIUS
    r = f"{SHAFT_RADIUS:.9g}"
    common = 'contype="1" conaffinity="0" rgba="0.2 0.3 0.8 1"'
    return (
        f'<geom name="{prefix}" type="cylinder" size="{r}" fromto="0 0 {far:.9g} 0 0 {near:.9g}" '
        f"{common}/>"
        f'<geom name="{prefix}_far" type="sphere" size="{r}" pos="0 0 {far:.9g}" {common}/>'
        f'<geom name="{prefix}_tip" type="sphere" size="{r}" pos="0 0 {near:.9g}" {common}/>'
    )
