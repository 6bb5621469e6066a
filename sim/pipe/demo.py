"""The clamp-passing expert for any pipe world (demonstration files of tool poses:
:mod:`cbnirl.sim.tool.demo`)."""

from __future__ import annotations

import numpy as np

from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.demo import DEMO_STEP
from cbnirl.sim.tool.space import embed, split

PRE_OPENING = 0.04  # the aligned pose this far before the opening ends the approach


def _segment(a: np.ndarray, b: np.ndarray, weight: float) -> np.ndarray:
    """Poses from ``a`` to ``b`` (``a`` included, ``b`` not), every ``DEMO_STEP``."""
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / DEMO_STEP)))
    t = np.arange(n)[:, None] / n
    p, u = split(a[None] * (1 - t) + b[None] * t, weight)
    return embed(p, u, weight)


def expert_tool_demo(world: PipeWorld) -> np.ndarray:
    """The expert: go round the pipe's end to the approach waypoint while turning the clamp
    into line with the pipe, move in front of the opening, then slide along the centre line,
    co-axially, to the far end. ``(T, 6)`` pose vectors."""
    w = world.weight
    c0, t0 = world.pipe.centerline[0], world.tangents[0]
    pre = embed(c0 - PRE_OPENING * t0, t0, w)
    slide = embed(world.pipe.centerline, world.tangents, w)
    parts = [_segment(world.start, world.approach, w), _segment(world.approach, pre, w)]
    parts += [_segment(pre, slide[0], w)]
    parts += [_segment(a, b, w) for a, b in zip(slide[:-1], slide[1:], strict=True)]
    return np.vstack([*parts, slide[-1:]])
