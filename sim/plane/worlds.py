"""2D worlds: the JSON format, its validation, and geometry queries.

A world file is ``{"type": "passage" | "walls", "bounds": [xmin, ymin, xmax, ymax],
"walls": [[[x, y], ...], ...], "start": [x, y], "goal": [x, y]}`` with optional
``"wall_width"`` (collision thickness, default 1.0), ``"waypoints"`` (guidance path points between
start and goal), ``"demo"`` (an embedded expert demonstration) and ``"name"``.
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as MplPath

from cbnirl.sim.errors import WorldError
from cbnirl.sim.geometry import SegmentIndex, nearest_on_segments, polyline_segments

REQUIRED = ("type", "bounds", "walls", "start", "goal")
OPTIONAL = ("wall_width", "waypoints", "demo", "name", "params")
KINDS = ("passage", "walls")


@dataclass(frozen=True, eq=False)
class World:
    """A validated 2D world. Build it with :func:`world_from_dict` or :func:`load_world`.

    Its ``kind`` is ``"passage"`` or ``"walls"`` (the kind of world ``"plane"`` of
    :mod:`cbnirl.sim.registry`); it answers :class:`cbnirl.sim.registry.World`.
    """

    kind: str
    bounds: np.ndarray  # (4,) xmin, ymin, xmax, ymax
    walls: tuple[np.ndarray, ...]  # each (P, 2), an open polyline
    start: np.ndarray  # (2,)
    goal: np.ndarray  # (2,)
    wall_width: float = 1.0
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    demo: np.ndarray | None = None  # (T, 2) embedded expert demonstration
    name: str = "world"
    params: dict[str, float] = field(default_factory=dict)
    source: str = "<dict>"

    @cached_property
    def segments(self) -> np.ndarray:
        """All wall segments ``(m, 2, 2)``."""
        return np.concatenate([polyline_segments(w) for w in self.walls], axis=0)

    @cached_property
    def segment_index(self) -> SegmentIndex:
        """Spatial index of the wall segments for fast crossing tests."""
        return SegmentIndex(self.segments)

    @property
    def n_walls(self) -> int:
        """Number of wall polylines."""
        return len(self.walls)

    def wall_nearest(self, points: np.ndarray, wall: int) -> tuple[np.ndarray, np.ndarray]:
        """Distance ``(n,)`` to wall ``wall`` and the nearest point on it ``(n, 2)``."""
        near = nearest_on_segments(points, polyline_segments(self.walls[wall]))
        return near.distance, near.point

    def wall_distances(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to each wall, ``(n, n_walls)``."""
        return np.stack([self.wall_nearest(points, j)[0] for j in range(self.n_walls)], axis=1)

    def nearest_wall_point(self, points: np.ndarray) -> np.ndarray:
        """The nearest point on any wall, ``(n, 2)``."""
        return nearest_on_segments(points, self.segments).point

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest wall surface (negative inside a wall), ``(n,)``."""
        return nearest_on_segments(points, self.segments).distance - 0.5 * self.wall_width

    def in_collision(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies inside a wall's thickness, ``(n,)`` bool."""
        return self.clearance(points) < 0.0

    def in_bounds(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies inside the world's bounds, ``(n,)`` bool."""
        p = np.atleast_2d(points)
        lo, hi = self.bounds[:2], self.bounds[2:]
        return np.all((p >= lo) & (p <= hi), axis=1)

    def inside_passage(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies between a passage's walls (in the polygon they close), ``(n,)``.

        A ``walls`` world has no inside: all True.
        """
        p = np.atleast_2d(points)
        if self.kind != "passage":
            return np.ones(len(p), dtype=bool)
        left, right = self.walls
        outline = MplPath(np.vstack([left, right[::-1]]), closed=False)
        return outline.contains_points(p)

    def blocked(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Whether each straight move ``p0[i] -> p1[i]`` touches a wall's centre line, ``(n,)``."""
        return self.segment_index.crosses(p0, p1)

    @property
    def guidance(self) -> np.ndarray:
        """The guidance path: start, waypoints, goal, ``(W + 2, 2)``."""
        return np.vstack([self.start, self.waypoints, self.goal])

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of :meth:`features`' columns (:func:`cbnirl.sim.plane.features.feature_names`)."""
        from cbnirl.sim.plane.features import feature_names  # that module imports this one

        return feature_names(self)

    def features(self, points: np.ndarray) -> np.ndarray:
        """Feature matrix ``(n, K)`` of ``points (n, 2)``
        (:func:`cbnirl.sim.plane.features.features`)."""
        from cbnirl.sim.plane.features import features

        return features(self, points)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form, readable by :func:`world_from_dict`."""
        out: dict[str, Any] = {
            "name": self.name,
            "type": self.kind,
            "bounds": self.bounds.tolist(),
            "walls": [w.tolist() for w in self.walls],
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "wall_width": self.wall_width,
        }
        if len(self.waypoints):
            out["waypoints"] = self.waypoints.tolist()
        if self.demo is not None:
            out["demo"] = self.demo.tolist()
        if self.params:
            out["params"] = dict(self.params)
        return out


def _number(value: Any, source: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WorldError(source, name, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise WorldError(source, name, f"expected a finite number, got {value!r}")
    return float(value)


def _points(value: Any, source: str, name: str, min_len: int = 1) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) < min_len:
        raise WorldError(source, name, f"expected a list of at least {min_len} [x, y] points")
    rows = []
    for i, p in enumerate(value):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise WorldError(source, f"{name}[{i}]", f"expected a point [x, y], got {p!r}")
        rows.append([_number(c, source, f"{name}[{i}]") for c in p])
    return np.asarray(rows, dtype=float)


def _point(value: Any, source: str, name: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise WorldError(source, name, f"expected a point [x, y], got {value!r}")
    return np.array([_number(c, source, name) for c in value])


def _params(value: Any, source: str) -> dict[str, float]:
    if not isinstance(value, dict):
        raise WorldError(source, "params", f"expected an object of numbers, got {value!r}")
    return {str(k): _number(v, source, f"params.{k}") for k, v in value.items()}


def _check_fields(data: dict[str, Any], source: str) -> None:
    known = REQUIRED + OPTIONAL
    for key in data:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = (
                f"; did you mean '{close[0]}'?" if close else f"; known fields: {', '.join(known)}"
            )
            raise WorldError(source, key, f"unknown field{hint}")
    for key in REQUIRED:
        if key not in data:
            raise WorldError(source, key, "required field is missing")


def _bounds(value: Any, source: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise WorldError(source, "bounds", f"expected [xmin, ymin, xmax, ymax], got {value!r}")
    b = np.array([_number(v, source, "bounds") for v in value])
    if not (b[0] < b[2] and b[1] < b[3]):
        raise WorldError(
            source, "bounds", f"expected xmin < xmax and ymin < ymax, got {b.tolist()}"
        )
    return b


def _walls(value: Any, kind: str, source: str) -> tuple[np.ndarray, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise WorldError(source, "walls", "expected a non-empty list of polylines")
    if kind == "passage" and len(value) != 2:
        raise WorldError(
            source, "walls", f"a passage has exactly two walls (left, right), got {len(value)}"
        )
    walls = tuple(_points(w, source, f"walls[{i}]", min_len=2) for i, w in enumerate(value))
    for i, w in enumerate(walls):
        if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) == 0):
            raise WorldError(source, f"walls[{i}]", "consecutive points must differ")
    return walls


def _place(world: World, point: np.ndarray, name: str) -> None:
    if not world.in_bounds(point[None])[0]:
        raise WorldError(
            world.source, name, f"{point.tolist()} lies outside bounds {world.bounds.tolist()}"
        )
    if world.in_collision(point[None])[0]:
        raise WorldError(world.source, name, f"{point.tolist()} lies inside a wall")


def world_from_dict(data: Any, source: str = "<dict>") -> World:
    """Validate a world's JSON form and build the :class:`World`.

    Raises
    ------
    WorldError
        Naming ``source`` and the offending field.
    """
    if not isinstance(data, dict):
        raise WorldError(source, "<top level>", "expected a JSON object")
    _check_fields(data, source)
    kind = data["type"]
    if kind not in KINDS:
        raise WorldError(source, "type", f"expected one of {KINDS}, got {kind!r}")
    width = _number(data.get("wall_width", 1.0), source, "wall_width")
    if width <= 0:
        raise WorldError(source, "wall_width", f"expected a positive number, got {width}")
    world = World(
        kind=kind,
        bounds=_bounds(data["bounds"], source),
        walls=_walls(data["walls"], kind, source),
        start=_point(data["start"], source, "start"),
        goal=_point(data["goal"], source, "goal"),
        wall_width=width,
        waypoints=_points(data["waypoints"], source, "waypoints")
        if "waypoints" in data
        else np.zeros((0, 2)),
        demo=_points(data["demo"], source, "demo", min_len=2) if "demo" in data else None,
        name=str(data.get("name", Path(source).stem if source.endswith(".json") else source)),
        params=_params(data.get("params", {}), source),
        source=source,
    )
    _place(world, world.start, "start")
    _place(world, world.goal, "goal")
    if np.linalg.norm(world.goal - world.start) < 1e-9:
        raise WorldError(source, "goal", "start and goal must differ")
    for i, p in enumerate(world.waypoints):
        _place(world, p, f"waypoints[{i}]")
    if world.demo is not None and not np.all(world.in_bounds(world.demo)):
        raise WorldError(source, "demo", "every demonstration point must lie inside bounds")
    return world


def read_world_file(path: str | Path) -> World:
    """Read and validate a world JSON file."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise WorldError(source, "<file>", "no such file") from None
    except UnicodeDecodeError:
        raise WorldError(source, "<file>", "not a UTF-8 text file") from None
    except OSError as exc:
        raise WorldError(source, "<file>", f"cannot read: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WorldError(
            source, "<json>", f"invalid JSON at line {exc.lineno}: {exc.msg}"
        ) from None
    return world_from_dict(data, source)
