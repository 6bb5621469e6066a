"""The clamp (a ring the pipe passes through) and its collision check against a pipe in MuJoCo.

The ring lies in the plane normal to its axis: ``CLAMP_SEGMENTS`` capsules on a circle of
``CLAMP_RADIUS`` (tube radius ``CLAMP_TUBE``), so a pipe of radius r passes through it with a
clearance of ``CLAMP_RADIUS - CLAMP_TUBE - r`` (2 cm for the built-in pipes). The pipe is a
chain of capsules along its centre line. :class:`ClampPipeScene` (the one mutable class of this
scene) moves a free-floating clamp to tool poses and reports contacts: a
:class:`~cbnirl.sim.tool.scene.FreeToolScene`, as the screwdriver's scene
(:class:`~cbnirl.sim.peg.scene.ShaftBoardScene`) is.
"""

from __future__ import annotations

import numpy as np

from cbnirl.sim.tool.centerline import Pipe
from cbnirl.sim.tool.scene import FreeToolScene, free_tool_mjcf

CLAMP_RADIUS = 0.058
CLAMP_TUBE = 0.008
CLAMP_SEGMENTS = 16


def ring_segments() -> np.ndarray:
    """The ring's capsule end points ``(CLAMP_SEGMENTS, 2, 3)`` in the clamp frame (z = axis)."""
    ang = np.linspace(0.0, 2 * np.pi, CLAMP_SEGMENTS + 1)
    pts = CLAMP_RADIUS * np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    return np.stack([pts[:-1], pts[1:]], axis=1)


def clamp_geoms(prefix: str = "clamp") -> str:
    """The ring's capsules, in a body whose z axis is the clamp axis."""
    return "".join(
        f'<geom name="{prefix}{i}" type="capsule" size="{CLAMP_TUBE}" contype="1" '
        f'conaffinity="0" fromto="{" ".join(f"{v:.9g}" for v in (*a, *b))}" rgba="0.9 0.5 0.1 1"/>'
        for i, (a, b) in enumerate(ring_segments())
    )


def pipe_geoms(pipe: Pipe) -> str:
    """The pipe as capsules along its centre line (round joints: the bends stay smooth)."""
    line = pipe.centerline
    return "".join(
        f'<geom name="pipe{i}" type="capsule" size="{pipe.radius:.9g}" contype="0" '
        f'conaffinity="1" fromto="{" ".join(f"{v:.9g}" for v in (*a, *b))}" rgba="0.5 0.5 0.55 1"/>'
        for i, (a, b) in enumerate(zip(line[:-1], line[1:], strict=True))
    )


def clamp_pipe_mjcf(pipe: Pipe) -> str:
    """A scene with the pipe and a free-floating clamp (:func:`free_tool_mjcf`)."""
    return free_tool_mjcf("clamp_pipe", pipe_geoms(pipe), "clamp", clamp_geoms())


class ClampPipeScene(FreeToolScene):
    """Collision checks of clamp poses (position, axis) against one pipe."""

    def __init__(self, pipe: Pipe) -> None:
        self.pipe = pipe
        super().__init__(clamp_pipe_mjcf(pipe))
