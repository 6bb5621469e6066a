"""Pegboards for the screwdriver-insertion task: a rectangular board with square through holes,
placed by a pose; JSON form, validation, the built-ins ``train`` and ``test``, and the board as
boxes (exact geometry for MuJoCo and for the analytic distance).

The board frame: origin at the board's centre (half-way through its thickness), z the unit
``normal`` out of the top surface, x the in-plane ``x_axis`` (made orthogonal to the normal), y
= z x x. Holes are given by their centres in the board plane, ``[x, y]`` (metres); a hole's axis
runs along the normal, and inserting goes down it, along ``-normal``. JSON::

    {"centre": [x, y, z], "normal": [nx, ny, nz], "x_axis": [ax, ay, az], "width": 0.3,
     "height": 0.2, "thickness": 0.02, "hole_size": 0.02, "holes": [[-0.07, 0], [0.07, 0]],
     "target": 0, "name": "train"}

``width`` runs along x, ``height`` along y; ``target`` is the index of the hole to insert into.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.sim.errors import InputError
from cbnirl.sim.peg.screwdriver import SHAFT_RADIUS
from cbnirl.sim.registry import world_kind
from cbnirl.sim.tool.world import TABLE_CLEARANCE, TABLE_TOP, read_json_file

WIDTH, HEIGHT, THICKNESS = 0.30, 0.20, 0.02
HOLE_SIZE = 0.02  # side of a square hole: 2 cm - 2 x 4 mm shaft = 1.2 cm total clearance
HOLES = ((-0.07, 0.0), (0.07, 0.0))
# Total clearance of the shaft in a hole (hole side minus shaft diameter), in shaft radii: with
# less the co-axial band is narrower than the roadmap resolves.
MIN_CLEARANCE_RADII = 3.0
MIN_RIM = 0.01  # metres of board kept between a hole and the edge or another hole
FIELDS = (
    "centre", "normal", "x_axis", "width", "height", "thickness", "hole_size", "holes", "target",
    "name",
)  # fmt: skip
REQUIRED = ("centre", "normal", "x_axis")
BUILTIN_PEGBOARDS = world_kind("pegboard").builtins  # their specs: BUILTIN_SPECS


class PegboardError(InputError):
    """A pegboard file or built-in pegboard is invalid (names the source and the field)."""


@dataclass(frozen=True, eq=False)
class Pegboard:
    """A board with square through holes, placed by a pose (see the module docstring)."""

    centre: np.ndarray  # (3,) board centre, half-way through its thickness
    normal: np.ndarray  # (3,) unit, out of the top surface
    x_axis: np.ndarray  # (3,) unit, in the board plane
    width: float = WIDTH
    height: float = HEIGHT
    thickness: float = THICKNESS
    hole_size: float = HOLE_SIZE
    holes: np.ndarray = field(default_factory=lambda: np.asarray(HOLES))  # (h, 2) in-plane
    target: int = 0
    name: str = "pegboard"
    source: str = "<pegboard>"

    @property
    def y_axis(self) -> np.ndarray:
        """The board's in-plane y axis, ``normal x x_axis``."""
        return np.cross(self.normal, self.x_axis)

    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3)`` board-to-world rotation, columns x, y, normal."""
        return np.column_stack([self.x_axis, self.y_axis, self.normal])

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """World coordinates of board-frame points ``(n, 3)``."""
        return self.centre + np.asarray(local, float) @ self.rotation.T

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Board-frame coordinates of world points ``(n, 3)``."""
        return (np.asarray(points, float) - self.centre) @ self.rotation

    def hole_top(self, index: int | None = None) -> np.ndarray:
        """Centre of a hole's mouth on the top surface ``(3,)`` (default: the target hole)."""
        i = self.target if index is None else index
        hx, hy = self.holes[i]
        return self.to_world(np.array([hx, hy, 0.5 * self.thickness]))

    def corners(self) -> np.ndarray:
        """The board's 8 corners ``(8, 3)``."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        half = 0.5 * np.array([self.width, self.height, self.thickness])
        return self.to_world(signs * half)

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The board as boxes, exactly (the holes left out): board-frame centres ``(m, 3)`` and
        half sizes ``(m, 3)``; all share the board's rotation."""
        return board_boxes(self.width, self.height, self.thickness, self.hole_size, self.holes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form, readable by :func:`pegboard_from_dict`."""
        return {
            "name": self.name,
            "centre": self.centre.tolist(),
            "normal": self.normal.tolist(),
            "x_axis": self.x_axis.tolist(),
            "width": self.width,
            "height": self.height,
            "thickness": self.thickness,
            "hole_size": self.hole_size,
            "holes": self.holes.tolist(),
            "target": self.target,
        }


def board_boxes(
    width: float, height: float, thickness: float, hole_size: float, holes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes covering a ``width x height`` plate minus square holes, exactly.

    The plate is cut into a grid along every hole edge; a cell is solid unless a hole covers it,
    and the solid cells of each grid row are merged into runs.

    Returns
    -------
    tuple of numpy.ndarray
        Board-frame centres ``(m, 3)`` and half sizes ``(m, 3)``.
    """
    a = 0.5 * hole_size
    holes = np.asarray(holes, float).reshape(-1, 2)
    xs = np.unique(np.concatenate([[-width / 2, width / 2], holes[:, 0] - a, holes[:, 0] + a]))
    ys = np.unique(np.concatenate([[-height / 2, height / 2], holes[:, 1] - a, holes[:, 1] + a]))
    cx, cy = 0.5 * (xs[:-1] + xs[1:]), 0.5 * (ys[:-1] + ys[1:])
    centres, halves = [], []
    for j, y in enumerate(cy):
        in_hole = (np.abs(cx[:, None] - holes[None, :, 0]) < a) & (
            np.abs(y - holes[None, :, 1]) < a
        )
        solid = ~in_hole.any(axis=1)
        i = 0
        while i < len(cx):
            if not solid[i]:
                i += 1
                continue
            k = i
            while k + 1 < len(cx) and solid[k + 1]:
                k += 1
            x0, x1 = xs[i], xs[k + 1]
            centres.append([0.5 * (x0 + x1), y, 0.0])
            halves.append([0.5 * (x1 - x0), 0.5 * (ys[j + 1] - ys[j]), 0.5 * thickness])
            i = k + 1
    return np.asarray(centres), np.asarray(halves)


def _vector(data: dict, key: str, source: str) -> np.ndarray:
    value = data[key]
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise PegboardError(source, key, f"expected [x, y, z] (3 finite numbers), got {value!r}")
    return arr


def _positive(data: dict, key: str, default: float, source: str) -> float:
    value = data.get(key, default)
    ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
    if not ok or value <= 0:
        raise PegboardError(source, key, f"expected a positive number (metres), got {value!r}")
    return float(value)


def _frame(data: dict, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal and the x axis made orthogonal to it."""
    normal, x_axis = _vector(data, "normal", source), _vector(data, "x_axis", source)
    if np.linalg.norm(normal) < 1e-9:
        raise PegboardError(source, "normal", "must not be the zero vector")
    n = normal / np.linalg.norm(normal)
    x = x_axis - np.dot(x_axis, n) * n
    if np.linalg.norm(x) < 1e-6 * max(np.linalg.norm(x_axis), 1e-300):
        raise PegboardError(source, "x_axis", "must not be zero or parallel to the normal")
    return n, x / np.linalg.norm(x)


def _holes(data: dict, width: float, height: float, size: float, source: str) -> np.ndarray:
    value = data.get("holes", [list(h) for h in HOLES])
    try:
        holes = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        holes = np.zeros((0, 0))
    if holes.ndim != 2 or holes.shape[1] != 2 or len(holes) == 0:
        raise PegboardError(source, "holes", f"expected a list of [x, y] centres, got {value!r}")
    if not np.isfinite(holes).all():
        raise PegboardError(source, "holes", "contains NaN or infinity")
    limit = 0.5 * np.array([width, height]) - 0.5 * size - MIN_RIM
    for i, h in enumerate(holes):
        if np.any(np.abs(h) > limit + 1e-12):
            raise PegboardError(
                source,
                f"holes[{i}]",
                f"centre {h.tolist()} leaves less than {MIN_RIM} m of board to the edge "
                f"(|x| <= {limit[0]:.4g}, |y| <= {limit[1]:.4g})",
            )
        for j in range(i):
            if np.all(np.abs(h - holes[j]) < size + MIN_RIM - 1e-12):
                raise PegboardError(
                    source, f"holes[{i}]", f"overlaps holes[{j}] (keep {MIN_RIM} m between holes)"
                )
    return holes


def _target(data: dict, n_holes: int, source: str) -> int:
    value = data.get("target", 0)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n_holes:
        raise PegboardError(
            source, "target", f"expected a hole index in 0..{n_holes - 1}, got {value!r}"
        )
    return value


def pegboard_from_dict(data: Any, source: str = "<dict>") -> Pegboard:
    """Validate a pegboard's JSON form.

    Raises
    ------
    PegboardError
        Naming the source and the field: a missing, unknown or malformed field, a zero normal,
        an x axis parallel to it, non-positive sizes, holes too small for the shaft, off the
        board or overlapping, a target that is not a hole, a board through the table.
    """
    if not isinstance(data, dict):
        raise PegboardError(source, "<root>", f"expected a JSON object, got {type(data).__name__}")
    for key in REQUIRED:
        if key not in data:
            raise PegboardError(source, key, f"missing (a pegboard needs {', '.join(REQUIRED)})")
    unknown = sorted(set(data) - set(FIELDS))
    if unknown:
        raise PegboardError(source, unknown[0], f"unknown field (expected {', '.join(FIELDS)})")
    centre = _vector(data, "centre", source)
    normal, x_axis = _frame(data, source)
    width = _positive(data, "width", WIDTH, source)
    height = _positive(data, "height", HEIGHT, source)
    thickness = _positive(data, "thickness", THICKNESS, source)
    size = _positive(data, "hole_size", HOLE_SIZE, source)
    if size - 2 * SHAFT_RADIUS < MIN_CLEARANCE_RADII * SHAFT_RADIUS - 1e-12:
        least = (2 + MIN_CLEARANCE_RADII) * SHAFT_RADIUS
        raise PegboardError(
            source, "hole_size", f"{size} m leaves the {SHAFT_RADIUS} m shaft too little "
            f"clearance (at least {least:.4g} m)",
        )  # fmt: skip
    holes = _holes(data, width, height, size, source)
    target = _target(data, len(holes), source)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise PegboardError(source, "name", f"expected a string, got {name!r}")
    board = Pegboard(centre, normal, x_axis, width, height, thickness, size, holes, target, name,
                     source)  # fmt: skip
    low = board.corners()[:, 2].min()
    if low < TABLE_TOP + TABLE_CLEARANCE:
        raise PegboardError(
            source, "centre", f"the board reaches z = {low:.3f} m and intersects the table (top "
            f"at {TABLE_TOP}, keep {TABLE_CLEARANCE} m above it)",
        )  # fmt: skip
    return board


def read_pegboard_file(path: str | Path) -> Pegboard:
    """Read and validate a pegboard JSON file."""
    return pegboard_from_dict(read_json_file(path, PegboardError), str(Path(path)))


def tilted_normal(tilt: float, azimuth: float) -> np.ndarray:
    """+z tilted by ``tilt`` towards the horizontal direction ``azimuth`` (radians)."""
    s = math.sin(tilt)
    return np.array([s * math.cos(azimuth), s * math.sin(azimuth), math.cos(tilt)])


# The training board lies flat in front of the arm, its holes side by side along y; the test
# board is moved 14 cm, raised 6 cm, tilted 25 degrees (its top turned towards the arm's base,
# which keeps it reachable), spun 30 degrees in its plane, and the task targets the other hole.
TEST_TILT, TEST_SPIN = math.radians(25.0), math.radians(30.0)
BUILTIN_SPECS: dict[str, dict[str, Any]] = {
    "train": {"centre": [0.45, 0.0, 0.10], "normal": [0.0, 0.0, 1.0], "x_axis": [0.0, 1.0, 0.0],
              "target": 0},
    "test": {"centre": [0.40, 0.12, 0.16],
             "normal": tilted_normal(TEST_TILT, math.radians(200.0)).tolist(),
             "x_axis": [-math.sin(TEST_SPIN), math.cos(TEST_SPIN), 0.0], "target": 1},
}  # fmt: skip


def builtin_pegboard(name: str) -> Pegboard:
    """One of :data:`BUILTIN_PEGBOARDS`, validated like a file."""
    if name not in BUILTIN_SPECS:
        raise PegboardError(
            name, "name", f"unknown built-in pegboard; choose one of {', '.join(BUILTIN_PEGBOARDS)}"
        )
    return pegboard_from_dict({"name": name, **BUILTIN_SPECS[name]}, name)


def load_pegboard(spec: str | Path) -> Pegboard:
    """A built-in name or the path of a pegboard JSON file."""
    if str(spec) in BUILTIN_SPECS:
        return builtin_pegboard(str(spec))
    if Path(spec).suffix.lower() != ".json" and not Path(spec).exists():
        raise PegboardError(
            str(spec), "<name>",
            f"not a built-in pegboard ({', '.join(BUILTIN_PEGBOARDS)}) or a JSON file",
        )  # fmt: skip
    return read_pegboard_file(spec)
