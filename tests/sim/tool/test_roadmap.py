"""Tool-pose roadmaps: reproducible, strongly connected, a co-axial band along the pipe."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from cbnirl.inference.replay.predict import reachable
from cbnirl.sim.errors import RoadmapError
from cbnirl.sim.pipe.world import TOOL_FEATURES, load_pipe_world
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap

SMALL = ToolRoadmapConfig(n_states=1000, seed=3)


@pytest.fixture(scope="module")
def worlds():
    return {name: load_pipe_world(name) for name in ("straight", "bend90")}


@pytest.fixture(scope="module")
def roadmap(worlds):
    return build_tool_roadmap(worlds["bend90"], SMALL, progress=False)


def test_same_seed_same_roadmap_other_seed_other_roadmap(worlds, roadmap) -> None:
    again = build_tool_roadmap(worlds["bend90"], SMALL, progress=False)
    for field in ("states", "neighbors", "features", "collision"):
        assert np.array_equal(getattr(again, field), getattr(roadmap, field))
    other = build_tool_roadmap(
        worlds["bend90"], ToolRoadmapConfig(n_states=1000, seed=4), progress=False
    )
    assert other.states.shape != roadmap.states.shape or not np.array_equal(
        other.states, roadmap.states
    )


def test_start_goal_and_shapes(worlds, roadmap) -> None:
    world = worlds["bend90"]
    n = len(roadmap.states)
    assert n >= SMALL.n_states
    assert roadmap.start == 0 and roadmap.goal == 1
    assert np.array_equal(roadmap.states[0], world.start)
    assert np.array_equal(roadmap.states[1], world.goal)
    assert roadmap.states.shape == (n, 6)
    assert roadmap.neighbors.shape == (n, SMALL.k) and roadmap.neighbors.dtype == np.int32
    assert roadmap.features.shape == (n, len(TOOL_FEATURES))
    assert roadmap.feature_names == TOOL_FEATURES
    assert roadmap.collision.shape == (n,) and roadmap.collision.dtype == bool


def test_neighbours_are_the_nearest_within_d_max_padded_with_self(roadmap) -> None:
    s, nb = roadmap.states, roadmap.neighbors
    n, k = nb.shape
    dist = np.linalg.norm(s[:, None] - s[None], axis=2)
    np.fill_diagonal(dist, np.inf)
    padded = 0
    for i in range(n):
        others = nb[i][nb[i] != i]
        # Actions first, then only self-padding.
        assert np.all(nb[i, : len(others)] != i) and np.all(nb[i, len(others) :] == i)
        assert len(set(others.tolist())) == len(others)
        assert np.all(dist[i, others] <= SMALL.d_max + 1e-12)
        want = np.argsort(dist[i])[:k]
        want = want[dist[i, want] <= SMALL.d_max]
        assert set(others.tolist()) == set(want.tolist())
        padded += len(others) < k
    assert 0 < padded < n  # both full and padded rows occur


def test_roadmap_is_strongly_connected(roadmap) -> None:
    nb = roadmap.neighbors
    n, k = nb.shape
    graph = csr_matrix((np.ones(n * k), (np.repeat(np.arange(n), k), nb.ravel())), shape=(n, n))
    count, _ = connected_components(graph, directed=True, connection="strong")
    assert count == 1


def test_collision_flags_and_features_match_the_world(worlds, roadmap) -> None:
    world = worlds["bend90"]
    hit = world.in_collision(roadmap.states)
    assert np.array_equal(roadmap.collision, hit)
    assert 0 < hit.sum() < len(hit)  # boundary states are kept, but not all
    assert np.allclose(roadmap.features, world.features(roadmap.states), atol=1e-12)
    assert np.array_equal(roadmap.features[:, 4], hit.astype(float))


def _band_links(world, roadmap, alignment: float, orientation: float) -> bool:
    """Does the co-axial band link the state nearest the opening to the goal, in band only?"""
    f = roadmap.features
    band = (f[:, 2] <= alignment) & (f[:, 3] <= orientation) & (f[:, 4] == 0)
    near_open = int(np.argmin(np.linalg.norm(roadmap.states - world.opening, axis=1)))
    near_goal = int(np.argmin(np.linalg.norm(roadmap.states - world.goal, axis=1)))
    assert near_goal == roadmap.goal
    assert np.linalg.norm(roadmap.states[near_open] - world.opening) < 0.01
    assert band[near_open] and band[near_goal]
    assert not band[roadmap.start]  # the start (tilted, beside the pipe) is off the band
    return bool(reachable(roadmap.neighbors, band, near_open)[near_goal])


@pytest.mark.parametrize("name", ["straight", "bend90"])
def test_the_co_axial_band_links_opening_and_goal(worlds, name) -> None:
    # A band as wide as the tube samples' spread (2 x tube_sigma, tube_angle).
    cfg = ToolRoadmapConfig(n_states=2000, seed=1)
    rm = build_tool_roadmap(worlds[name], cfg, progress=False)
    assert _band_links(worlds[name], rm, 2 * cfg.tube_sigma, cfg.tube_angle)


@pytest.mark.xfail(
    strict=True,
    reason="a band narrower than the tube samples' tilt (0.08 < tube_angle 0.15 rad) holds ~7% "
    "of them; with k = 12 a band state has ~1 band neighbour, so the band falls apart "
    "(at n_states 5000 too; k = 30 mostly links it)",
)
@pytest.mark.parametrize("name", ["straight", "bend90"])
def test_a_narrow_co_axial_band_links_opening_and_goal(worlds, name) -> None:
    rm = build_tool_roadmap(worlds[name], ToolRoadmapConfig(n_states=2000, seed=1), progress=False)
    assert _band_links(worlds[name], rm, 0.012, 0.08)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_states", 1),
        ("k", 0),
        ("d_max", 0.0),
        ("tube_fraction", 1.5),
        ("uniform_fraction", 0.6),
        ("keep_collision", -0.1),
        ("max_rounds", 0),
    ],
)
def test_bad_config_is_named(worlds, field, value) -> None:
    cfg = ToolRoadmapConfig(**{"n_states": 200, field: value})
    with pytest.raises(RoadmapError) as err:
        cfg.validate()
    assert err.value.field == field and field in str(err.value)
    with pytest.raises(RoadmapError, match=field):
        build_tool_roadmap(worlds["straight"], cfg, progress=False)
