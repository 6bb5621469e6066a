"""Roadmap sampling: determinism, connectivity, wall-respecting k-NN actions."""

from collections import deque

import numpy as np
import pytest

from cbnirl.sim.geometry import segments_cross
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.features import feature_names, features
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig, build_roadmap, resolve_config
from cbnirl.sim.plane.worlds import World, world_from_dict


def two_wall_world() -> World:
    return world_from_dict(
        {
            "type": "walls",
            "bounds": [0.0, 0.0, 40.0, 30.0],
            "walls": [[[10.0, 0.0], [10.0, 22.0]], [[20.0, 30.0], [20.0, 8.0], [26.0, 5.0]]],
            "start": [3.0, 5.0],
            "goal": [35.0, 25.0],
            "waypoints": [[15.0, 26.0], [22.0, 4.0]],
        }
    )


WORLDS = {
    "semicircle": (semicircle, RoadmapConfig(n_states=800, seed=3)),
    "sinusoid": (lambda: sinusoid(3.0, 3.0, 1.0), RoadmapConfig(n_states=800, seed=3)),
    "two_walls": (two_wall_world, RoadmapConfig(n_states=700, k=8, d_max=1.5, seed=4)),
}


@pytest.fixture(scope="module", params=list(WORLDS))
def built(request) -> tuple[World, RoadmapConfig, Roadmap]:
    make, cfg = WORLDS[request.param]
    world = make()
    return world, resolve_config(world, cfg), build_roadmap(world, cfg, progress=False)


def action_edges(rm: Roadmap) -> tuple[np.ndarray, np.ndarray]:
    """All (s, neighbours[s, a]) pairs except padding."""
    src = np.repeat(np.arange(len(rm.states)), rm.neighbors.shape[1])
    dst = rm.neighbors.ravel()
    move = src != dst
    return src[move], dst[move]


def reachable(adjacency: list[list[int]], start: int) -> np.ndarray:
    seen = np.zeros(len(adjacency), dtype=bool)
    seen[start] = True
    queue = deque([start])
    while queue:
        s = queue.popleft()
        for t in adjacency[s]:
            if not seen[t]:
                seen[t] = True
                queue.append(t)
    return seen


def adjacency(rm: Roadmap, reverse: bool = False) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(len(rm.states))]
    for s, t in zip(*action_edges(rm), strict=True):
        if reverse:
            out[t].append(int(s))
        else:
            out[s].append(int(t))
    return out


def test_start_and_goal_are_states_0_and_1(built) -> None:
    world, _, rm = built
    assert (rm.start, rm.goal) == (0, 1)
    np.testing.assert_array_equal(rm.states[0], world.start)
    np.testing.assert_array_equal(rm.states[1], world.goal)


def test_strongly_connected(built) -> None:
    _, _, rm = built
    forward, backward = adjacency(rm), adjacency(rm, reverse=True)
    assert reachable(forward, rm.start).all()  # every state reachable from the start
    assert reachable(backward, rm.goal).all()  # the goal reachable from every state
    assert reachable(backward, rm.start).all()  # so every state reaches every other


def test_bfs_helper_sees_disconnection() -> None:
    adj = [[1], [0], [0]]  # 2 -> 0, nothing back
    assert not reachable(adj, 0).all()
    assert reachable(adj, 2).all()


def test_no_action_crosses_a_wall(built) -> None:
    world, _, rm = built
    src, dst = action_edges(rm)
    assert not segments_cross(rm.states[src], rm.states[dst], world.segments).any()


def test_actions_no_longer_than_d_max(built) -> None:
    _, cfg, rm = built
    src, dst = action_edges(rm)
    assert np.linalg.norm(rm.states[dst] - rm.states[src], axis=1).max() <= cfg.d_max


def test_shapes_and_dtypes(built) -> None:
    world, cfg, rm = built
    n = len(rm.states)
    assert rm.states.shape == (n, 2)
    assert rm.neighbors.shape == (n, cfg.k)
    assert rm.neighbors.dtype == np.int32
    assert rm.neighbors.min() >= 0 and rm.neighbors.max() < n
    assert rm.feature_names == feature_names(world)
    np.testing.assert_array_equal(rm.features, features(world, rm.states))


def test_padding_is_the_state_itself_at_the_end(built) -> None:
    _, _, rm = built
    own = np.arange(len(rm.states))[:, None]
    pad = rm.neighbors == own
    # Once a row is padded it stays padded: no real action after a padded slot.
    assert not np.any(pad[:, :-1] & ~pad[:, 1:])
    assert not pad[:, 0].any()  # every state has at least one real action
    for row, p in zip(rm.neighbors, pad, strict=True):
        real = row[~p]
        assert len(np.unique(real)) == len(real)


def test_rows_sorted_by_distance(built) -> None:
    _, _, rm = built
    dist = np.linalg.norm(rm.states[rm.neighbors] - rm.states[:, None], axis=-1)
    real = rm.neighbors != np.arange(len(rm.states))[:, None]
    dist = np.where(real, dist, 1e9)  # padding sorts last
    assert np.all(np.diff(dist, axis=1) >= -1e-12)


def test_actions_are_the_nearest_free_neighbours(built) -> None:
    world, cfg, rm = built
    states = rm.states
    pair = np.linalg.norm(states[:, None] - states[None], axis=-1)
    np.fill_diagonal(pair, np.inf)
    rows, cols = np.nonzero(pair < cfg.d_max)
    free = ~segments_cross(states[rows], states[cols], world.segments)
    candidates = np.zeros_like(pair, dtype=bool)
    candidates[rows[free], cols[free]] = True
    for s in range(len(states)):
        order = np.flatnonzero(candidates[s])
        expected = order[np.argsort(pair[s, order])]
        real = rm.neighbors[s][rm.neighbors[s] != s]
        # The nearest free neighbours, in order; equal distances (RRT steps of exactly
        # 0.9 d_max from one state) may come in either order.
        assert set(real) <= set(expected)
        np.testing.assert_allclose(pair[s, real], pair[s, expected[: len(real)]], atol=1e-12)
        if len(real) < cfg.k:
            # Short lists only where there are no more free neighbours (or the k-d search,
            # limited to the 3k nearest, saw mostly blocked ones).
            assert len(expected) == len(real) or (pair[s] < cfg.d_max).sum() > 3 * cfg.k


def test_n_states_reached(built) -> None:
    _, cfg, rm = built
    assert len(rm.states) >= cfg.n_states


def test_boundary_states_are_the_collision_states(built) -> None:
    world, _, rm = built
    np.testing.assert_array_equal(rm.collision, world.in_collision(rm.states))
    assert rm.collision.any()
    assert not rm.collision[[rm.start, rm.goal]].any()
    assert world.in_bounds(rm.states).all()


def test_states_are_distinct(built) -> None:
    # A connect step that does not close its gap must not add the same states again.
    _, _, rm = built
    assert len(np.unique(rm.states, axis=0)) == len(rm.states)


def test_same_seed_same_roadmap() -> None:
    world = sinusoid()
    cfg = RoadmapConfig(n_states=600, seed=11)
    a, b = (build_roadmap(world, cfg, progress=False) for _ in range(2))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.neighbors, b.neighbors)
    np.testing.assert_array_equal(a.collision, b.collision)


def test_different_seed_different_roadmap() -> None:
    world = sinusoid()
    a = build_roadmap(world, RoadmapConfig(n_states=600, seed=11), progress=False)
    b = build_roadmap(world, RoadmapConfig(n_states=600, seed=12), progress=False)
    assert a.states.shape != b.states.shape or not np.array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.states[:2], b.states[:2])  # start and goal stay put


def test_resolve_config_fills_defaults() -> None:
    passage = resolve_config(sinusoid(), RoadmapConfig())
    walls = resolve_config(semicircle(), RoadmapConfig())
    assert walls.sigma == pytest.approx(15.0)  # a quarter of the 60-unit extent
    assert walls.uniform_fraction == pytest.approx(0.3)
    # A passage's samples stay near its 5-unit-wide corridor.
    assert 3.0 < passage.sigma < 4.5
    assert passage.uniform_fraction == pytest.approx(0.1)
    explicit = resolve_config(semicircle(), RoadmapConfig(sigma=2.0, uniform_fraction=0.5))
    assert (explicit.sigma, explicit.uniform_fraction) == (2.0, 0.5)
