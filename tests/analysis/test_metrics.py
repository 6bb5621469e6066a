"""DTW: the library call against a brute-force recursion and tslearn, on fresh random paths."""

from __future__ import annotations

import numpy as np
import pytest
from tslearn.metrics import dtw_path_from_metric

from cbnirl.analysis.metrics import dtw, dtw_resampled, reached


def _brute(a: np.ndarray, b: np.ndarray) -> float:
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(len(a)):
        for j in range(len(b)):
            cost = np.linalg.norm(a[i] - b[j])
            acc[i + 1, j + 1] = cost + min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
    return float(acc[-1, -1])


@pytest.mark.parametrize("seed", range(5))
def test_dtw_equals_brute_force_and_tslearn(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(int(rng.integers(1, 40)), 2)).cumsum(axis=0)
    b = rng.normal(size=(int(rng.integers(1, 40)), 2)).cumsum(axis=0)
    d = dtw(a, b)
    assert d.total == pytest.approx(_brute(a, b), rel=1e-12)
    assert d.total == pytest.approx(dtw_path_from_metric(a, b, metric="euclidean")[1], rel=1e-12)
    assert d.per_point == pytest.approx(d.total / len(b)) and d.n_reference == len(b)


def test_dtw_of_a_path_with_itself_is_zero_and_symmetric() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.random((25, 3)), rng.random((31, 3))
    assert dtw(a, a).total == 0.0
    assert dtw(a, b).total == pytest.approx(dtw(b, a).total)
    assert "Euclidean" in dtw(a, b).to_dict()["convention"]


@pytest.mark.parametrize(
    ("a", "b", "needle"),
    [
        (np.zeros((3, 2)), np.zeros((3, 3)), "dimension"),
        (np.zeros((0, 2)), np.zeros((3, 2)), "path"),
        (np.array([[0.0, np.nan]]), np.zeros((3, 2)), "finite"),
    ],
)
def test_dtw_rejects_bad_paths(a, b, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        dtw(a, b)


def test_reached() -> None:
    assert reached(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([1.2, 1.0]), 0.5)
    assert not reached(np.array([[0.0, 0.0]]), np.array([1.2, 1.0]), 0.5)


def test_resampled_dtw_does_not_charge_long_steps_along_the_same_curve() -> None:
    t = np.linspace(0.0, np.pi, 181)
    reference = np.stack([np.cos(t), np.sin(t)], axis=1) * 22.0
    coarse = reference[::12]  # the same arc in steps 12x longer
    assert dtw(coarse, reference).total > 50.0
    assert dtw_resampled(coarse, reference).total < 0.1 * dtw(coarse, reference).total
    assert dtw_resampled(reference, reference).total == pytest.approx(0.0, abs=1e-9)
