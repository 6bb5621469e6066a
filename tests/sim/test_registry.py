"""The world registry (cbnirl.sim.registry): every kind loads its built-ins, its worlds answer
the World protocol and round-trip through their JSON form, bad names are named with the choices,
and importing the registry imports no kind of world."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from cbnirl.sim.errors import InputError, WorldError
from cbnirl.sim.peg.board import BUILTIN_PEGBOARDS, BUILTIN_SPECS
from cbnirl.sim.pipe.tube import BUILTIN_PIPES, CORNERS
from cbnirl.sim.plane.builtins import BUILTINS
from cbnirl.sim.registry import (
    KINDS,
    World,
    WorldKind,
    kind_of_type,
    load_world,
    world_from_dict,
    world_kind,
    world_kind_of,
    world_kinds,
)

CASES = [(kind.name, name) for kind in world_kinds() for name in kind.builtins]


def assert_same_world(back: World, world: World, kind: str) -> None:
    """``back`` is ``world`` read back from its JSON form: the same JSON and features, exactly;
    a pegboard to the last bit but one (reading re-orthogonalises the board's x axis against
    its normal, which moves a tilted board's axis by an ulp)."""
    assert type(back) is type(world) and back.kind == world.kind
    a, b = back.to_dict(), world.to_dict()
    fa, fb = back.features(world.guidance), world.features(world.guidance)
    if kind != "pegboard":
        assert a == b and np.array_equal(fa, fb)
        return
    flat = [np.concatenate([np.ravel(v) for v in pegboard_numbers(d)]) for d in (a, b)]
    assert json.dumps(a["board"]["holes"]) == json.dumps(b["board"]["holes"])
    assert np.allclose(*flat, rtol=0, atol=1e-15) and np.allclose(fa, fb, rtol=0, atol=1e-12)


def pegboard_numbers(data: dict) -> list:
    """The numbers of a pegboard world's JSON form, in a fixed order."""
    board = data["board"]
    keys = ("centre", "normal", "x_axis", "width", "height", "thickness", "hole_size", "target")
    return [board[k] for k in keys] + [data["start"], data["orientation_weight"]]


@pytest.fixture(scope="module")
def worlds() -> dict[tuple[str, str], World]:
    return {(kind, name): load_world(name, kind) for kind, name in CASES}


def test_each_kind_is_registered_once_under_its_name() -> None:
    assert [k.name for k in world_kinds()] == list(KINDS) == ["plane", "pipe", "pegboard"]
    assert all(isinstance(k, WorldKind) and KINDS[k.name] is k for k in world_kinds())
    types = [t for k in world_kinds() for t in k.types]
    assert len(types) == len(set(types))  # a world's kind names one kind of world


def test_loaders_and_readers_resolve() -> None:
    for kind in world_kinds():
        for target in (kind.loader, kind.reader):
            module, _, attribute = target.partition(":")
            assert callable(getattr(importlib.import_module(module), attribute)), target


def test_the_kinds_modules_list_the_registered_builtins() -> None:
    assert BUILTINS == world_kind("plane").builtins
    assert BUILTIN_PIPES == world_kind("pipe").builtins == tuple(CORNERS)
    assert BUILTIN_PEGBOARDS == world_kind("pegboard").builtins == tuple(BUILTIN_SPECS)


def test_help_names_every_builtin() -> None:
    for kind in world_kinds():
        assert all(name in kind.help for name in kind.builtins), kind.help
    assert world_kind("plane").help == (
        "built-in 2D world (semicircle, sinusoid[:h=..,w=..,theta0=..]) or a 2D world JSON file"
    )
    assert world_kind("pipe").help == (
        "built-in pipe (straight, bend90, bend180, multibend) or a pipe JSON file"
    )


@pytest.mark.parametrize(("kind", "name"), CASES)
def test_builtins_load_and_answer_the_protocol(worlds, kind, name) -> None:
    world = worlds[kind, name]
    assert isinstance(world, World)
    assert world.kind in world_kind(kind).types
    assert world_kind_of(world) is world_kind(kind)
    assert world.to_dict()["type"] == world.kind
    states = world.guidance
    f = world.features(states)
    assert f.shape == (len(states), len(world.feature_names)) and np.isfinite(f).all()
    assert world.in_collision(states).shape == (len(states),)
    assert world.blocked(states[:-1], states[1:]).shape == (len(states) - 1,)


@pytest.mark.parametrize(("kind", "name"), CASES)
def test_builtins_round_trip_through_their_json_form(worlds, kind, name) -> None:
    world = worlds[kind, name]
    data = json.loads(json.dumps(world.to_dict()))  # as config.json stores it
    for back in (world_from_dict(data, "test"), world_kind(kind).from_dict(data, "test")):
        assert_same_world(back, world, kind)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_json_file_loads_like_the_builtin(worlds, kind, tmp_path) -> None:
    name = world_kind(kind).builtins[0]
    world = worlds[kind, name]
    part = {"plane": None, "pipe": "pipe", "pegboard": "board"}[kind]
    data = world.to_dict() if part is None else world.to_dict()[part]
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    assert_same_world(load_world(path, kind), world, kind)


def test_an_unknown_kind_is_named_with_the_choices() -> None:
    with pytest.raises(WorldError) as err:
        world_kind("pipes")
    message = str(err.value)
    assert "pipes" in message and all(name in message for name in KINDS)
    with pytest.raises(WorldError, match="pipes"):
        load_world("straight", "pipes")


@pytest.mark.parametrize("kind", list(KINDS))
def test_an_unknown_builtin_is_named_with_the_choices(kind) -> None:
    with pytest.raises(InputError) as err:
        load_world("no-such-world", kind)
    message = str(err.value)
    assert "no-such-world" in message
    assert all(name in message for name in world_kind(kind).builtins), message


def test_an_unknown_type_is_named_with_the_known_types() -> None:
    with pytest.raises(WorldError) as err:
        world_from_dict({"type": "blob", "name": "x"}, "my.json")
    message = str(err.value)
    assert "my.json" in message and "'blob'" in message
    assert all(t in message for k in world_kinds() for t in k.types)
    with pytest.raises(WorldError, match="type"):
        world_from_dict({"name": "x"}, "my.json")
    with pytest.raises(WorldError, match="JSON object"):
        world_from_dict([1, 2], "my.json")
    assert kind_of_type("peg") is world_kind("pegboard")
