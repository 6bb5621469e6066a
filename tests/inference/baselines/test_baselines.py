"""MaxEnt and Deep MaxEnt baselines: fits on a gridworld and the semicircle, greedy rollouts."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.inference import baselines as bl
from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.models.errors import ModelInputError
from cbnirl.sim.plane.builtins import load_world
from cbnirl.sim.plane.roadmap import RoadmapConfig

SIZE = 5


def grid_neighbors(size: int = SIZE) -> np.ndarray:
    """4-connected grid; moves off the edge are padded self-loops (no action)."""
    s = np.arange(size * size)
    x, y = s % size, s // size
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    cols = []
    for dx, dy in moves:
        nx, ny = x + dx, y + dy
        inside = (nx >= 0) & (nx < size) & (ny >= 0) & (ny < size)
        cols.append(np.where(inside, ny * size + nx, s))
    return np.stack(cols, axis=1).astype(np.int32)


def grid_demo(size: int = SIZE) -> np.ndarray:
    """Bottom row left to right, then up the right edge."""
    return np.concatenate([np.arange(size), (size - 1) + size * np.arange(1, size)])


def assert_roadmap_path(neighbors: np.ndarray, rollout: bl.Rollout, start: int) -> None:
    path = rollout.states
    assert path[0] == start
    assert len(np.unique(path)) == len(path)
    for s, t in zip(path[:-1], path[1:], strict=True):
        assert t != s and t in neighbors[s]


@pytest.fixture(scope="module")
def semicircle():
    cfg = ProblemConfig(roadmap=RoadmapConfig(n_states=2500))
    return prepare(load_world("semicircle"), None, cfg, progress=False)


def test_maxent_learns_the_demonstrated_route_on_a_grid():
    nb = grid_neighbors()
    demo = grid_demo()
    on_route = np.isin(np.arange(SIZE * SIZE), demo).astype(float)[:, None]
    res = bl.fit_maxent(nb, on_route, 0, SIZE * SIZE - 1, demo, bl.MaxEntConfig(iterations=150))
    assert res.weights.shape == (2,)
    assert res.weights[0] > 0  # the route's feature is rewarded
    assert res.history.loss[-1] < res.history.loss[0]
    roll = bl.greedy_rollout(nb, res.reward, 0, SIZE * SIZE - 1)
    assert roll.reached_goal and roll.stop == "goal"
    np.testing.assert_array_equal(roll.states, demo)


def test_fit_history_and_reproducibility_on_a_grid():
    nb = grid_neighbors()
    demo = grid_demo()
    feats = np.random.default_rng(0).normal(size=(SIZE * SIZE, 3))
    goal = SIZE * SIZE - 1
    cfg = bl.MaxEntConfig(iterations=20, init_std=0.1, seed=3)
    a = bl.fit_maxent(nb, feats, 0, goal, demo, cfg)
    b = bl.fit_maxent(nb, feats, 0, goal, demo, cfg)
    c = bl.fit_maxent(nb, feats, 0, goal, demo, bl.MaxEntConfig(iterations=20, init_std=0.1))
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(a.history.loss, b.history.loss)
    assert not np.array_equal(a.reward, c.reward)
    for field in a.history:
        assert field.shape == (20,) and np.all(np.isfinite(field))
    assert a.horizon == int(np.ceil(6.0 * len(demo)))
    np.testing.assert_allclose(a.feature_mean, feats.mean(axis=0))
    plain = bl.fit_maxent(
        nb, feats, 0, goal, demo, bl.MaxEntConfig(iterations=5, standardize=False, bias=False)
    )
    assert plain.weights.shape == (3,)
    np.testing.assert_array_equal(plain.feature_scale, np.ones(3))

    dcfg = bl.DeepMaxEntConfig(iterations=10, hidden=(8, 8), seed=5)
    d1 = bl.fit_deep_maxent(nb, feats, 0, goal, demo, dcfg)
    d2 = bl.fit_deep_maxent(nb, feats, 0, goal, demo, dcfg)
    d3 = bl.fit_deep_maxent(
        nb, feats, 0, goal, demo, bl.DeepMaxEntConfig(iterations=10, hidden=(8, 8))
    )
    np.testing.assert_array_equal(d1.reward, d2.reward)
    assert not np.allclose(d1.reward, d3.reward)
    assert [w.shape for w, _ in d1.params] == [(3, 8), (8, 8), (8, 1)]


def test_semicircle_maxent_reduces_loss_and_reaches_goal(semicircle):
    rm, demo = semicircle.roadmap, semicircle.demo
    res = bl.fit_maxent(
        rm.neighbors, rm.features, rm.start, rm.goal, demo.visited, bl.MaxEntConfig(iterations=60)
    )
    loss = res.history.loss
    assert loss[-1] < loss[0] - 10
    assert np.mean(loss[-10:]) < np.mean(loss[10:20])
    assert res.history.grad_norm[-1] < 0.2 * res.history.grad_norm[0]
    assert res.reward.shape == (len(rm.states),) and np.all(np.isfinite(res.reward))
    assert res.weights.shape == (rm.features.shape[1] + 1,)
    roll = bl.greedy_rollout(rm.neighbors, res.reward, rm.start, rm.goal)
    assert roll.reached_goal
    assert_roadmap_path(rm.neighbors, roll, rm.start)
    assert roll.states[-1] == rm.goal


def test_semicircle_deep_maxent_reduces_loss_and_reaches_goal(semicircle):
    rm, demo = semicircle.roadmap, semicircle.demo
    cfg = bl.DeepMaxEntConfig(iterations=60)
    res = bl.fit_deep_maxent(rm.neighbors, rm.features, rm.start, rm.goal, demo.visited, cfg)
    loss = res.history.loss
    assert loss[-1] < loss[0] - 10
    assert np.mean(loss[-10:]) < np.mean(loss[10:20])
    assert np.all(np.isfinite(res.reward))
    roll = bl.greedy_rollout(rm.neighbors, res.reward, rm.start, rm.goal)
    assert roll.reached_goal
    assert_roadmap_path(rm.neighbors, roll, rm.start)


def diamond() -> np.ndarray:
    """0 -> {1, 2} -> 3, with padded self-loop slots and a way back to 0."""
    return np.array([[1, 2, 0], [3, 0, 1], [3, 0, 2], [3, 3, 3]], dtype=np.int32)


def test_rollout_takes_the_best_route():
    upper = bl.greedy_rollout(diamond(), np.array([-1.0, -0.5, -2.0, 0.0]), 0, 3)
    lower = bl.greedy_rollout(diamond(), np.array([-1.0, -2.0, -0.5, 0.0]), 0, 3)
    np.testing.assert_array_equal(upper.states, [0, 1, 3])
    np.testing.assert_array_equal(lower.states, [0, 2, 3])
    assert upper.reached_goal and upper.stop == "goal"
    np.testing.assert_allclose(upper.values, [-1.5, -0.5, -2.0, 0.0])
    # Discounting scales the far rewards down.
    disc = bl.greedy_rollout(diamond(), np.array([-1.0, -0.5, -2.0, 0.0]), 0, 3, gamma=0.5)
    np.testing.assert_allclose(disc.values[:3], [-1.25, -0.5, -2.0])


def test_rollout_stops_on_loops_dead_ends_and_max_steps():
    # A positive reward on the 0 <-> 1 loop beats the goal: the greedy policy cycles.
    loop = np.array([[1, 2], [0, 1], [2, 2]], dtype=np.int32)
    cyc = bl.greedy_rollout(loop, np.array([1.0, 1.0, 0.0]), 0, 2, max_iter=50)
    assert not cyc.reached_goal and cyc.stop == "revisit"
    np.testing.assert_array_equal(cyc.states, [0, 1])
    # 2 cannot reach the goal 0 (its only slot is a self-loop).
    dead = bl.greedy_rollout(loop, np.array([-1.0, -1.0, -1.0]), 2, 0)
    assert dead.stop == "dead_end" and not dead.reached_goal
    np.testing.assert_array_equal(dead.states, [2])
    assert dead.values[2] == -np.inf
    nb = grid_neighbors()
    short = bl.greedy_rollout(nb, -np.ones(SIZE * SIZE), 0, SIZE * SIZE - 1, max_steps=3)
    assert short.stop == "max_steps" and len(short.states) == 4
    at_goal = bl.greedy_rollout(nb, -np.ones(SIZE * SIZE), 7, 7)
    assert at_goal.reached_goal and list(at_goal.states) == [7]


def test_input_errors():
    nb = grid_neighbors()
    feats = np.ones((SIZE * SIZE, 1))
    goal = SIZE * SIZE - 1
    demo = grid_demo()
    cfg = bl.MaxEntConfig(iterations=1)
    with pytest.raises(ModelInputError, match="from start"):
        bl.fit_maxent(nb, feats, 1, goal, demo, cfg)
    with pytest.raises(ModelInputError, match="not a roadmap edge"):
        bl.fit_maxent(nb, feats, 0, goal, np.array([0, 1, 7, goal]), cfg)
    with pytest.raises(ModelInputError, match="shorter"):
        bl.fit_maxent(nb, feats, 0, goal, demo, bl.MaxEntConfig(iterations=1, horizon=3))
    with pytest.raises(ModelInputError, match="one row per state"):
        bl.fit_maxent(nb, feats[:-1], 0, goal, demo, cfg)
    with pytest.raises(ModelInputError, match="hidden"):
        bl.fit_deep_maxent(nb, feats, 0, goal, demo, bl.DeepMaxEntConfig(hidden=(0,)))
    with pytest.raises(ModelInputError, match="gamma"):
        bl.greedy_rollout(nb, np.zeros(SIZE * SIZE), 0, goal, gamma=0.0)
    with pytest.raises(ModelInputError, match="reward"):
        bl.greedy_rollout(nb, np.zeros(3), 0, goal)
    with pytest.raises(ModelInputError, match="learning_rate"):
        bl.fit_maxent(nb, feats, 0, goal, demo, bl.MaxEntConfig(learning_rate=0.0))
    with pytest.raises(ModelInputError, match="weight_decay"):
        bl.fit_deep_maxent(nb, feats, 0, goal, demo, bl.DeepMaxEntConfig(weight_decay=-1.0))
