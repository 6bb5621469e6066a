"""From a world and a demonstration to the model's Problem."""

import dataclasses
import functools
from collections import deque

import numpy as np
import pytest

from cbnirl.inference.problem import BAND_GAP, Prepared, ProblemConfig, make_problem, prepare
from cbnirl.models.errors import ModelInputError
from cbnirl.models.mdp import constraint_mask
from cbnirl.models.problem import Problem, validate_problem
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.roadmap import RoadmapConfig

WORLDS = {
    "semicircle": (semicircle, 2500, ("wall0_min_dist", "wall0_dist_centre")),
    "sinusoid": (lambda: sinusoid(3.0, 3.0, 1.0), 1000, ("wall_ratio",)),
    "sinusoid_default": (sinusoid, 1200, ("wall_ratio",)),
}


def config(n_states: int, seed: int = 1, **kwargs) -> ProblemConfig:
    return ProblemConfig(roadmap=RoadmapConfig(n_states=n_states, seed=seed), **kwargs)


@functools.cache
def prepared_world(name: str) -> Prepared:
    make, n, _ = WORLDS[name]
    return prepare(make(), config=config(n), progress=False)


def remake(name: str, **changes) -> Problem:
    """The problem of a prepared world's roadmap and demonstration under another config."""
    prep = prepared_world(name)
    cfg = dataclasses.replace(prep.config, **changes)
    return make_problem(prep.world, prep.roadmap, prep.demo, cfg)[0]


@pytest.fixture(params=list(WORLDS))
def prepared(request) -> tuple[Prepared, tuple[str, ...]]:
    return prepared_world(request.param), WORLDS[request.param][2]


def test_problem_is_valid(prepared) -> None:
    prep, _ = prepared
    assert isinstance(prep.problem, Problem)
    validate_problem(prep.problem)


def test_candidate_features(prepared) -> None:
    prep, expected = prepared
    p = prep.problem
    assert tuple(p.feature_names[i] for i in p.candidate_features) == expected


def test_problem_carries_roadmap_and_observations(prepared) -> None:
    prep, _ = prepared
    p, rm, demo = prep.problem, prep.roadmap, prep.demo
    np.testing.assert_array_equal(p.states, rm.states)
    np.testing.assert_array_equal(p.neighbors, rm.neighbors)
    np.testing.assert_array_equal(p.features, rm.features)
    assert (p.start, p.goal, p.feature_names) == (rm.start, rm.goal, rm.feature_names)
    np.testing.assert_array_equal(p.obs_states, demo.states)
    np.testing.assert_array_equal(p.obs_actions, demo.actions)
    assert (p.gamma, p.p_success) == (0.95, 1.0)


def test_feature_grid_has_m_rows_from_the_demonstration(prepared) -> None:
    prep, _ = prepared
    p, visited = prep.problem, prep.demo.visited
    cand = p.candidate_features
    assert p.feature_grid.shape == (prep.config.grid_size, len(cand))
    # "even": the selected features of visited states evenly spaced along the demonstration.
    idx = np.rint(np.linspace(0, len(visited) - 1, prep.config.grid_size)).astype(int)
    np.testing.assert_array_equal(p.feature_grid, p.features[visited[idx]][:, cand])


def test_zeta_one_positive_tolerance_per_candidate(prepared) -> None:
    prep, _ = prepared
    p = prep.problem
    assert p.zeta.shape == p.candidate_features.shape
    assert np.all(p.zeta >= prep.config.zeta_min)


def test_subgoals_are_distinct_visited_states_in_order(prepared) -> None:
    """Every state the demonstration visits, its final one (which has no action) included."""
    prep, _ = prepared
    p = prep.problem
    expected = []
    for s in prep.demo.visited.tolist():
        if s not in expected:
            expected.append(s)
    assert p.subgoals.tolist() == expected
    assert p.subgoals.dtype == np.int32
    assert p.subgoals[-1] == prep.demo.visited[-1]


def band_reach(neighbors: np.ndarray, mask: np.ndarray, source: int) -> np.ndarray:
    """States reachable from ``source`` moving only into band states."""
    seen = np.zeros(len(mask), dtype=bool)
    seen[source] = True
    queue = deque([source])
    while queue:
        s = queue.popleft()
        for t in neighbors[s]:
            if mask[t] and not seen[t]:
                seen[t] = True
                queue.append(t)
    return seen


def stretch(inside: np.ndarray, i0: int, gap: int) -> tuple[int, int]:
    """First and last in-band index of the run through ``i0`` (in band), bridging up to ``gap``
    consecutive outsiders."""
    idx = np.flatnonzero(inside)
    lo = hi = int(np.searchsorted(idx, i0))
    assert idx[lo] == i0
    while lo > 0 and idx[lo] - idx[lo - 1] <= gap + 1:
        lo -= 1
    while hi < len(idx) - 1 and idx[hi + 1] - idx[hi] <= gap + 1:
        hi += 1
    return int(idx[lo]), int(idx[hi])


def test_stretch_helper() -> None:
    inside = np.array([1, 0, 1, 1, 0, 0, 0, 0, 1, 1, 0, 1], dtype=bool)
    assert stretch(inside, 3, gap=0) == (2, 3)
    assert stretch(inside, 3, gap=1) == (0, 3)
    assert stretch(inside, 3, gap=4) == (0, 11)
    assert stretch(inside, 9, gap=3) == (8, 11)


def test_demonstration_band_links_its_subgoals(prepared) -> None:
    # docs/architecture.md, "Roadmap": the roadmap's density must keep every constraint band of
    # the demonstration connected.
    prep, _ = prepared
    p, visited = prep.problem, prep.demo.visited
    idx = np.rint(np.linspace(0, len(visited) - 1, len(p.feature_grid))).astype(int)
    for m, centre in enumerate(p.feature_grid):
        mask = constraint_mask(p.features, p.candidate_features, centre, p.zeta)
        inside = mask[visited]
        assert inside[idx[m]]  # the grid point's own state is in its band
        lo, hi = stretch(inside, int(idx[m]), BAND_GAP)
        reach = band_reach(p.neighbors, mask, int(visited[lo]))
        assert reach[visited[hi]], f"band {m}: {visited[lo]} does not reach {visited[hi]}"
        members = visited[lo : hi + 1][inside[lo : hi + 1]]
        assert reach[members].all(), f"band {m} leaves out some of its subgoals"


def test_band_check_can_fail(prepared) -> None:
    # A zeta far below the roadmap's resolution leaves bands too thin to link.
    prep, _ = prepared
    p, visited = prep.problem, prep.demo.visited
    centre = p.feature_grid[len(p.feature_grid) // 2]
    mask = constraint_mask(p.features, p.candidate_features, centre, p.zeta * 1e-4)
    inside = mask[visited]
    lo, hi = stretch(inside, int(np.flatnonzero(inside)[0]), BAND_GAP)
    assert lo == hi or not band_reach(p.neighbors, mask, int(visited[lo]))[visited[hi]]


def test_bands_reported_linked(prepared) -> None:
    prep, _ = prepared
    assert prep.bands["bands_linked"] == [True] * prep.config.grid_size


def test_explicit_features_override_selection() -> None:
    # A threshold this small selects nothing on its own ...
    none = remake("sinusoid_default", threshold=1e-9)
    assert none.candidate_features.size == 0
    assert none.feature_grid.shape == (0, 0)
    assert none.zeta.shape == (0,)
    validate_problem(none)
    # ... the override picks the named features, in the order given.
    forced = remake("sinusoid_default", threshold=1e-9, features=("wall_ratio",))
    assert forced.candidate_features.tolist() == [0]
    assert forced.feature_grid.shape == (10, 1)
    two = remake("sinusoid_default", features=("dist_goal", "wall_ratio"))
    assert [two.feature_names[i] for i in two.candidate_features] == ["dist_goal", "wall_ratio"]
    assert two.feature_grid.shape == (10, 2)
    validate_problem(two)


def test_explicit_features_through_prepare() -> None:
    cfg = config(1000, seed=2, threshold=1e-9, features=("wall_ratio",))
    p = prepare(sinusoid(), config=cfg, progress=False).problem
    assert p.candidate_features.tolist() == [0]
    validate_problem(p)


@pytest.mark.parametrize(
    ("name", "features"),
    [("semicircle", ("wall_ratio",)), ("sinusoid", ("wall_ratio", "nope"))],
    ids=["other-world", "typo"],
)
def test_unknown_feature_raises(name: str, features: tuple) -> None:
    with pytest.raises(ModelInputError, match="unknown feature"):
        remake(name, features=features)


@pytest.mark.parametrize("zeta", [0.0, -1.0, "tight"])
def test_bad_zeta_raises(zeta) -> None:
    with pytest.raises(ModelInputError, match="zeta"):
        remake("sinusoid_default", zeta=zeta)


def test_fixed_zeta_is_used() -> None:
    prep = prepared_world("sinusoid_default")
    cfg = dataclasses.replace(prep.config, zeta=0.3)
    problem, bands = make_problem(prep.world, prep.roadmap, prep.demo, cfg)
    np.testing.assert_array_equal(problem.zeta, [0.3])
    assert bands["zeta_scale"] is None
    assert len(bands["bands_linked"]) == 10


def test_kmeans_grid() -> None:
    problem = remake("semicircle", grid_method="kmeans")
    assert problem.feature_grid.shape == (10, 2)
    validate_problem(problem)


def test_given_demonstration_is_used() -> None:
    world = sinusoid()
    path = np.stack([np.linspace(5.0, 55.0, 30), np.full(30, 30.0)], axis=1)
    path[0], path[-1] = world.start, world.goal
    prep = prepare(world, demo_path=path, config=config(1000), progress=False)
    np.testing.assert_array_equal(prep.demo.path, path)
    validate_problem(prep.problem)


def test_same_seed_same_problem() -> None:
    world = semicircle()
    a, b = (prepare(world, config=config(1000, seed=4), progress=False).problem for _ in range(2))
    for name, x in a._asdict().items():
        y = getattr(b, name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert x == y, name


def test_different_seed_different_problem() -> None:
    a = prepared_world("semicircle").problem  # seed 1
    b = prepare(semicircle(), config=config(1000, seed=5), progress=False).problem
    assert a.states.shape != b.states.shape or not np.array_equal(a.states, b.states)
