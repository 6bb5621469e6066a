"""Pegboards and the screwdriver-insertion world: geometry and its JSON errors, the shaft's
collision check (MuJoCo against the exact distance), the features, the expert, initial poses."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from cbnirl.sim.peg.board import (
    BUILTIN_PEGBOARDS,
    PegboardError,
    board_boxes,
    builtin_pegboard,
    load_pegboard,
    pegboard_from_dict,
)
from cbnirl.sim.peg.demo import expert_peg_demo
from cbnirl.sim.peg.poses import sample_peg_poses
from cbnirl.sim.peg.scene import shaft_board_distance
from cbnirl.sim.peg.screwdriver import SHAFT_RADIUS
from cbnirl.sim.peg.world import (
    INSERT_DEPTH,
    OPENING_HEIGHT,
    TOOL_FEATURES,
    peg_roadmap_config,
    peg_world,
    peg_world_from_dict,
)
from cbnirl.sim.tool.roadmap import build_tool_roadmap
from cbnirl.sim.tool.space import axis_angle, embed, split


@pytest.fixture(scope="module")
def worlds():
    return {name: peg_world(builtin_pegboard(name)) for name in BUILTIN_PEGBOARDS}


def _spec() -> dict:
    return builtin_pegboard("train").to_dict()


# ---------------------------------------------------------------- geometry and JSON


@pytest.mark.parametrize("name", BUILTIN_PEGBOARDS)
def test_builtin_boards_round_trip_through_json(name, tmp_path) -> None:
    board = builtin_pegboard(name)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(board.to_dict()))
    again = load_pegboard(path)
    assert np.allclose(again.rotation, board.rotation) and np.allclose(again.centre, board.centre)
    assert np.allclose(again.rotation.T @ again.rotation, np.eye(3))
    same, want = again.to_dict(), board.to_dict()
    assert same.pop("name") == want.pop("name") == name
    for key, value in want.items():  # re-orthogonalising the x axis moves its last bits only
        assert np.allclose(same[key], value, rtol=0, atol=1e-15), key


def test_the_test_board_is_moved_tilted_and_targets_the_other_hole() -> None:
    train, test = builtin_pegboard("train"), builtin_pegboard("test")
    tilt = math.degrees(axis_angle(train.normal, test.normal))
    assert 20 <= tilt <= 30 and np.linalg.norm(test.centre - train.centre) > 0.1
    assert train.target != test.target


def test_board_boxes_cover_the_plate_minus_the_holes_exactly() -> None:
    b = builtin_pegboard("train")
    centres, halves = board_boxes(b.width, b.height, b.thickness, b.hole_size, b.holes)
    area = float((4 * halves[:, 0] * halves[:, 1]).sum())
    assert area == pytest.approx(b.width * b.height - len(b.holes) * b.hole_size**2)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.5, 0.5, (5000, 2)) * [b.width, b.height]
    inside = (np.abs(pts[:, None] - centres[None, :, :2]) < halves[None, :, :2]).all(axis=2)
    in_hole = (np.abs(pts[:, None] - b.holes[None]) < 0.5 * b.hole_size).all(axis=2).any(axis=1)
    assert (inside.sum(axis=1) <= 1).all()  # boxes do not overlap
    assert np.array_equal(inside.any(axis=1), ~in_hole)


BAD = [
    ("centre", lambda d: d.pop("centre"), "missing"),
    ("colour", lambda d: d.update(colour="red"), "unknown"),
    ("centre", lambda d: d.update(centre=[0.4, 0.0]), "3 finite"),
    ("normal", lambda d: d.update(normal=[0, 0, 0]), "zero"),
    ("x_axis", lambda d: d.update(x_axis=[0, 0, 2.0]), "parallel"),
    ("width", lambda d: d.update(width=-0.3), "positive"),
    ("thickness", lambda d: d.update(thickness=True), "positive"),
    ("hole_size", lambda d: d.update(hole_size=0.015), "clearance"),
    ("holes", lambda d: d.update(holes=[]), "list"),
    ("holes", lambda d: d.update(holes=[[0, float("nan")]]), "NaN"),
    ("holes[1]", lambda d: d.update(holes=[[0, 0], [0.14, 0.0]]), "edge"),
    ("holes[1]", lambda d: d.update(holes=[[0, 0], [0.02, 0.01]]), "overlaps"),
    ("target", lambda d: d.update(target=2), "index"),
    ("target", lambda d: d.update(target=True), "index"),
    ("name", lambda d: d.update(name=3), "string"),
    ("centre", lambda d: d.update(centre=[0.45, 0.0, 0.01]), "table"),
]


@pytest.mark.parametrize(("field", "edit", "words"), BAD, ids=[f"{b[0]}-{b[2]}" for b in BAD])
def test_bad_boards_name_the_field(field, edit, words) -> None:
    data = copy.deepcopy(_spec())
    edit(data)
    with pytest.raises(PegboardError, match=words) as err:
        pegboard_from_dict(data, "board.json")
    assert err.value.field == field and err.value.source == "board.json"
    assert isinstance(err.value, ValueError)


def test_bad_files_and_names(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for spec, field in [(bad, "<file>"), (tmp_path / "none.json", "<file>"), ("nope", "<name>")]:
        with pytest.raises(PegboardError) as err:
            load_pegboard(spec)
        assert err.value.field == field
    with pytest.raises(PegboardError, match="JSON object"):
        pegboard_from_dict([1, 2, 3])


def test_peg_worlds_round_trip_and_reject_a_bad_start(worlds) -> None:
    world = worlds["test"]
    again = peg_world_from_dict(json.loads(json.dumps(world.to_dict())))
    assert np.allclose(again.start, world.start) and np.allclose(again.goal, world.goal)
    with pytest.raises(PegboardError) as err:
        peg_world(world.board, start=[0, 0, 0, 0, 0, 0])
    assert err.value.field == "start"
    with pytest.raises(PegboardError) as err:
        peg_world(world.board, weight=0.0)
    assert err.value.field == "orientation_weight"
    with pytest.raises(PegboardError):
        peg_world_from_dict({"type": "pipe"})


# ---------------------------------------------------------------- collision


def _near_hole(world, n: int, rng: np.random.Generator) -> np.ndarray:
    """Poses about the target hole: tips within 2 cm of the axis, from 3 cm above the mouth to
    the insertion depth, axes tilted from the hole's by about 25 degrees on average."""
    b = world.board
    local = np.column_stack([rng.uniform(-0.02, 0.02, (n, 2)), rng.uniform(-INSERT_DEPTH, 0.03, n)])
    tips = b.hole_top() + local @ b.rotation.T
    axes = world.tangents[0] + rng.normal(0.0, 0.35, (n, 3))
    return embed(tips, axes, world.weight)


@pytest.mark.parametrize("name", BUILTIN_PEGBOARDS)
def test_mujoco_contacts_agree_with_the_exact_distance(worlds, name) -> None:
    world = worlds[name]
    rng = np.random.default_rng(1)
    wide = embed(world.board.centre + rng.uniform(-0.2, 0.2, (1500, 3)), rng.normal(size=(1500, 3)))
    poses = np.vstack([_near_hole(world, 1500, rng), wide])
    hit = world.in_collision(poses)
    p, u = split(poses, world.weight)
    clearance = shaft_board_distance(world.board, p, u)
    clear = np.abs(clearance) > 1e-4  # MuJoCo's convex solver has a small tolerance at contact
    assert 0.2 < hit.mean() < 0.8 and clear.mean() > 0.95  # hits and misses, a few grazing
    assert np.array_equal(hit[clear], clearance[clear] < 0)


def test_a_coaxial_shaft_in_the_hole_is_free_and_off_axis_or_tilted_it_hits(worlds) -> None:
    world = worlds["test"]
    b, t = world.board, world.tangents[0]
    bottom = b.hole_top() + INSERT_DEPTH * t
    room = 0.5 * b.hole_size - SHAFT_RADIUS  # 6 mm either side
    offsets = [0.0, 0.8 * room, 1.2 * room]
    tips = [bottom + o * b.x_axis for o in offsets] + [bottom]
    tilted = math.cos(0.8) * t + math.sin(0.8) * b.y_axis
    hit = world.in_collision(embed(np.asarray(tips), np.asarray([t, t, t, tilted])))
    assert hit.tolist() == [False, False, True, True]


# ---------------------------------------------------------------- features and the expert


@pytest.mark.parametrize("name", BUILTIN_PEGBOARDS)
def test_features_along_the_hole_axis(worlds, name) -> None:
    world = worlds[name]
    line = world.pipe.centerline
    assert np.linalg.norm(line[0] - line[-1]) == pytest.approx(OPENING_HEIGHT + INSERT_DEPTH)
    fractions = np.linspace(0.0, 1.0, 7)[:, None]
    on_axis = embed(line[0] + fractions * (line[-1] - line[0]), np.tile(world.tangents[0], (7, 1)))
    f = world.features(on_axis)
    assert list(world.feature_names) == list(TOOL_FEATURES)
    assert np.allclose(f[:, 0], fractions[:, 0]) and f[0, 0] == 0 and f[-1, 0] == 1
    assert np.allclose(f[:, 2:], 0.0, atol=1e-12)  # on the axis, co-axial, no contact
    assert f[0, 1] == 0.0  # the opening is where the distance from the "pipe" is measured
    upside_down = embed(line[:1], -world.tangents[:1])
    assert world.features(upside_down)[0, 3] == pytest.approx(math.pi)  # directed, not |cos|


@pytest.mark.parametrize("name", BUILTIN_PEGBOARDS)
def test_the_expert_touches_nothing_and_ends_inserted(worlds, name) -> None:
    world = worlds[name]
    demo = expert_peg_demo(world)
    assert np.allclose(demo[0], world.start) and np.allclose(demo[-1], world.goal)
    assert not world.in_collision(demo).any()
    assert not world.blocked(demo[:-1], demo[1:]).any()
    p, u = split(demo, world.weight)
    assert shaft_board_distance(world.board, p, u).min() > 0.005
    f = world.features(demo)
    opening = int(np.flatnonzero(np.isclose(demo, world.opening).all(axis=1))[0])
    assert np.allclose(f[opening:, 2:4], 0.0, atol=1e-9)  # co-axial from the opening on
    assert (f[:opening, 3] > 0).all()  # turning on the way there
    assert world.tip_depth(p[-1:])[0] == pytest.approx(INSERT_DEPTH)


def test_the_tool_roadmap_builds_on_a_peg_world(worlds) -> None:
    world = worlds["train"]
    rm = build_tool_roadmap(world, peg_roadmap_config(n_states=600, seed=2), progress=False)
    assert np.allclose(rm.states[0], world.start) and np.allclose(rm.states[1], world.goal)
    assert rm.features.shape == (len(rm.states), 5)
    assert np.array_equal(rm.collision, world.in_collision(rm.states))


# ---------------------------------------------------------------- initial poses


def test_initial_poses_are_seeded_free_and_face_the_board(worlds) -> None:
    world = worlds["test"]
    poses = sample_peg_poses(world, 30, seed=3)
    assert np.array_equal(poses, sample_peg_poses(world, 30, seed=3))
    assert not np.array_equal(poses, sample_peg_poses(world, 30, seed=4))
    assert poses.shape == (30, 6) and not world.in_collision(poses).any()
    p, u = split(poses, world.weight)
    assert (axis_angle(u, world.tangents[0]) <= math.radians(60) + 1e-9).all()
    assert (world.tip_depth(p) < -0.02).all()  # above the top surface
    with pytest.raises(ValueError, match="heights"):
        sample_peg_poses(world, 3, seed=0, heights=(0.2, 0.1))
