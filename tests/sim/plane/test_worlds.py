"""Built-in worlds, the world JSON format and the vectorised world queries."""

import itertools
import json
import math
from importlib import resources

import numpy as np
import pytest

from cbnirl.sim.geometry import (
    cross_pairs,
    nearest_on_segments,
    polyline_segments,
    segments_cross,
)
from cbnirl.sim.plane.builtins import (
    SINUSOID_RANGES,
    load_world,
    semicircle,
    semicircle_dict,
    sinusoid,
    sinusoid_centre,
)
from cbnirl.sim.plane.worlds import World, read_world_file, world_from_dict

CENTRE = np.array([30.0, 15.0])


def walls_world() -> World:
    """A ``walls`` world with several polylines, waypoints and a thick wall."""
    return world_from_dict(
        {
            "type": "walls",
            "bounds": [-5.0, 0.0, 40.0, 30.0],
            "walls": [[[10.0, 0.0], [10.0, 20.0]], [[20.0, 30.0], [20.0, 8.0], [26.0, 5.0]]],
            "start": [2.0, 5.0],
            "goal": [35.0, 25.0],
            "wall_width": 1.5,
            "waypoints": [[15.0, 25.0]],
        },
        "two_walls.json",
    )


@pytest.mark.parametrize(
    ("spec", "kind"),
    [("semicircle", "walls"), ("sinusoid", "passage"), ("sinusoid:h=3,w=3,theta0=1", "passage")],
)
def test_builtins_load(spec: str, kind: str) -> None:
    world = load_world(spec)
    assert isinstance(world, World)
    assert world.kind == kind
    assert world.n_walls == (2 if kind == "passage" else 1)


def test_sinusoid_spec_sets_parameters() -> None:
    assert load_world("sinusoid:h=3,w=3,theta0=1").params == {"h": 3.0, "w": 3.0, "theta0": 1.0}
    assert load_world("sinusoid:w=2").params == {"h": 1.5, "w": 2.0, "theta0": 0.0}
    a, b = load_world("sinusoid:h=3,w=3,theta0=1"), sinusoid(3.0, 3.0, 1.0)
    for wa, wb in zip(a.walls, b.walls, strict=True):
        np.testing.assert_array_equal(wa, wb)


def test_semicircle_matches_spec() -> None:
    world = semicircle()
    np.testing.assert_array_equal(world.bounds, [0.0, 0.0, 60.0, 60.0])
    np.testing.assert_array_equal(world.start, [8.0, 15.0])
    np.testing.assert_array_equal(world.goal, [52.0, 15.0])
    (wall,) = world.walls
    np.testing.assert_allclose(np.linalg.norm(wall - CENTRE, axis=1), 26.4, atol=1e-5)
    assert np.all(wall[:, 1] >= CENTRE[1] - 1e-9)  # upper half
    np.testing.assert_allclose(wall[[0, -1]], [[3.6, 15.0], [56.4, 15.0]], atol=1e-6)
    np.testing.assert_allclose(wall[len(wall) // 2], [30.0, 41.4], atol=1e-6)
    demo = world.demo
    assert demo.shape == (181, 2)
    np.testing.assert_allclose(np.linalg.norm(demo - CENTRE, axis=1), 22.0, atol=1e-5)
    np.testing.assert_allclose(demo[[0, -1]], [world.start, world.goal], atol=1e-6)
    assert np.all(np.diff(np.arctan2(*(demo - CENTRE).T[::-1])) < 0)  # from start to goal
    # Every arc point is 4.4 from the wall (up to the chords of the 181-point polyline).
    np.testing.assert_allclose(world.wall_distances(demo)[:, 0], 4.4, atol=1e-3)


def test_packaged_semicircle_equals_generator() -> None:
    ref = resources.files("cbnirl.sim").joinpath("assets/worlds/semicircle.json")
    assert json.loads(ref.read_text()) == semicircle_dict()


SINUSOID_PARAMS = [(1.5, 1.5, 0.0), (0.5, 3.0, -2.0), (3.0, 3.0, 1.0), (3.0, 0.5, math.pi)]


@pytest.mark.parametrize("params", SINUSOID_PARAMS)
def test_sinusoid_walls_at_half_width_from_centre(params: tuple) -> None:
    world = sinusoid(*params)
    centre = polyline_segments(sinusoid_centre(*params, n=4001))
    for wall in world.walls:
        np.testing.assert_allclose(nearest_on_segments(wall, centre).distance, 2.5, atol=1e-4)
    coarse = sinusoid_centre(*params)
    # From the centre line's own points the walls' chords sit a little closer on the inner side.
    np.testing.assert_allclose(world.wall_distances(coarse), 2.5, atol=2e-3)
    np.testing.assert_allclose(world.start, coarse[0], atol=1e-6)
    np.testing.assert_allclose(world.goal, coarse[-1], atol=1e-6)


def self_intersects(polyline: np.ndarray) -> bool:
    seg = polyline_segments(polyline)
    i, j = np.triu_indices(len(seg), k=2)  # adjacent segments share a vertex
    return bool(cross_pairs(seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1]).any())


def walls_touch(a: np.ndarray, b: np.ndarray) -> bool:
    sa, sb = polyline_segments(a), polyline_segments(b)
    return bool(cross_pairs(sa[:, None, 0], sa[:, None, 1], sb[None, :, 0], sb[None, :, 1]).any())


def box_grid() -> list[tuple[float, float, float]]:
    axes = [np.linspace(*SINUSOID_RANGES[k], 3) for k in ("h", "w", "theta0")]
    return [tuple(float(v) for v in p) for p in itertools.product(*axes)]


@pytest.mark.parametrize("params", box_grid())
def test_sinusoid_walls_never_self_intersect(params: tuple) -> None:
    world = sinusoid(*params)
    left, right = world.walls
    assert not self_intersects(left)
    assert not self_intersects(right)
    assert not walls_touch(left, right)


def test_self_intersection_check_can_fail() -> None:
    assert self_intersects(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, -1.0]]))
    assert not self_intersects(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [3.0, -1.0]]))


def assert_same_world(a: World, b: World) -> None:
    assert (a.kind, a.name, a.wall_width, a.params) == (b.kind, b.name, b.wall_width, b.params)
    for name in ("bounds", "start", "goal", "waypoints"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert len(a.walls) == len(b.walls)
    for wa, wb in zip(a.walls, b.walls, strict=True):
        np.testing.assert_array_equal(wa, wb)
    assert (a.demo is None) == (b.demo is None)
    if a.demo is not None:
        np.testing.assert_array_equal(a.demo, b.demo)


WORLDS = {
    "semicircle": semicircle,
    "sinusoid": lambda: sinusoid(3.0, 0.5, 1.0),
    "walls": walls_world,
}


@pytest.mark.parametrize("name", WORLDS)
def test_to_dict_round_trips(name: str) -> None:
    world = WORLDS[name]()
    assert_same_world(world, world_from_dict(world.to_dict()))


@pytest.mark.parametrize("name", WORLDS)
def test_json_file_round_trip(name: str, tmp_path) -> None:
    world = WORLDS[name]()
    path = tmp_path / "world.json"
    path.write_text(json.dumps(world.to_dict()))
    back = read_world_file(path)
    assert_same_world(world, back)
    assert back.source == str(path)
    assert_same_world(world, load_world(str(path)))


def test_name_defaults_to_file_stem(tmp_path) -> None:
    data = walls_world().to_dict()
    del data["name"]
    path = tmp_path / "my_maze.json"
    path.write_text(json.dumps(data))
    assert read_world_file(path).name == "my_maze"


def test_guidance_path() -> None:
    world = walls_world()
    np.testing.assert_array_equal(world.guidance, [[2.0, 5.0], [15.0, 25.0], [35.0, 25.0]])


def query_points(world: World, seed: int, n: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = world.bounds[:2], world.bounds[2:]
    points = rng.uniform(lo - 2.0, hi + 2.0, (n, 2))
    # Points near the walls, where collision and nearest-point answers change.
    walls = np.concatenate(world.walls)
    near = walls[rng.integers(0, len(walls), n // 3)] + rng.normal(0.0, 0.6, (n // 3, 2))
    return np.vstack([points, near])


@pytest.mark.parametrize("name", WORLDS)
def test_vectorised_queries_match_point_loops(name: str) -> None:
    world = WORLDS[name]()
    pts = query_points(world, seed=len(name))
    collision = np.array([world.in_collision(p[None])[0] for p in pts])
    dists = np.array([world.wall_distances(p[None])[0] for p in pts])
    nearest = np.array([world.nearest_wall_point(p[None])[0] for p in pts])
    inside = np.array([world.in_bounds(p[None])[0] for p in pts])
    np.testing.assert_array_equal(world.in_collision(pts), collision)
    np.testing.assert_array_equal(world.wall_distances(pts), dists)
    np.testing.assert_array_equal(world.nearest_wall_point(pts), nearest)
    np.testing.assert_array_equal(world.in_bounds(pts), inside)
    assert 0 < collision.sum() < len(pts)
    assert 0 < inside.sum() < len(pts)


@pytest.mark.parametrize("name", WORLDS)
def test_queries_agree_with_their_definitions(name: str) -> None:
    world = WORLDS[name]()
    pts = query_points(world, seed=7)
    dists = world.wall_distances(pts)
    # Nearest wall point is at the smallest of the per-wall distances.
    np.testing.assert_allclose(
        np.linalg.norm(world.nearest_wall_point(pts) - pts, axis=1), dists.min(axis=1)
    )
    np.testing.assert_array_equal(
        world.in_collision(pts), dists.min(axis=1) < 0.5 * world.wall_width
    )
    for j, wall in enumerate(world.walls):
        brute = [segment_by_segment(p, wall) for p in pts[:40]]
        np.testing.assert_allclose(dists[:40, j], brute)


def segment_by_segment(point: np.ndarray, wall: np.ndarray) -> float:
    """Distance to a polyline as the smallest distance to any one of its segments."""
    return min(
        nearest_on_segments(point[None], s[None]).distance[0] for s in polyline_segments(wall)
    )


@pytest.mark.parametrize("name", WORLDS)
def test_blocked_matches_per_move_loop(name: str) -> None:
    world = WORLDS[name]()
    rng = np.random.default_rng(11)
    p0 = query_points(world, seed=3)
    p1 = p0 + rng.normal(0.0, 2.0, p0.shape)
    loop = np.array([world.blocked(a[None], b[None])[0] for a, b in zip(p0, p1, strict=True)])
    np.testing.assert_array_equal(world.blocked(p0, p1), loop)
    np.testing.assert_array_equal(loop, segments_cross(p0, p1, world.segments))
    assert 0 < loop.sum() < len(loop)
