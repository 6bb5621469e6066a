"""Expert demonstrations: the passage reference path and demonstration files."""

import math
from pathlib import Path

import numpy as np
import pytest

from cbnirl.sim.errors import DemoError
from cbnirl.sim.geometry import nearest_on_segments, polyline_segments
from cbnirl.sim.plane.builtins import semicircle, sinusoid, sinusoid_centre
from cbnirl.sim.plane.demos import (
    DEMO_POINTS,
    expert_demo,
    load_demo,
    passage_reference,
    reference_path,
)
from cbnirl.sim.plane.worlds import world_from_dict

PARAMS = [
    (1.5, 1.5, 0.0),
    (0.5, 0.5, -math.pi),
    (3.0, 3.0, 1.0),
    (3.0, 0.5, math.pi),
    (1.0, 3.0, -2),
]


@pytest.fixture(scope="module", params=PARAMS, ids=str)
def passage(request):
    world = sinusoid(*request.param)
    return request.param, world, passage_reference(world)


def test_reference_starts_and_ends_at_start_and_goal(passage) -> None:
    _, world, ref = passage
    assert ref.shape == (DEMO_POINTS, 2)
    np.testing.assert_allclose(ref[0], world.start, atol=1e-12)
    np.testing.assert_allclose(ref[-1], world.goal, atol=1e-12)


def test_reference_keeps_equal_clearance(passage) -> None:
    _, world, ref = passage
    d = world.wall_distances(ref)
    np.testing.assert_allclose(d[:, 0] / d.sum(axis=1), 0.5, atol=1e-3)


def test_reference_follows_the_analytic_centre_line(passage) -> None:
    params, _, ref = passage
    centre = sinusoid_centre(*params, n=4001)
    assert nearest_on_segments(ref, polyline_segments(centre)).distance.max() < 1e-2
    # ... all of it, not just a piece: it advances monotonically in x from one end to the other.
    assert np.all(np.diff(ref[:, 0]) > 0)


def test_reference_is_evenly_spaced(passage) -> None:
    _, _, ref = passage
    steps = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    np.testing.assert_allclose(steps, steps.mean(), rtol=1e-2)


def test_reference_point_count() -> None:
    world = sinusoid()
    assert passage_reference(world, n_points=50).shape == (50, 2)


def test_passage_expert_is_its_reference() -> None:
    world = sinusoid(2.0, 1.0, 0.3)
    np.testing.assert_array_equal(expert_demo(world), passage_reference(world))
    np.testing.assert_array_equal(reference_path(world), passage_reference(world))


def test_embedded_demo_wins() -> None:
    world = semicircle()
    np.testing.assert_array_equal(expert_demo(world), world.demo)
    np.testing.assert_array_equal(reference_path(world), world.demo)


def walls_world_without_demo():
    data = semicircle().to_dict()
    del data["demo"]
    return world_from_dict(data, "no_demo.json")


def test_walls_world_without_demo_has_no_expert() -> None:
    world = walls_world_without_demo()
    with pytest.raises(DemoError) as err:
        expert_demo(world)
    assert (err.value.source, err.value.field) == ("no_demo.json", "demo")
    assert reference_path(world) is None


def test_reference_path_needs_a_passage() -> None:
    with pytest.raises(DemoError) as err:
        passage_reference(semicircle())
    assert err.value.field == "type"


def random_demo(seed: int, n: int = 37, dim: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 30.0 + np.cumsum(rng.normal(0.0, 0.7, (n, dim)), axis=0)


@pytest.mark.parametrize("seed", range(3))
def test_csv_round_trip(seed: int, tmp_path: Path) -> None:
    demo = random_demo(seed)
    path = tmp_path / "demo.csv"
    np.savetxt(path, demo, delimiter=",", header="x,y", comments="", fmt="%.17g")
    np.testing.assert_array_equal(load_demo(path), demo)
    np.testing.assert_array_equal(load_demo(str(path), world=semicircle()), demo)


@pytest.mark.parametrize("seed", range(3))
def test_npy_round_trip(seed: int, tmp_path: Path) -> None:
    demo = random_demo(seed)
    path = tmp_path / "demo.npy"
    np.save(path, demo)
    out = load_demo(path, world=semicircle())
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, demo)


def test_npy_integers_become_floats(tmp_path: Path) -> None:
    path = tmp_path / "demo.npy"
    np.save(path, np.array([[1, 2], [3, 4], [5, 6]], dtype=np.int16))
    out = load_demo(path)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [[1, 2], [3, 4], [5, 6]])


def test_csv_tolerates_spaces_and_blank_lines(tmp_path: Path) -> None:
    path = tmp_path / "demo.csv"
    path.write_text("x, y\n1.5, 2\n\n3,-4e-1\n")
    np.testing.assert_array_equal(load_demo(path), [[1.5, 2.0], [3.0, -0.4]])


@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_three_dimensional_demo(suffix: str, tmp_path: Path) -> None:
    demo = random_demo(7, dim=3)
    path = tmp_path / f"demo{suffix}"
    if suffix == ".npy":
        np.save(path, demo)
    else:
        np.savetxt(path, demo, delimiter=",", header="x,y,z", comments="", fmt="%.17g")
    np.testing.assert_array_equal(load_demo(path, dim=3), demo)
    with pytest.raises(DemoError):
        load_demo(path, dim=2)
