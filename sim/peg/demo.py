"""The screwdriver-insertion expert: over to the target hole, then down its axis.

The same ``(T, 6)`` pose vectors as :func:`~cbnirl.sim.pipe.demo.expert_tool_demo` (tip and
scaled axis), every :data:`~cbnirl.sim.tool.demo.DEMO_STEP` of the pose metric.
"""

from __future__ import annotations

import numpy as np

from cbnirl.sim.peg.world import PegWorld
from cbnirl.sim.tool.demo import DEMO_STEP
from cbnirl.sim.tool.space import interpolate


def _segment(a: np.ndarray, b: np.ndarray, weight: float) -> np.ndarray:
    """Poses from ``a`` to ``b`` (``a`` included, ``b`` not), about every ``DEMO_STEP``."""
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / DEMO_STEP)))
    return np.vstack([a[None], interpolate(a[None], b[None], n - 1, weight)[0]])


def expert_peg_demo(world: PegWorld) -> np.ndarray:
    """The expert: a free move from the start to the opening above the target hole, turning the
    tool onto the hole's axis on the way (position on the straight line, axis on the great
    circle), then the insertion down the axis to the insertion depth, co-axially. ``(T, 6)``
    pose vectors."""
    w = world.weight
    along = [world.opening, *world.guidance[2:]]  # opening, mouth, bottom; all on the axis
    parts = [_segment(world.start, world.opening, w)]
    parts += [_segment(a, b, w) for a, b in zip(along[:-1], along[1:], strict=True)]
    return np.vstack([*parts, world.goal[None]])
