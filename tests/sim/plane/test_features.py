"""Coordinate-free state features."""

import math

import numpy as np
import pytest

from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.demos import passage_reference
from cbnirl.sim.plane.features import feature_names, features
from cbnirl.sim.plane.worlds import World, world_from_dict

WALLS_NAMES = (
    "dist_goal",
    "dist_start",
    "wall0_dist_start",
    "wall0_dist_middle",
    "wall0_dist_end",
    "wall0_min_dist",
    "wall0_dist_centre",
)
PASSAGE_NAMES = (
    "wall_ratio",
    "dist_start",
    "dist_goal",
    "dist_left_start",
    "dist_left_end",
    "dist_right_start",
    "dist_right_end",
)


def two_wall_world() -> World:
    return world_from_dict(
        {
            "type": "walls",
            "bounds": [0.0, 0.0, 40.0, 30.0],
            "walls": [[[10.0, 0.0], [10.0, 20.0]], [[20.0, 30.0], [20.0, 8.0], [26.0, 5.0]]],
            "start": [2.0, 5.0],
            "goal": [35.0, 25.0],
        }
    )


def random_points(world: World, seed: int, n: int = 200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(world.bounds[:2], world.bounds[2:], (n, 2))


@pytest.mark.parametrize(
    ("make", "names"),
    [(semicircle, WALLS_NAMES), (sinusoid, PASSAGE_NAMES)],
    ids=["walls", "passage"],
)
def test_seven_named_columns(make, names: tuple) -> None:
    world = make()
    assert feature_names(world) == names
    out = features(world, random_points(world, 0))
    assert out.shape == (200, 7)
    assert np.isfinite(out).all()


def test_one_block_of_five_per_wall() -> None:
    world = two_wall_world()
    names = feature_names(world)
    assert len(names) == 12
    assert names[7:] == tuple(n.replace("wall0", "wall1") for n in WALLS_NAMES[2:])
    assert features(world, random_points(world, 1)).shape == (200, 12)


def test_single_point_gives_one_row() -> None:
    world = sinusoid()
    np.testing.assert_array_equal(features(world, world.start), features(world, world.start[None]))


def test_semicircle_columns_by_hand() -> None:
    world = semicircle()
    pts = random_points(world, 2)
    out = features(world, pts)

    def dist(anchor):
        return np.linalg.norm(pts - np.asarray(anchor), axis=1)

    span, diameter, radius = 44.0, 52.8, 26.4
    expected = [
        dist([52.0, 15.0]) / span,
        dist([8.0, 15.0]) / span,
        dist([3.6, 15.0]) / diameter,
        dist([30.0, 41.4]) / diameter,
        dist([56.4, 15.0]) / diameter,
        world.wall_distances(pts)[:, 0] / radius,
        dist([30.0, 15.0]) / radius,
    ]
    np.testing.assert_allclose(out, np.stack(expected, axis=1), atol=1e-6)
    # The analytic wall: the polyline's distance is that to the circle, or to an end point below.
    r = dist([30.0, 15.0])
    above = pts[:, 1] >= 15.0
    np.testing.assert_allclose(out[above, 5], np.abs(r[above] - radius) / radius, atol=1e-4)


def test_passage_columns_by_hand() -> None:
    world = sinusoid(2.0, 1.0, 0.5)
    pts = random_points(world, 3)
    out = features(world, pts)
    d = world.wall_distances(pts)
    span = np.linalg.norm(world.goal - world.start)
    (left, right) = world.walls
    np.testing.assert_allclose(out[:, 0], d[:, 0] / (d[:, 0] + d[:, 1]))
    anchors = [world.start, world.goal, left[0], left[-1], right[0], right[-1]]
    for col, anchor in enumerate(anchors, start=1):
        np.testing.assert_allclose(out[:, col], np.linalg.norm(pts - anchor, axis=1) / span)


def test_semicircle_arc_constant_features() -> None:
    world = semicircle()
    out = features(world, world.demo)
    names = feature_names(world)
    min_dist = out[:, names.index("wall0_min_dist")]
    centre = out[:, names.index("wall0_dist_centre")]
    np.testing.assert_allclose(min_dist, 4.4 / 26.4, atol=1e-5)
    np.testing.assert_allclose(centre, 22.0 / 26.4, atol=1e-6)
    # The others vary along the arc.
    others = np.delete(out, [names.index("wall0_min_dist"), names.index("wall0_dist_centre")], 1)
    assert np.all(others.std(axis=0) > 0.05)


@pytest.mark.parametrize("params", [(1.5, 1.5, 0.0), (3.0, 3.0, 1.0), (0.5, 2.0, -math.pi)])
def test_passage_ratio_half_along_reference(params: tuple) -> None:
    world = sinusoid(*params)
    ref = passage_reference(world)
    ratio = features(world, ref)[:, feature_names(world).index("wall_ratio")]
    np.testing.assert_allclose(ratio, 0.5, atol=1e-3)
    # and not elsewhere: off the centre line the ratio moves away from one half.
    shifted = features(world, ref[1:-1] + [0.0, 1.0])[:, 0]
    assert np.all(np.abs(shifted - 0.5) > 0.05)


def rigid(angle: float, shift: np.ndarray):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return lambda p: np.asarray(p, float) @ rot.T + shift


def moved_world(world: World, move) -> World:
    data = world.to_dict()
    for key in ("start", "goal"):
        data[key] = move(data[key]).tolist()
    data["walls"] = [move(w).tolist() for w in data["walls"]]
    for key in ("waypoints", "demo"):
        if key in data:
            data[key] = move(data[key]).tolist()
    data["bounds"] = [-1000.0, -1000.0, 1000.0, 1000.0]
    return world_from_dict(data)


WORLDS = {
    "semicircle": semicircle,
    "sinusoid": lambda: sinusoid(2.5, 2.0, 1.0),
    "two": two_wall_world,
}


@pytest.mark.parametrize("name", WORLDS)
@pytest.mark.parametrize("seed", range(2))
def test_features_are_coordinate_free(name: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    world = WORLDS[name]()
    move = rigid(rng.uniform(-math.pi, math.pi), rng.uniform(-300.0, 300.0, 2))
    pts = random_points(world, seed + 10)
    before = features(world, pts)
    after = features(moved_world(world, move), move(pts))
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-9)


def test_moved_world_really_moved() -> None:
    world = semicircle()
    moved = moved_world(world, rigid(1.0, np.array([100.0, -50.0])))
    pts = random_points(world, 4)
    # Same coordinates in the moved world give different features: the test above is not vacuous.
    assert np.abs(features(moved, pts) - features(world, pts)).max() > 0.1
