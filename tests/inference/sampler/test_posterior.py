"""Label-invariant summaries and the posterior mode on hand-made draws."""

from __future__ import annotations

import numpy as np

from cbnirl.inference.sampler.posterior import coassignment, derived, posterior_mode

TABLE = np.array([[0, 0], [1, 2]])  # one switch, M = 2: rows 1 and 2 are constrained


def _draws(z, g, c, m) -> dict:
    return {
        "z": np.asarray(z)[None],
        "g": np.asarray(g)[None],
        "c": np.asarray(c)[None],
        "m": np.asarray(m)[None],
    }


def test_derived_is_label_invariant() -> None:
    a = _draws([[0, 0, 1]], [[4, 7, 0]], [[[1], [0], [0]]], [[1, 0, 0]])
    # The same draw with slots 0 and 1 swapped.
    b = _draws([[1, 1, 0]], [[7, 4, 0]], [[[0], [1], [0]]], [[0, 1, 0]])
    da, db = derived(a, TABLE), derived(b, TABLE)
    for x, y in zip(da, db, strict=True):
        np.testing.assert_array_equal(x, y)
    assert da.obs_subgoal.tolist() == [[[4, 4, 7]]]
    assert da.obs_constraint.tolist() == [[[2, 2, 0]]]
    assert da.n_partitions.tolist() == [[2]] and da.n_subgoals.tolist() == [[2]]


def test_duplicate_partitions_count_once() -> None:
    # Slots 0 and 1 carry the same (subgoal, constraint): one subgoal, two partitions.
    d = derived(_draws([[0, 1, 1]], [[3, 3, 0]], [[[0], [0], [0]]], [[0, 0, 0]]), TABLE)
    assert d.n_partitions.tolist() == [[2]] and d.n_subgoals.tolist() == [[1]]
    mode = posterior_mode(d)
    assert mode.partitions == ((3, 0),)
    assert mode.assignment.tolist() == [0, 0, 0]


def test_mode_takes_the_most_frequent_count_then_sequence() -> None:
    z = [[0, 0, 1, 1], [0, 0, 1, 1], [0, 0, 1, 1], [0, 0, 0, 0], [0, 0, 0, 0]]
    g = [[5, 1, 0], [5, 1, 0], [6, 1, 0], [9, 0, 0], [9, 0, 0]]
    c = np.zeros((5, 3, 1), int)
    m = np.zeros((5, 3), int)
    mode = posterior_mode(derived(_draws(z, g, c, m), TABLE))
    # Count 2 (3 of 5 draws) beats count 1 (2 of 5) though (9,) is the single likeliest sequence.
    assert mode.count_distribution == {1: 0.4, 2: 0.6}
    # Ordered along the demonstration (by subgoal index): (1, 0) before (5, 0).
    assert mode.partitions == ((1, 0), (5, 0))
    assert mode.sequence_probability == 2 / 3
    assert mode.assignment.tolist() == [1, 1, 0, 0]


def test_coassignment() -> None:
    z = {"z": np.array([[[0, 0, 1], [0, 1, 1]]])}
    np.testing.assert_allclose(coassignment(z), [[1, 0.5, 0], [0.5, 1, 0.5], [0, 0.5, 1]])
