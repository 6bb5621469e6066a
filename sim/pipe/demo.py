"""Clamp-passing demonstrations: the expert for any pipe world, and tool-pose files.

A demonstration file holds one pose per row, as CSV (header first) or ``.npy``:

* ``T x 5``: ``x, y, z, polar, azimuth`` (the axis in spherical angles, radians, polar from +z);
* ``T x 6``: ``x, y, z, ux, uy, uz`` (the axis as a vector of any length);
* ``T x 7``: ``x, y, z, qw, qx, qy, qz`` (the clamp frame's orientation; the axis is its z).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cbnirl.sim.errors import DemoError
from cbnirl.sim.geometry import arc_length
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.plane.demos import read_demo_array
from cbnirl.sim.tool.space import embed, polar_axes, quat_axes, split

PRE_OPENING = 0.04  # the aligned pose this far before the opening ends the approach
DEMO_STEP = 0.004  # metres (pose metric) between demonstration points
WIDTHS = {5: "x,y,z,polar,azimuth", 6: "x,y,z,ux,uy,uz", 7: "x,y,z,qw,qx,qy,qz"}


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


def tool_poses(array: np.ndarray, weight: float, source: str = "demo") -> np.ndarray:
    """Pose vectors ``(T, 6)`` of a ``T x 5``, ``T x 6`` or ``T x 7`` array."""
    a = np.asarray(array, float)
    if a.ndim != 2 or a.shape[1] not in WIDTHS:
        widths = "; ".join(f"T x {k} ({v})" for k, v in WIDTHS.items())
        raise DemoError(source, "<shape>", f"expected {widths}; got shape {a.shape}")
    if a.shape[1] == 5:
        axes = polar_axes(a[:, 3], a[:, 4])
    elif a.shape[1] == 6:
        axes = a[:, 3:]
    else:
        axes = quat_axes(a[:, 3:])
    norm = np.linalg.norm(a[:, 3:], axis=1)
    if a.shape[1] > 5 and (norm < 1e-9).any():
        row = int(np.argmax(norm < 1e-9))
        raise DemoError(source, f"row {row}", "zero axis or quaternion")
    return embed(a[:, :3], axes, weight)


def load_tool_demo(path: str | Path, world: PipeWorld) -> np.ndarray:
    """Read a demonstration file as pose vectors ``(T, 6)``.

    Raises
    ------
    DemoError
        Naming the file: unreadable, wrong width, fewer than 2 poses, NaN, or poses that do not
        move.
    """
    source = str(path)
    poses = tool_poses(read_demo_array(path), world.weight, source)
    if len(poses) < 2:
        raise DemoError(source, "<shape>", f"expected at least 2 poses, got {len(poses)}")
    if arc_length(poses)[-1] < 1e-6:
        raise DemoError(source, "<rows>", "the poses do not move")
    return poses
