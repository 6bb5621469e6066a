"""Value iteration, BFS closed form and Q backups against independent references."""

from collections import deque

import numpy as np
import pytest

from cbnirl.models import value_iteration as vi
from cbnirl.models.errors import ModelInputError

GAMMA = 0.9


def random_mdp(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Neighbours with padding and duplicates, a mask with holes, goals incl. a masked one."""
    rng = np.random.default_rng(seed)
    num_states, num_actions = int(rng.integers(20, 61)), int(rng.integers(3, 7))
    table = rng.integers(0, num_states, size=(num_states, num_actions))
    lengths = rng.integers(1, num_actions + 1, size=num_states)
    pad = np.arange(num_actions)[None, :] >= lengths[:, None]
    neighbors = np.where(pad, np.arange(num_states)[:, None], table).astype(np.int32)
    mask = rng.random(num_states) < 0.75
    goals = rng.choice(num_states, size=5, replace=False)
    goals[-1] = np.flatnonzero(~mask)[0] if (~mask).any() else goals[-1]
    return neighbors, mask, np.unique(goals).astype(np.int32)


def reference_transitions(neighbors: np.ndarray, p: float, mask: np.ndarray) -> np.ndarray:
    """Eq. 2 literally: loop over s, a, b; stay when no column is valid."""
    num_states, num_actions = neighbors.shape
    q = (1.0 - p) / (num_actions - 1) if num_actions > 1 else 0.0
    trans = np.zeros((num_states, num_actions, num_states))
    for s in range(num_states):
        for a in range(num_actions):
            weights = [(p if b == a else q) * mask[neighbors[s, b]] for b in range(num_actions)]
            if sum(weights) == 0:
                trans[s, a, s] = 1.0
            for b in range(num_actions):
                if sum(weights) > 0:
                    trans[s, a, neighbors[s, b]] += weights[b] / sum(weights)
    return trans


def reference_q(trans: np.ndarray, goal: int, values: np.ndarray) -> np.ndarray:
    arrive = np.where(np.arange(trans.shape[0]) == goal, 1.0, GAMMA * values)
    return trans @ arrive


def reference_values(trans: np.ndarray, goal: int) -> np.ndarray:
    """Plain synchronous value iteration in float64 to 1e-10."""
    values = np.zeros(trans.shape[0])
    while True:
        new = reference_q(trans, goal, values).max(axis=1)
        new[goal] = 0.0
        if np.max(np.abs(new - values)) < 1e-10:
            return new
        values = new


def reference_hops(neighbors: np.ndarray, mask: np.ndarray, goal: int) -> np.ndarray:
    """Hand-written BFS backwards from the goal over valid, non-self edges."""
    num_states = neighbors.shape[0]
    parents: list[list[int]] = [[] for _ in range(num_states)]
    for s in range(num_states):
        for t in neighbors[s]:
            if mask[t] and t != s:
                parents[t].append(s)
    hops = np.full(num_states, np.inf)
    hops[goal] = 0
    queue = deque([goal])
    while queue:
        t = queue.popleft()
        for s in parents[t]:
            if hops[s] == np.inf:
                hops[s] = hops[t] + 1
                queue.append(s)
    return hops


SEEDS = range(5)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("p", [0.2, 0.85, 1.0])
def test_value_iteration_matches_reference(seed: int, p: float) -> None:
    neighbors, mask, goals = random_mdp(seed)
    trans = reference_transitions(neighbors, p, mask)
    expected = np.stack([reference_values(trans, g) for g in goals])
    values, n_iter = vi.value_iteration(neighbors, mask, goals, GAMMA, p, tol=1e-7)
    assert values.shape == (goals.size, neighbors.shape[0]) and values.dtype == np.float32
    assert 1 <= n_iter < 10_000
    np.testing.assert_allclose(values, expected, atol=1e-5)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("p", [0.2, 0.85, 1.0])
def test_q_values_match_reference(seed: int, p: float) -> None:
    neighbors, mask, goals = random_mdp(seed)
    trans = reference_transitions(neighbors, p, mask)
    values = np.stack([reference_values(trans, g) for g in goals])
    # Garbage on the goal entries must not matter: the goal is absorbing.
    values[np.arange(goals.size), goals] = 7.0
    expected = np.stack([reference_q(trans, g, v) for g, v in zip(goals, values, strict=True)])
    q = vi.q_values(neighbors, mask, goals, values, GAMMA, p)
    np.testing.assert_allclose(q, expected, atol=1e-12)
    states = np.array([goals[0], 3, 3, 0], dtype=np.int32)
    q_sub = vi.q_values(neighbors, mask, goals, values, GAMMA, p, states=states)
    np.testing.assert_allclose(q_sub, expected[:, states], atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_bfs_matches_closed_form_and_value_iteration(seed: int) -> None:
    neighbors, mask, goals = random_mdp(seed)
    hops = np.stack([reference_hops(neighbors, mask, g) for g in goals])
    closed = np.where((hops > 0) & np.isfinite(hops), GAMMA ** (hops - 1.0), 0.0)
    values, diameter = vi.bfs_values(neighbors, mask, goals, GAMMA)
    assert values.dtype == np.float32
    np.testing.assert_allclose(values, closed, atol=1e-6)
    assert diameter == hops[np.isfinite(hops)].max()
    vi_values, _ = vi.value_iteration(neighbors, mask, goals, GAMMA, 1.0, tol=1e-7)
    np.testing.assert_allclose(values, vi_values, atol=1e-5)


@pytest.mark.parametrize("seed", SEEDS)
def test_deterministic_q_closed_form(seed: int) -> None:
    neighbors, mask, goals = random_mdp(seed)
    values, _ = vi.bfs_values(neighbors, mask, goals, GAMMA)
    q = vi.q_values(neighbors, mask, goals, values, GAMMA, 1.0)
    states = np.arange(neighbors.shape[0])
    for gi, g in enumerate(goals):
        power = GAMMA ** reference_hops(neighbors, mask, g)
        stay = np.where(states == g, 1.0, power)
        expected = np.where(mask[neighbors], power[neighbors], stay[:, None])
        np.testing.assert_allclose(q[gi], expected, atol=1e-6)


def test_masked_out_goal_has_zero_value() -> None:
    neighbors, mask, goals = random_mdp(0)
    bad = np.flatnonzero(~mask)[:1]
    values, _ = vi.value_iteration(neighbors, mask, bad, GAMMA, 0.8)
    assert np.all(values == 0.0)


def test_goal_chunks_give_same_values(monkeypatch: pytest.MonkeyPatch) -> None:
    neighbors, mask, goals = random_mdp(1)
    whole, _ = vi.value_iteration(neighbors, mask, goals, GAMMA, 0.7)
    # Two goals per chunk: forces padding of the last chunk when G is odd.
    monkeypatch.setattr(vi, "CHUNK_ELEMENTS", 2 * neighbors.size)
    assert vi.chunk_size(*neighbors.shape, goals.size) == 2
    chunked, _ = vi.value_iteration(neighbors, mask, goals, GAMMA, 0.7)
    # Chunks stop independently, so they agree to the stopping tolerance, not bitwise.
    np.testing.assert_allclose(chunked, whole, atol=1e-5)


def test_one_compilation_per_shape() -> None:
    if not hasattr(vi._solve, "_cache_size"):
        pytest.skip("jax no longer exposes _cache_size")
    rng = np.random.default_rng(5)
    neighbors = rng.integers(0, 33, size=(33, 4)).astype(np.int32)
    goals = np.array([1, 2, 3], dtype=np.int32)
    vi.value_iteration(neighbors, None, goals, GAMMA, 0.9)
    before = vi._solve._cache_size()
    for p, gamma in ((0.5, 0.8), (1.0, 0.95)):
        vi.value_iteration(neighbors, rng.random(33) < 0.5, goals + 4, gamma, p, tol=1e-4)
    assert vi._solve._cache_size() == before


def test_max_iter_caps_sweeps() -> None:
    neighbors, mask, goals = random_mdp(2)
    _, n_iter = vi.value_iteration(neighbors, mask, goals, GAMMA, 0.8, max_iter=3)
    assert n_iter == 3


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": 0.0}, "gamma"),
        ({"p": 0.0}, "p"),
        ({"tol": 0.0}, "tol"),
        ({"max_iter": 0}, "max_iter"),
        ({"goals": np.array([9])}, "goals"),
        ({"goals": np.array([], dtype=np.int32)}, "goals"),
        ({"mask": np.ones(3, dtype=bool)}, "mask"),
    ],
)
def test_value_iteration_bad_arguments(kwargs: dict, name: str) -> None:
    args = {
        "neighbors": np.array([[1], [2], [3], [0]], dtype=np.int32),
        "mask": None,
        "goals": np.array([0]),
        "gamma": 0.9,
        "p": 1.0,
    }
    args.update(kwargs)
    with pytest.raises(ModelInputError, match=name):
        vi.value_iteration(**args)


def test_q_values_bad_arguments() -> None:
    neighbors = np.array([[1], [2], [0]], dtype=np.int32)
    goals = np.array([0])
    with pytest.raises(ModelInputError, match="values"):
        vi.q_values(neighbors, None, goals, np.zeros((2, 3)), GAMMA, 1.0)
    with pytest.raises(ModelInputError, match="states"):
        vi.q_values(neighbors, None, goals, np.zeros((1, 3)), GAMMA, 1.0, states=np.array([3]))
    with pytest.raises(ModelInputError, match="gamma"):
        vi.bfs_values(neighbors, None, goals, 1.5)
