"""Pipes for the clamp-passing task: a centre line (polyline, metres, robot base frame) and a
radius; JSON ``{"centerline": [[x, y, z], ...], "radius": r}``; the built-ins ``straight``,
``bend90``, ``bend180`` and ``multibend``; and the paper's pipe features (Sec. 4).

Built-in bends are rounded: their centre lines sample circular arcs, so the tube swept along
them (and the capsule chain the scene builds from them) has no kinks.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.sim.arm.ur5e import UR5E_DH
from cbnirl.sim.errors import InputError, PipeError
from cbnirl.sim.geometry import nearest_on_segments, polyline_segments
from cbnirl.sim.tool.space import unit

# The UR5e's reach is 850 mm from the shoulder axis; keep the tube inside it with a margin.
REACH = 0.85
SHOULDER = np.array([0.0, 0.0, UR5E_DH.d[0]])
TABLE_TOP = 0.0  # the base sits on the table top
TABLE_CLEARANCE = 0.02
BUILTIN_PIPES = ("straight", "bend90", "bend180", "multibend")
RADIUS = 0.03


@dataclass(frozen=True, eq=False)
class Pipe:
    """A tube of ``radius`` about ``centerline (n, 3)``; its opening is ``centerline[0]``."""

    centerline: np.ndarray
    radius: float
    name: str = "pipe"
    source: str = "<pipe>"

    @property
    def length(self) -> float:
        """Length of the centre line."""
        return float(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1).sum())

    def to_dict(self) -> dict[str, Any]:
        """The JSON form, readable by :func:`pipe_from_dict`."""
        return {"name": self.name, "centerline": self.centerline.tolist(), "radius": self.radius}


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


def read_json_file(path: str | Path, error: type[InputError]) -> Any:
    """The JSON content of a pipe or pegboard file, not yet validated.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    error : type[InputError]
        The error class of what the file holds (:class:`PipeError`, ``PegboardError``).

    Raises
    ------
    InputError
        Of class ``error``, on field ``"<file>"``: no such file, or not valid JSON.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(str(path), "<file>", "no such file") from None
    except json.JSONDecodeError as exc:
        raise error(str(path), "<file>", f"not valid JSON ({exc})") from None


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


PIPE_FEATURES = ("progress", "distance_from_pipe", "centre_alignment", "relative_orientation")


def centerline_tangents(line: np.ndarray) -> np.ndarray:
    """Unit tangent ``(n, 3)`` at every centre-line point (mean of the adjacent segments)."""
    seg = unit(np.diff(np.asarray(line, float), axis=0))
    return unit(np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]]))


def local_tangents(line: np.ndarray, segment: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The centre line's direction ``(n, 3)`` at fraction ``t`` of ``segment``: its two end
    points' tangents (:func:`centerline_tangents`) blended linearly, normalised.

    Continuous along the line. A segment's own direction is not: the built-in bends sample an
    arc every 8 degrees, so the relative orientation measured against segment directions jumped
    by up to 0.14 rad where the nearest segment changed, more than a learned band's zeta (0.1
    rad), and an SQP waypoint across such a switch could not be linearised (measured: multibend
    legs stalled at the penalty limit on it)."""
    vt = centerline_tangents(line)
    t = np.asarray(t, float)[:, None]
    blend = (1.0 - t) * vt[segment] + t * vt[segment + 1]
    return blend / np.linalg.norm(blend, axis=1, keepdims=True)


def pipe_features(pipe: Pipe, positions: np.ndarray, axes: np.ndarray, start: np.ndarray):
    """The paper's pipe features (Sec. 4) of clamp poses; collision comes from the scene.

    Parameters
    ----------
    pipe : Pipe
    positions : numpy.ndarray
        (n, 3) clamp centres.
    axes : numpy.ndarray
        (n, 3) clamp axes (any length; the ring is symmetric, so u and -u are the same pose).
    start : numpy.ndarray
        (3,) the task's start position ``s_0``.

    Returns
    -------
    numpy.ndarray
        (n, 4): progress (arc length of the nearest centre-line point over the pipe length, 0
        at the opening, 1 at the far end), distance from the pipe (``d(s, s_pipe) / (d(s_pipe,
        s_0) + d(s_pipe, s))`` with ``s_pipe`` the opening), centre alignment (distance to the
        centre line, metres) and relative orientation (angle between the axis and the local
        centre-line direction, radians in [0, pi/2]; the direction is continuous along the
        line: :func:`local_tangents`).
    """
    p = np.atleast_2d(np.asarray(positions, float))
    u = np.atleast_2d(np.asarray(axes, float))
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    segs = polyline_segments(pipe.centerline)
    near = nearest_on_segments(p, segs)
    seg_len = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1)
    before = np.concatenate([[0.0], np.cumsum(seg_len)])[near.segment]
    into = np.linalg.norm(near.point - segs[near.segment, 0], axis=1)  # along the segment
    along = before + into
    t = np.clip(into / np.maximum(seg_len[near.segment], 1e-300), 0.0, 1.0)
    tangent = local_tangents(pipe.centerline, near.segment, t)
    cos = np.clip(np.abs(np.einsum("ij,ij->i", u, tangent)), 0.0, 1.0)
    opening = pipe.centerline[0]
    d_open = np.linalg.norm(p - opening, axis=1)
    d_start = float(np.linalg.norm(opening - np.asarray(start, float)))
    dist = d_open / np.maximum(d_start + d_open, 1e-12)
    return np.stack([along / pipe.length, dist, near.distance, np.arccos(cos)], axis=1)
