"""Demonstrations of tool poses: the files any tool-pose world reads, and the expert's spacing.

A demonstration file holds one pose per row, as CSV (header first) or ``.npy``:

* ``T x 5``: ``x, y, z, polar, azimuth`` (the axis in spherical angles, radians, polar from +z);
* ``T x 6``: ``x, y, z, ux, uy, uz`` (the axis as a vector of any length);
* ``T x 7``: ``x, y, z, qw, qx, qy, qz`` (the tool frame's orientation; the axis is its z).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cbnirl.sim.errors import DemoError
from cbnirl.sim.geometry import arc_length
from cbnirl.sim.plane.demos import read_demo_array
from cbnirl.sim.tool.space import embed, polar_axes, quat_axes
from cbnirl.sim.tool.world import ToolWorld

DEMO_STEP = 0.004  # metres (pose metric) between the experts' demonstration points
WIDTHS = {5: "x,y,z,polar,azimuth", 6: "x,y,z,ux,uy,uz", 7: "x,y,z,qw,qx,qy,qz"}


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


def load_tool_demo(path: str | Path, world: ToolWorld) -> np.ndarray:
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
