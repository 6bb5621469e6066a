"""Pipe worlds: loading, the tool-pose features, collision and blocked moves, the JSON form."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbnirl.sim.errors import PipeError
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE, ClampPipeScene
from cbnirl.sim.pipe.demo import PRE_OPENING, expert_tool_demo
from cbnirl.sim.pipe.tube import BUILTIN_PIPES, builtin_pipe
from cbnirl.sim.pipe.world import (
    TOOL_FEATURES,
    load_pipe_world,
    pipe_world,
    pipe_world_from_dict,
    side_direction,
)
from cbnirl.sim.tool.space import embed, split


@pytest.fixture(scope="module")
def worlds():
    return {name: load_pipe_world(name) for name in BUILTIN_PIPES}


def _on_line(line: np.ndarray, rng: np.random.Generator, n: int):
    """Random points inside the centre line's segments and the line's direction there: the
    tangents at the segment's ends (the mean of the segments meeting there), blended."""
    seg = rng.integers(0, len(line) - 1, n)
    t = rng.uniform(0.05, 0.95, (n, 1))
    a, b = line[seg], line[seg + 1]
    units = np.diff(line, axis=0) / np.linalg.norm(np.diff(line, axis=0), axis=1, keepdims=True)
    at_points = [units[0]] + [units[i - 1] + units[i] for i in range(1, len(units))] + [units[-1]]
    at_points = np.array([v / np.linalg.norm(v) for v in at_points])
    d = (1 - t) * at_points[seg] + t * at_points[seg + 1]
    return a + t * (b - a), d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_builtin_pipes_load_as_worlds(worlds, name) -> None:
    world = worlds[name]
    pipe = builtin_pipe(name)
    assert world.kind == "pipe" and world.name == name and world.feature_names == TOOL_FEATURES
    assert np.array_equal(world.pipe.centerline, pipe.centerline)
    assert world.start.shape == (6,) and world.goal.shape == (6,)
    p, u = split(world.goal, world.weight)
    assert np.allclose(p, pipe.centerline[-1]) and np.isclose(np.linalg.norm(u), 1.0)


@pytest.mark.parametrize("name", ["straight", "multibend"])
def test_a_pipe_file_loads_as_a_world(worlds, name, tmp_path) -> None:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(builtin_pipe(name).to_dict()))
    world = load_pipe_world(str(path))
    assert world.source == str(path) and world.name == name
    assert np.allclose(world.pipe.centerline, worlds[name].pipe.centerline)
    assert np.allclose(world.start, worlds[name].start)
    assert np.allclose(world.goal, worlds[name].goal)


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_features_at_the_ends_and_on_the_centre_line(worlds, name) -> None:
    world = worlds[name]
    ends = world.features(np.vstack([world.opening, world.goal]))
    assert ends.shape == (2, len(TOOL_FEATURES))
    assert np.isclose(ends[0, 0], 0.0, atol=1e-12) and np.isclose(ends[1, 0], 1.0, atol=1e-12)
    assert np.isclose(ends[0, 1], 0.0)  # distance from the pipe: 0 at the opening
    assert np.allclose(ends[:, 2:], 0.0, atol=1e-9)  # on the line, aligned, free
    assert np.isclose(world.features(world.start)[0, 1], 0.5)  # d(s0, opening) / (2 of it)

    rng = np.random.default_rng(20)
    p, d = _on_line(world.pipe.centerline, rng, 40)
    sign = rng.choice([-1.0, 1.0], (40, 1))  # the ring is symmetric: u and -u alike
    f = world.features(embed(p, sign * d, world.weight))
    assert np.allclose(f[:, 2], 0.0, atol=1e-9)
    assert np.allclose(f[:, 3], 0.0, atol=1e-6)
    assert np.all((f[:, 0] > 0) & (f[:, 0] < 1))
    normal = np.cross(d, rng.normal(size=(40, 3)))
    f = world.features(embed(p, normal, world.weight))
    assert np.allclose(f[:, 3], np.pi / 2, atol=1e-6)


@pytest.mark.parametrize("name", ["straight", "bend90", "multibend"])
def test_collision_feature_is_the_scene_check(worlds, name) -> None:
    world = worlds[name]
    rng = np.random.default_rng(21)
    n = 300
    p, _ = _on_line(world.pipe.centerline, rng, n)
    p = p + rng.normal(0.0, 0.05, (n, 3))
    u = rng.normal(size=(n, 3))
    want = ClampPipeScene(builtin_pipe(name)).in_collision(p, u)
    assert 0.1 * n < want.sum() < 0.9 * n  # hits and misses
    states = embed(p, u, world.weight)
    assert np.array_equal(world.in_collision(states), want)
    assert np.array_equal(world.features(states)[:, 4], want.astype(float))
    known = world.features(states, collision=~want)[:, 4]  # given flags are reused
    assert np.array_equal(known, (~want).astype(float))


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_a_move_through_the_wall_is_blocked_and_one_along_the_line_is_not(worlds, name) -> None:
    world = worlds[name]
    line, tang = world.pipe.centerline, world.tangents
    i = len(line) // 2
    c = 0.5 * (line[i - 1] + line[i]) if len(line) > 2 else line.mean(axis=0)
    t = tang[i] if len(line) > 2 else tang[0]
    t = t / np.linalg.norm(t)
    # Threaded: the pipe passes through the ring. Beside: the ring (outer radius R + tube)
    # clears the pipe's surface by a margin. Between them the ring must cut the wall.
    side = CLAMP_RADIUS + CLAMP_TUBE + world.pipe.radius + 0.05
    threaded = embed(c, t, world.weight)
    beside = embed(c + side * side_direction(t), t, world.weight)
    assert not world.in_collision(np.vstack([threaded, beside])).any()
    assert world.blocked(threaded, beside).tolist() == [True]
    assert world.blocked(beside, threaded).tolist() == [True]

    a, b = embed(line[:-1], tang[:-1], world.weight), embed(line[1:], tang[1:], world.weight)
    if name == "straight":  # one long segment: take a short piece of it
        a, b = embed(c - 0.02 * t, t, world.weight)[None], embed(c + 0.02 * t, t, world.weight)
    assert not world.blocked(a, b).any()
    assert world.blocked(np.zeros((0, 6)), np.zeros((0, 6))).shape == (0,)


def test_blocked_checks_each_pair_on_its_own(worlds) -> None:
    world = worlds["straight"]
    c, t = world.pipe.centerline.mean(axis=0), world.tangents[0]
    side = 0.15 * side_direction(t)
    a = np.vstack([embed(c, t), embed(c - 0.02 * t, t), embed(c + side, t)])
    b = np.vstack([embed(c + side, t), embed(c + 0.02 * t, t), embed(c + side + 0.1 * t, t)])
    assert world.blocked(a, b).tolist() == [True, False, False]


@pytest.mark.parametrize("name", ["straight", "bend180"])
def test_to_dict_round_trips(worlds, name) -> None:
    for world in (
        worlds[name],
        pipe_world(builtin_pipe(name), [0.3, 0.1, 0.4, 0.0, 0.0, 2.0], weight=0.2),
    ):
        data = json.loads(json.dumps(world.to_dict()))
        assert data["type"] == "pipe"
        back = pipe_world_from_dict(data, "file.json")
        assert np.allclose(back.start, world.start, atol=1e-12)
        assert np.allclose(back.goal, world.goal, atol=1e-12)
        assert np.array_equal(back.pipe.centerline, world.pipe.centerline)
        assert back.pipe.radius == world.pipe.radius
        assert back.weight == world.weight and back.name == world.name
        assert back.source == "file.json"
    p, u = split(pipe_world(builtin_pipe(name), [0.3, 0.1, 0.4, 0.0, 0.0, 2.0]).start)
    assert np.allclose(p, [0.3, 0.1, 0.4]) and np.allclose(u, [0, 0, 1])


@pytest.mark.parametrize(
    "start",
    [
        [0.4, 0.0, 0.3, 0.0, 1.0],
        [0.4, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0],
        [0.4, 0.0, 0.3, 0.0, 0.0, 0.0],
        [0.4, float("nan"), 0.3, 0.0, 1.0, 0.0],
        [0.4, 0.0, 0.3, 0.0, float("inf"), 0.0],
        "abc",
        [[0.4, 0.0, 0.3, 0.0, 1.0, 0.0]],
    ],
)
def test_a_bad_start_is_named(start) -> None:
    pipe = builtin_pipe("straight")
    with pytest.raises(PipeError, match="start") as err:
        pipe_world(pipe, start)
    assert err.value.field == "start"
    data = {"type": "pipe", "pipe": pipe.to_dict(), "start": start}
    with pytest.raises(PipeError, match="start"):
        pipe_world_from_dict(data, "bad.json")


def test_bad_world_dicts_and_weights_are_named() -> None:
    pipe = builtin_pipe("straight")
    with pytest.raises(PipeError) as err:
        pipe_world_from_dict({"type": "walls", "pipe": pipe.to_dict()}, "w.json")
    assert err.value.field == "type" and "w.json" in str(err.value)
    for weight in (0.0, True, float("nan")):  # a boolean is refused as the pegboard's is
        with pytest.raises(PipeError) as err:
            pipe_world(pipe, weight=weight)
        assert err.value.field == "orientation_weight"


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_default_start_and_expert_demo_are_collision_free(worlds, name) -> None:
    world = worlds[name]
    demo = expert_tool_demo(world)
    assert not world.in_collision(world.start).any()
    assert not world.in_collision(demo).any()
    assert not world.blocked(demo[:-1], demo[1:]).any()
    # The demo's steps are shorter than the blocked check's spacing: check its straight legs
    # (start, approach waypoint, before the opening, the opening, along the line) densely.
    c0, t0 = world.pipe.centerline[0], world.tangents[0]
    pre = embed(c0 - PRE_OPENING * t0, t0, world.weight)
    along = embed(world.pipe.centerline, world.tangents, world.weight)
    legs = np.vstack([world.start, world.approach, pre, along])
    assert not world.in_collision(legs).any()
    assert not world.blocked(legs[:-1], legs[1:]).any()


def test_default_starts_need_no_retreat(worlds) -> None:
    for world in worlds.values():
        assert world.retreat.shape == (0, 6)
        c0, t0 = world.pipe.centerline[0], world.tangents[0]
        p, _ = split(world.approach, world.weight)
        np.testing.assert_allclose(p, c0 - 0.10 * t0 + 0.15 * side_direction(t0), atol=1e-12)


def test_a_start_below_the_pipe_is_guided_round_its_end_unblocked(worlds) -> None:
    # A random initial pose of Table 1 (seed 1): the clamp below the straight pipe, past its
    # opening, tilted. The way to an approach waypoint above the pipe goes through it; this
    # start's guidance approaches from below and every move up to the opening is clear.
    base = worlds["straight"]
    u = np.array([-0.13, 0.35, -0.93])
    world = pipe_world(base.pipe, np.concatenate([[0.399, -0.113, 0.191], u / np.linalg.norm(u)]))
    assert not world.in_collision(world.start[None])[0]
    p, _ = split(world.approach, world.weight)
    assert p[2] < world.pipe.centerline[0, 2]  # on the start's side, below the pipe
    head = world.guidance[: len(world.retreat) + 2]  # start, retreat poses, approach
    assert not world.blocked(head[:-1], head[1:]).any()
    assert not world.in_collision(head).any()
