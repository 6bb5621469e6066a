"""What the tool-pose worlds share: the clamp's pipe world
(:class:`~cbnirl.sim.pipe.world.PipeWorld`) and the screwdriver's pegboard world
(:class:`~cbnirl.sim.peg.world.PegWorld`).

Both lead a free-floating tool along a pipe's centre line (the pipe itself, or the target hole's
axis) in the 5D tool-pose space (:mod:`cbnirl.sim.tool.space`) and ask a MuJoCo scene for
contacts, so the poses on the line, the features, the contact checks along moves, the JSON form
and the checks of a given start and weight are the same code for both (:class:`ToolWorld`,
:func:`world_start`, :func:`world_fields`), as are the table both stand above and the reading of
their obstacles' JSON files (:func:`read_json_file`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cbnirl.sim.errors import InputError
from cbnirl.sim.tool.centerline import centerline_tangents, pipe_features
from cbnirl.sim.tool.space import ORIENTATION_WEIGHT, embed, interpolate, split

TABLE_TOP = 0.0  # the arm's base sits on the table top (z = 0 of the base frame)
TABLE_CLEARANCE = 0.02  # metres an obstacle keeps above the table top


def read_json_file(path: str | Path, error: type[InputError]) -> Any:
    """The JSON content of a pipe or pegboard file, not yet validated.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    error : type[InputError]
        The error class of what the file holds (:class:`~cbnirl.sim.errors.PipeError`,
        :class:`~cbnirl.sim.peg.board.PegboardError`).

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


def parse_start(value: Any, weight: float, source: str, error: type[InputError]) -> np.ndarray:
    """A given start ``[x, y, z, ux, uy, uz]`` (position, axis) as a tool pose ``(6,)``.

    Parameters
    ----------
    value : Any
        The start as given (a sequence of 6 numbers, the axis of any non-zero length).
    weight : float
        Orientation weight of the pose space.
    source : str
        Where the world came from, for the error.
    error : type[InputError]
        The world's error class (each world names its own).

    Raises
    ------
    InputError
        Of class ``error``, on field ``"start"``: not 6 finite numbers, or a zero axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (6,) or not np.isfinite(arr).all() or np.linalg.norm(arr[3:]) < 1e-9:
        raise error(
            source, "start", f"expected [x, y, z, ux, uy, uz] with a non-zero axis, got {value!r}"
        )
    return embed(arr[:3], arr[3:], weight)


def world_start(
    start: Any,
    weight: Any,
    default: Callable[[Any], np.ndarray],
    source: str,
    error: type[InputError],
) -> np.ndarray:
    """A world's start pose ``(6,)``: the given one (:func:`parse_start`) or the default, once
    the orientation weight is checked.

    Parameters
    ----------
    start : Any
        ``[x, y, z, ux, uy, uz]``, or None for the default.
    weight : Any
        The orientation weight as given: must be a finite number > 0.
    default : callable
        ``default(weight)``: the world's default start pose.
    source : str
        Where the world came from, for the errors.
    error : type[InputError]
        The world's error class.

    Raises
    ------
    InputError
        Of class ``error``: a bad weight (field ``"orientation_weight"``) or start (``"start"``).
    """
    # A boolean is an int to Python, and never a weight (``True`` is a flag, not 1.0).
    ok = not isinstance(weight, bool) and isinstance(weight, int | float)
    if not (ok and math.isfinite(weight) and weight > 0):
        raise error(source, "orientation_weight", f"expected a finite number > 0, got {weight!r}")
    return default(weight) if start is None else parse_start(start, weight, source, error)


def world_fields(
    data: Any, source: str, world: type[ToolWorld], error: type[InputError]
) -> tuple[Any, Any, Any]:
    """The obstacle's JSON, the start and the orientation weight of a world's JSON form
    (``world.to_dict``), not yet validated but for the type.

    Raises
    ------
    InputError
        Of class ``error``, on field ``"type"``: not a JSON object of ``world``'s type with its
        obstacle.
    """
    kind, part = world.kind, world.json_part
    if not isinstance(data, dict) or data.get("type") != kind or part not in data:
        raise error(source, "type", f"expected a {kind} world {{'type': '{kind}', '{part}': ...}}")
    return data[part], data.get("start"), data.get("orientation_weight", ORIENTATION_WEIGHT)


class ToolWorld:
    """The part of a tool-pose world that follows from its centre line and its scene.

    A world mixes this into a frozen dataclass with the fields ``start`` ``(6,)``, ``weight`` and
    ``name``, and provides ``pipe`` (the :class:`~cbnirl.sim.tool.centerline.Pipe` whose centre
    line the task follows), ``scene`` (with ``in_collision(positions, axes)``), ``guidance`` and
    the class attributes below. It then answers :class:`cbnirl.sim.registry.World`.
    """

    # How finely moves are checked for contact depends on the tool's clearance, so each world
    # sets its own; the world's type and the name of the field holding the obstacle differ too.
    kind: ClassVar[str]  # the world's type (cbnirl.sim.registry.World), "type" in to_dict
    feature_names: ClassVar[tuple[str, ...]]  # names of the features' columns
    edge_step: ClassVar[float]  # pose-metric distance between contact checks along a move
    json_part: ClassVar[str]  # the field (and to_dict key) holding the obstacle

    @cached_property
    def tangents(self) -> np.ndarray:
        """Unit tangent at every centre-line point."""
        return centerline_tangents(self.pipe.centerline)

    @property
    def start_position(self) -> np.ndarray:
        """The start's position ``s_0`` (the clamp's centre, the screwdriver's tip)."""
        return split(self.start, self.weight)[0]

    @cached_property
    def opening(self) -> np.ndarray:
        """The pose at the centre line's first point, aligned with it ``(6,)``."""
        return embed(self.pipe.centerline[0], self.tangents[0], self.weight)

    @cached_property
    def goal(self) -> np.ndarray:
        """The pose at the centre line's last point, aligned with it ``(6,)``."""
        return embed(self.pipe.centerline[-1], self.tangents[-1], self.weight)

    def in_collision(self, states: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does the tool at each pose touch the obstacle (MuJoCo contacts)?"""
        p, u = split(np.atleast_2d(states), self.weight)
        return self.scene.in_collision(p, u)

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does the tool touch the obstacle strictly between poses ``a`` and ``b``?

        Checked on a dense interpolation (every ``edge_step`` of the pose metric), not only at
        the ends.
        """
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        n = int(np.ceil(np.max(np.linalg.norm(b - a, axis=1)) / self.edge_step))
        if n <= 1:
            return np.zeros(len(a), dtype=bool)
        mid = interpolate(a, b, n - 1, self.weight)
        return self.in_collision(mid.reshape(-1, 6)).reshape(len(a), -1).any(axis=1)

    def features(self, states: np.ndarray, collision: np.ndarray | None = None) -> np.ndarray:
        """``(n, 5)`` features of poses: the geometric ones (:meth:`geometry_features`) and
        collision (0/1).

        ``collision`` (optional, ``(n,)`` bool) reuses known collision flags.
        """
        p, u = split(np.atleast_2d(states), self.weight)
        geo = self.geometry_features(p, u)
        hit = self.scene.in_collision(p, u) if collision is None else np.asarray(collision)
        return np.column_stack([geo, hit.astype(float)])

    def geometry_features(self, positions: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """``(n, 4)`` pipe features (:func:`~cbnirl.sim.tool.centerline.pipe_features`) of the
        poses' positions and axes, about the centre line and the start."""
        return pipe_features(self.pipe, positions, axes, self.start_position)

    def to_dict(self) -> dict[str, Any]:
        """JSON form, readable by the world's ``*_from_dict``."""
        p, u = split(self.start, self.weight)
        return {
            "type": self.kind,
            "name": self.name,
            self.json_part: getattr(self, self.json_part).to_dict(),
            "start": [*p.tolist(), *u.tolist()],
            "orientation_weight": self.weight,
        }
