"""Constraint masks, candidate-feature selection and the constraint-mean grid."""

import numpy as np
import pytest

from cbnirl.models.constraints import feature_grid, select_candidate_features
from cbnirl.models.errors import ModelInputError
from cbnirl.models.mdp import constraint_mask, constraint_masks
from cbnirl.models.problem import Problem


def test_constraint_mask_matches_loop() -> None:
    rng = np.random.default_rng(0)
    features = rng.normal(size=(50, 4))
    cand = np.array([3, 1], dtype=np.int32)
    center, zeta = np.array([0.2, -0.1]), np.array([0.8, 0.5])
    expected = [
        all(abs(features[s, k] - center[j]) <= zeta[j] for j, k in enumerate(cand))
        for s in range(50)
    ]
    mask = constraint_mask(features, cand, center, zeta)
    assert mask.dtype == bool
    np.testing.assert_array_equal(mask, expected)
    assert 0 < mask.sum() < 50


def test_constraint_mask_boundary_is_inclusive() -> None:
    features = np.array([[0.0], [0.5], [0.5000001]])
    mask = constraint_mask(features, np.array([0]), np.array([0.0]), np.array([0.5]))
    np.testing.assert_array_equal(mask, [True, True, False])


def test_no_candidate_features_allows_everything() -> None:
    features = np.zeros((6, 2))
    empty = np.zeros(0, dtype=np.int32)
    assert constraint_mask(features, empty, np.zeros(0), np.zeros(0)).all()


def _problem(features: np.ndarray, cand: np.ndarray, grid: np.ndarray, zeta: np.ndarray):
    num_states = features.shape[0]
    return Problem(
        states=np.zeros((num_states, 2)),
        neighbors=np.zeros((num_states, 1), dtype=np.int32),
        features=features,
        feature_names=tuple(f"f{k}" for k in range(features.shape[1])),
        start=0,
        goal=1,
        obs_states=np.array([0, 1], dtype=np.int32),
        obs_actions=np.zeros(2, dtype=np.int32),
        subgoals=np.array([0, 1], dtype=np.int32),
        candidate_features=cand,
        feature_grid=grid,
        zeta=zeta,
        gamma=0.9,
        p_success=1.0,
    )


def test_constraint_masks_rows() -> None:
    rng = np.random.default_rng(1)
    features = rng.random((40, 3))
    cand, zeta = np.array([0, 2], dtype=np.int32), np.array([0.2, 0.3])
    grid = features[[5, 9, 30]][:, cand]
    masks = constraint_masks(_problem(features, cand, grid, zeta))
    assert masks.shape == (4, 40) and masks.dtype == bool
    assert masks[0].all()
    for c in range(1, 4):
        np.testing.assert_array_equal(masks[c], constraint_mask(features, cand, grid[c - 1], zeta))
    assert masks[1, 5] and masks[2, 9] and masks[3, 30]


def test_constraint_masks_without_candidates_has_one_row() -> None:
    empty = np.zeros(0, dtype=np.int32)
    masks = constraint_masks(_problem(np.zeros((7, 2)), empty, np.zeros((0, 0)), np.zeros(0)))
    assert masks.shape == (1, 7) and masks.all()


@pytest.mark.parametrize(
    ("center", "zeta", "name"),
    [
        (np.zeros(2), np.array([0.1, 0.0]), "zeta"),
        (np.zeros(3), np.ones(2), "center"),
        (np.array([0.0, np.nan]), np.ones(2), "center"),
    ],
)
def test_constraint_mask_bad_arguments(center: np.ndarray, zeta: np.ndarray, name: str) -> None:
    with pytest.raises(ModelInputError, match=name):
        constraint_mask(np.zeros((4, 3)), np.array([0, 1]), center, zeta)


def synthetic_demo(num_obs: int = 60, seed: int = 0) -> np.ndarray:
    """Columns: constant+tiny noise, ramp, constant only in the first half, pure noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, num_obs)
    half = np.where(t < 0.5, 0.3, np.sin(12 * t))
    return np.column_stack(
        [
            0.7 + 1e-3 * rng.normal(size=num_obs),
            2.0 * t,
            half + 1e-3 * rng.normal(size=num_obs),
            rng.normal(size=num_obs),
        ]
    )


def test_candidate_selection_picks_constant_and_rejects_ramp() -> None:
    selected = select_candidate_features(synthetic_demo())
    assert selected.dtype == np.int32
    np.testing.assert_array_equal(selected, [0, 2])
    strict = select_candidate_features(synthetic_demo(), min_fraction=0.9)
    np.testing.assert_array_equal(strict, [0])


def test_candidate_selection_short_demo_uses_one_window() -> None:
    demo = synthetic_demo()[:3]
    np.testing.assert_array_equal(select_candidate_features(demo, window=5), [0, 2])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"window": 1}, "window"),
        ({"threshold": 0.0}, "threshold"),
        ({"min_fraction": 0.0}, "min_fraction"),
        ({"min_fraction": 1.5}, "min_fraction"),
        ({"demo_features": np.zeros((1, 3))}, "demo_features"),
        ({"demo_features": np.zeros(5)}, "demo_features"),
    ],
)
def test_candidate_selection_bad_arguments(kwargs: dict, name: str) -> None:
    args = {"demo_features": synthetic_demo()}
    args.update(kwargs)
    with pytest.raises(ModelInputError, match=name):
        select_candidate_features(**args)


def test_even_grid_rows_lie_on_demonstration() -> None:
    demo = synthetic_demo()[:, [0, 2]]
    grid = feature_grid(demo, m=7, method="even")
    assert grid.shape == (7, 2)
    np.testing.assert_array_equal(grid[0], demo[0])
    np.testing.assert_array_equal(grid[-1], demo[-1])
    for row in grid:
        assert np.any(np.all(demo == row, axis=1))
    assert feature_grid(demo, m=demo.shape[0]).shape == demo.shape


def test_kmeans_grid_is_seeded_and_time_ordered() -> None:
    rng = np.random.default_rng(3)
    centres = np.array([[5.0, 0.0], [0.0, 0.0], [0.0, 5.0]])
    demo = np.repeat(centres, 20, axis=0) + 0.05 * rng.normal(size=(60, 2))
    grid = feature_grid(demo, m=3, method="kmeans", seed=4)
    assert grid.shape == (3, 2)
    np.testing.assert_allclose(grid, centres, atol=0.1)
    np.testing.assert_array_equal(grid, feature_grid(demo, m=3, method="kmeans", seed=4))


def test_grid_without_candidates_is_empty() -> None:
    assert feature_grid(np.zeros((10, 0)), m=4).shape == (0, 0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"m": 0}, "m"), ({"m": 61}, "m"), ({"method": "random"}, "method")],
)
def test_grid_bad_arguments(kwargs: dict, name: str) -> None:
    args = {"demo_features_selected": synthetic_demo(), "m": 3, "method": "even"}
    args.update(kwargs)
    with pytest.raises(ModelInputError, match=name):
        feature_grid(**args)
