"""Pipes for the clamp-passing task: a centre line (polyline, metres, robot base frame) and a
radius (:class:`~cbnirl.sim.tool.centerline.Pipe`, whose features are the paper's pipe features,
Sec. 4); JSON ``{"centerline": [[x, y, z], ...], "radius": r}``, its validation, and the
built-ins ``straight``, ``bend90``, ``bend180`` and ``multibend``.

Built-in bends are rounded: their centre lines sample circular arcs, so the tube swept along
them (and the capsule chain the scene builds from them) has no kinks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.sim.arm.ur5e import UR5E_DH
from cbnirl.sim.errors import PipeError
from cbnirl.sim.registry import world_kind
from cbnirl.sim.tool.centerline import Pipe
from cbnirl.sim.tool.world import TABLE_CLEARANCE, TABLE_TOP, read_json_file

# The UR5e's reach is 850 mm from the shoulder axis; keep the tube inside it with a margin.
REACH = 0.85
SHOULDER = np.array([0.0, 0.0, UR5E_DH.d[0]])
BUILTIN_PIPES = world_kind("pipe").builtins  # their centre lines: CORNERS
RADIUS = 0.03


def _points(value: Any, source: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PipeError(source, "centerline", "expected a list of [x, y, z] numbers") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PipeError(
            source, "centerline", f"expected a list of [x, y, z], got shape {arr.shape}"
        )
    if len(arr) < 2:
        raise PipeError(source, "centerline", f"needs at least 2 points, got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise PipeError(source, "centerline", "contains NaN or infinity")
    if np.any(np.linalg.norm(np.diff(arr, axis=0), axis=1) < 1e-9):
        raise PipeError(source, "centerline", "has two consecutive identical points")
    return arr


def _radius(value: Any, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PipeError(source, "radius", f"expected a positive number, got {value!r}")
    if value <= 0:
        raise PipeError(source, "radius", f"must be positive, got {value}")
    return float(value)


def _check_placement(line: np.ndarray, radius: float, source: str) -> None:
    far = np.linalg.norm(line - SHOULDER, axis=1) + radius
    if far.max() > REACH:
        i = int(np.argmax(far))
        raise PipeError(
            source,
            f"centerline[{i}]",
            f"out of the arm's reach: {far[i]:.3f} m from the shoulder (at most {REACH} m)",
        )
    low = line[:, 2] - radius
    if low.min() < TABLE_TOP + TABLE_CLEARANCE:
        i = int(np.argmin(low))
        raise PipeError(
            source,
            f"centerline[{i}]",
            f"the tube reaches z = {low[i]:.3f} m and intersects the table (top at {TABLE_TOP}, "
            f"keep {TABLE_CLEARANCE} m above it)",
        )


def pipe_from_dict(data: Any, source: str = "<dict>") -> Pipe:
    """Validate a pipe's JSON form.

    Raises
    ------
    PipeError
        Naming the source and the field: a missing or malformed field, fewer than 2 centre-line
        points, a non-positive radius, a tube out of the arm's reach or through the table.
    """
    if not isinstance(data, dict):
        raise PipeError(source, "<root>", f"expected a JSON object, got {type(data).__name__}")
    for key in ("centerline", "radius"):
        if key not in data:
            raise PipeError(source, key, "missing (a pipe is {'centerline': [...], 'radius': r})")
    unknown = set(data) - {"centerline", "radius", "name"}
    if unknown:
        raise PipeError(
            source, sorted(unknown)[0], "unknown field (expected centerline, radius, name)"
        )
    line, radius = _points(data["centerline"], source), _radius(data["radius"], source)
    _check_placement(line, radius, source)
    return Pipe(line, radius, str(data.get("name", Path(source).stem)), source)


def read_pipe_file(path: str | Path) -> Pipe:
    """Read and validate a pipe JSON file."""
    return pipe_from_dict(read_json_file(path, PipeError), str(Path(path)))


def _slerp(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """``n`` vectors from ``a`` to ``b`` (same length) along the great circle between them."""
    cos = np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0)
    omega = np.arccos(cos)
    t = np.linspace(0.0, 1.0, n)[:, None]
    if omega < 1e-9:
        return a + t * (b - a)
    return (np.sin((1 - t) * omega) * a + np.sin(t * omega) * b) / np.sin(omega)


def rounded_polyline(corners: np.ndarray, radius: float, per_bend: int = 12) -> np.ndarray:
    """The polyline through ``corners (k, 3)`` with every interior corner replaced by a circular
    arc of ``radius`` tangent to both legs (a fillet), sampled at ``per_bend`` points."""
    corners = np.asarray(corners, float)
    out = [corners[0]]
    for prev, here, nxt in zip(corners[:-2], corners[1:-1], corners[2:], strict=True):
        d1 = (here - prev) / np.linalg.norm(here - prev)
        d2 = (nxt - here) / np.linalg.norm(nxt - here)
        turn = np.arccos(np.clip(np.dot(d1, d2), -1.0, 1.0))
        if turn < 1e-6:
            out.append(here)
            continue
        t = radius * np.tan(turn / 2)  # tangent length: where the arc meets each leg
        a, b = here - t * d1, here + t * d2
        bisector = (d2 - d1) / np.linalg.norm(d2 - d1)
        centre = here + bisector * radius / np.cos(turn / 2)
        out.extend(centre + _slerp(a - centre, b - centre, per_bend))
    out.append(corners[-1])
    return np.asarray(out)


CORNERS = {
    "straight": [[0.45, -0.2, 0.25], [0.45, 0.2, 0.25]],
    "bend90": [[0.35, -0.2, 0.25], [0.35, 0.15, 0.25], [0.6, 0.15, 0.25]],
    "bend180": [[0.35, -0.15, 0.25], [0.35, 0.2, 0.25], [0.55, 0.2, 0.25], [0.55, -0.15, 0.25]],
    # Several bends in 3D: along +y, up and across, along +x, then up.
    "multibend": [
        [0.4, -0.2, 0.22], [0.4, 0.0, 0.22], [0.4, 0.1, 0.35], [0.55, 0.2, 0.35],
        [0.55, 0.2, 0.5],
    ],
}  # fmt: skip
BEND_RADIUS = 0.08


def _builtin_line(name: str) -> np.ndarray:
    if name not in CORNERS:
        raise PipeError(
            name, "name", f"unknown built-in pipe; choose one of {', '.join(BUILTIN_PIPES)}"
        )
    return rounded_polyline(np.asarray(CORNERS[name]), BEND_RADIUS)


def builtin_pipe(name: str) -> Pipe:
    """One of :data:`BUILTIN_PIPES`, validated like a file."""
    line = _builtin_line(name)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(line, axis=0), axis=1) > 1e-9])
    return pipe_from_dict({"name": name, "centerline": line[keep].tolist(), "radius": RADIUS}, name)


def load_pipe(spec: str | Path) -> Pipe:
    """A built-in name or the path of a pipe JSON file."""
    if str(spec) in BUILTIN_PIPES:
        return builtin_pipe(str(spec))
    if Path(spec).suffix.lower() != ".json" and not Path(spec).exists():
        raise PipeError(
            str(spec), "<name>", f"not a built-in pipe ({', '.join(BUILTIN_PIPES)}) or a JSON file"
        )
    return read_pipe_file(spec)
