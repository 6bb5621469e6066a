"""Truncated transition model (paper eq. 2 on padded neighbour lists)."""

import numpy as np
import pytest

from cbnirl.models.errors import ModelInputError
from cbnirl.models.mdp import column_weights, dense_transitions, transition_rows


def random_neighbors(rng: np.random.Generator, num_states: int, num_actions: int) -> np.ndarray:
    """Random lists with duplicates, padded with the state itself."""
    table = rng.integers(0, num_states, size=(num_states, num_actions))
    lengths = rng.integers(1, num_actions + 1, size=num_states)
    pad = np.arange(num_actions)[None, :] >= lengths[:, None]
    return np.where(pad, np.arange(num_states)[:, None], table).astype(np.int32)


def loop_transitions(neighbors: np.ndarray, p: float, mask: np.ndarray) -> np.ndarray:
    """Eq. 2 written out literally over s, a, b."""
    num_states, num_actions = neighbors.shape
    q = (1.0 - p) / (num_actions - 1) if num_actions > 1 else 0.0
    trans = np.zeros((num_states, num_actions, num_states))
    for s in range(num_states):
        for a in range(num_actions):
            weights = [(p if b == a else q) * mask[neighbors[s, b]] for b in range(num_actions)]
            total = sum(weights)
            if total == 0:
                trans[s, a, s] = 1.0
                continue
            for b in range(num_actions):
                trans[s, a, neighbors[s, b]] += weights[b] / total
    return trans


CASES = [(seed, p) for seed in range(4) for p in (0.15, 0.6, 0.9, 1.0)]


@pytest.mark.parametrize(("seed", "p"), CASES)
def test_dense_transitions_match_literal_formula(seed: int, p: float) -> None:
    rng = np.random.default_rng(seed)
    num_states, num_actions = int(rng.integers(20, 40)), int(rng.integers(3, 7))
    neighbors = random_neighbors(rng, num_states, num_actions)
    mask = rng.random(num_states) < 0.7
    trans = dense_transitions(neighbors, p, mask)
    np.testing.assert_allclose(trans, loop_transitions(neighbors, p, mask), atol=1e-12)
    np.testing.assert_allclose(trans.sum(axis=2), 1.0, atol=1e-12)


@pytest.mark.parametrize(("seed", "p"), CASES)
def test_transitions_never_enter_masked_states_unless_staying(seed: int, p: float) -> None:
    rng = np.random.default_rng(100 + seed)
    num_states, num_actions = 30, 5
    neighbors = random_neighbors(rng, num_states, num_actions)
    mask = rng.random(num_states) < 0.6
    trans = dense_transitions(neighbors, p, mask)
    entering = trans[:, :, ~mask].copy()
    # Staying in a masked-out state is the only allowed way to "be" there.
    own = np.flatnonzero(~mask)
    entering[own, :, np.arange(own.size)] = 0.0
    assert np.all(entering == 0.0)


def test_state_with_all_neighbors_invalid_only_stays() -> None:
    neighbors = np.array([[1, 2, 2], [0, 1, 1], [0, 1, 2]], dtype=np.int32)
    mask = np.array([True, False, False])
    for p in (0.5, 1.0):
        trans = dense_transitions(neighbors, p, mask)
        np.testing.assert_array_equal(trans[0], np.tile([1.0, 0.0, 0.0], (3, 1)))
    # p == 1: an invalid intended neighbour stays even when other columns are valid.
    np.testing.assert_array_equal(dense_transitions(neighbors, 1.0, mask)[2, 1], [0, 0, 1])


def test_deterministic_valid_action_reaches_intended_neighbor() -> None:
    rng = np.random.default_rng(7)
    neighbors = random_neighbors(rng, 25, 4)
    trans = dense_transitions(neighbors, 1.0)
    for s in range(25):
        for a in range(4):
            assert trans[s, a, neighbors[s, a]] == 1.0


def test_single_action_is_deterministic() -> None:
    neighbors = np.array([[1], [2], [2]], dtype=np.int32)
    trans = dense_transitions(neighbors, 0.3, np.array([True, True, False]))
    np.testing.assert_array_equal(trans[:, 0], [[0, 1, 0], [0, 1, 0], [0, 0, 1]])


def test_duplicate_targets_accumulate() -> None:
    neighbors = np.array([[1, 1, 2], [1, 1, 1], [2, 2, 2]], dtype=np.int32)
    trans = dense_transitions(neighbors, 0.8)
    np.testing.assert_allclose(trans[0, 0], [0.0, 0.9, 0.1])
    np.testing.assert_allclose(trans[0, 2], [0.0, 0.2, 0.8])


def test_transition_rows_sum_to_one() -> None:
    rng = np.random.default_rng(3)
    neighbors = random_neighbors(rng, 40, 6)
    for p in (0.1, 0.5, 1.0):
        rows = transition_rows(neighbors, p, rng.random(40) < 0.5)
        total = column_weights(rows).sum(axis=2) + rows.stay
        np.testing.assert_allclose(total, 1.0, atol=1e-12)
        assert np.all(column_weights(rows) >= 0.0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"p": 0.0}, "p"),
        ({"p": 1.2}, "p"),
        ({"mask": np.ones(5, dtype=bool)}, "mask"),
        ({"mask": np.ones(4)}, "mask"),
        ({"neighbors": np.array([[0, 4]] * 4)}, "neighbors"),
        ({"neighbors": np.zeros((4, 2))}, "neighbors"),
        ({"neighbors": np.zeros(4, dtype=int)}, "neighbors"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs: dict, name: str) -> None:
    args = {"neighbors": np.zeros((4, 2), dtype=np.int32), "p": 0.5, "mask": None}
    args.update(kwargs)
    with pytest.raises(ModelInputError, match=name):
        dense_transitions(**args)
