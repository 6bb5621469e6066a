"""World kinds: the one table of every kind of world, and the surface every world gives.

A world *kind* is a family of worlds with one loader and one JSON reader: the 2D worlds
(``walls`` and ``passage``, :mod:`cbnirl.sim.plane`), the clamp's pipe worlds
(:mod:`cbnirl.sim.pipe`) and the screwdriver's pegboard worlds (:mod:`cbnirl.sim.peg`). Each is
registered once, in :data:`KINDS` (docs/architecture.md, "Registries"): by its light facts
(name, built-in names, the ``kind`` values its worlds carry) and by where its loader and reader
live, as ``"module:attribute"`` imported on first use. Importing this module therefore costs
nothing, and the CLI builds its choices and help texts from it at start-up. Adding a kind of
world is one entry in :data:`KINDS`.

Every world answers :class:`World`; its ``kind`` is also the ``"type"`` of its JSON form
(``to_dict``), which is how :func:`world_from_dict` (and a saved run's ``config.json``) finds
the reader.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from cbnirl.sim.errors import WorldError

if TYPE_CHECKING:
    import numpy as np


@runtime_checkable
class World(Protocol):
    """What the learning and prediction layers ask of any world (2D, pipe or pegboard).

    The roadmap builders, the projection, the problem assembly
    (:func:`cbnirl.inference.problem.prepare_with`) and the replay use only these; the rest of a
    world (walls, pipe, board, pose weight) is its own kind's business. A world is built back
    from :meth:`to_dict` by its kind's :meth:`WorldKind.from_dict` (:func:`world_from_dict`).
    """

    @property
    def kind(self) -> str:
        """The world's type, also ``"type"`` in :meth:`to_dict` (e.g. ``"passage"``, ``"pipe"``)."""
        ...

    @property
    def name(self) -> str:
        """A short name for titles and file names."""
        ...

    @property
    def source(self) -> str:
        """Where the world came from (a file or a built-in name), for error messages."""
        ...

    @property
    def start(self) -> np.ndarray:
        """The start state ``(d,)``."""
        ...

    @property
    def goal(self) -> np.ndarray:
        """The goal state ``(d,)``."""
        ...

    @property
    def guidance(self) -> np.ndarray:
        """The guidance path ``(P, d)``, start to goal, that the roadmap samples about."""
        ...

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of :meth:`features`' columns."""
        ...

    def features(self, states: np.ndarray) -> np.ndarray:
        """The coordinate-free features ``(n, K)`` of states ``(n, d)``."""
        ...

    def in_collision(self, states: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does each state touch an obstacle?"""
        ...

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does the straight move ``a[i] -> b[i]`` touch an obstacle?"""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The JSON form, with ``"type": kind``."""
        ...


def _resolve(target: str) -> Callable[..., Any]:
    """The object named by ``"module:attribute"``, importing the module."""
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class WorldKind:
    """One kind of world: what the CLI shows of it and where its loader and reader live.

    Parameters
    ----------
    name : str
        The kind's name (``"plane"``, ``"pipe"``, ``"pegboard"``).
    noun : str
        What one of its specs names, for help texts (``"2D world"``, ``"pipe"``).
    builtins : tuple of str
        The built-in names its loader accepts.
    types : tuple of str
        The ``kind`` values of its worlds (the ``"type"`` of their JSON form).
    loader : str
        ``"module:attribute"`` of ``load(spec) -> World``: a built-in name or a JSON path.
    reader : str
        ``"module:attribute"`` of ``from_dict(data, source) -> World``: read ``to_dict`` back.
    usage : tuple of str
        How each built-in is written where it takes parameters (help texts); default
        ``builtins``.
    """

    name: str
    noun: str
    builtins: tuple[str, ...]
    types: tuple[str, ...]
    loader: str
    reader: str
    usage: tuple[str, ...] = ()

    @property
    def help(self) -> str:
        """What a spec of this kind may be, for the CLI's help texts."""
        shown = ", ".join(self.usage or self.builtins)
        return f"built-in {self.noun} ({shown}) or a {self.noun} JSON file"

    def load(self, spec: str | Path) -> World:
        """A built-in name or the path of a JSON file, as a world (the kind's errors if bad)."""
        return _resolve(self.loader)(spec)

    def from_dict(self, data: Any, source: str = "<dict>") -> World:
        """A world of this kind from its JSON form (``to_dict``), validated."""
        return _resolve(self.reader)(data, source)


# The registration table: one entry per kind of world (docs/architecture.md, "Registries").
KINDS: dict[str, WorldKind] = {
    kind.name: kind
    for kind in (
        WorldKind(
            name="plane",
            noun="2D world",
            builtins=("semicircle", "sinusoid"),
            types=("walls", "passage"),
            loader="cbnirl.sim.plane.builtins:load_world",
            reader="cbnirl.sim.plane.worlds:world_from_dict",
            usage=("semicircle", "sinusoid[:h=..,w=..,theta0=..]"),
        ),
        WorldKind(
            name="pipe",
            noun="pipe",
            builtins=("straight", "bend90", "bend180", "multibend"),
            types=("pipe",),
            loader="cbnirl.sim.pipe.world:load_pipe_world",
            reader="cbnirl.sim.pipe.world:pipe_world_from_dict",
        ),
        WorldKind(
            name="pegboard",
            noun="pegboard",
            builtins=("train", "test"),
            types=("peg",),
            loader="cbnirl.sim.peg.world:load_peg_world",
            reader="cbnirl.sim.peg.world:peg_world_from_dict",
        ),
    )
}


def world_kinds() -> tuple[WorldKind, ...]:
    """Every registered kind of world, in registration order."""
    return tuple(KINDS.values())


def world_kind(name: str) -> WorldKind:
    """The registered kind called ``name``.

    Raises
    ------
    WorldError
        Naming ``name`` and the registered kinds, if there is no such kind.
    """
    if name not in KINDS:
        raise WorldError(
            str(name), "kind", f"unknown kind of world; expected one of {', '.join(KINDS)}"
        )
    return KINDS[name]


def kind_of_type(world_type: str, source: str = "<dict>") -> WorldKind:
    """The kind whose worlds have ``kind`` (JSON ``"type"``) ``world_type``.

    Raises
    ------
    WorldError
        On field ``"type"`` of ``source``, naming the value and every known type.
    """
    for kind in KINDS.values():
        if world_type in kind.types:
            return kind
    known = ", ".join(t for kind in KINDS.values() for t in kind.types)
    raise WorldError(source, "type", f"expected one of {known}, got {world_type!r}")


def world_kind_of(world: World) -> WorldKind:
    """The kind ``world`` belongs to (by its ``kind``)."""
    return kind_of_type(world.kind, world.source)


def load_world(spec: str | Path, kind: str) -> World:
    """A world of kind ``kind`` from a built-in name or a JSON path (:meth:`WorldKind.load`).

    Raises
    ------
    WorldError
        If ``kind`` is not a registered kind.
    InputError
        The kind's own error (``WorldError``, ``PipeError``, ``PegboardError``) naming ``spec``
        if it is neither a built-in nor a valid JSON file.
    """
    return world_kind(kind).load(spec)


def world_from_dict(data: Any, source: str = "<dict>") -> World:
    """Any world's JSON form (``to_dict``) read back, by the kind its ``"type"`` names.

    Raises
    ------
    WorldError
        If ``data`` is not a JSON object or its ``"type"`` is no registered kind's (naming the
        value and the known types); else the kind's own errors.
    """
    if not isinstance(data, dict):
        raise WorldError(source, "<top level>", "expected a JSON object")
    if "type" not in data:
        raise WorldError(source, "type", "required field is missing")
    return kind_of_type(data["type"], source).from_dict(data, source)
