"""The :class:`Problem` container: everything the model needs, as plain arrays."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.models.errors import (
    ModelInputError,
    check_float_array,
    check_index,
    check_int_array,
    check_scalar,
)


class Problem(NamedTuple):
    """Everything the model needs, as plain arrays.

    Attributes
    ----------
    states : numpy.ndarray
        (S, d) float64 roadmap state coordinates (not used by the math, kept for plots).
    neighbors : numpy.ndarray
        (S, A) int32; action ``a`` from ``s`` moves towards ``neighbors[s, a]``; short lists are
        padded with ``s`` itself.
    features : numpy.ndarray
        (S, K) float64 feature vector of every roadmap state.
    feature_names : tuple of str
        K names.
    start, goal : int
        Start and final goal state.
    obs_states : numpy.ndarray
        (N,) int32 observed states (projected demonstration, in time order).
    obs_actions : numpy.ndarray
        (N,) int32 observed action indices (columns of ``neighbors``).
    subgoals : numpy.ndarray
        (G,) int32 candidate subgoals: distinct ``obs_states`` in order of first appearance.
    candidate_features : numpy.ndarray
        (Kc,) int32 column indices into ``features`` (may be empty).
    feature_grid : numpy.ndarray
        (M, Kc) float64 constraint-mean grid; (0, 0) when Kc == 0.
    zeta : numpy.ndarray
        (Kc,) float64 per-feature tolerance.
    gamma : float
        Discount factor in (0, 1).
    p_success : float
        Probability that the intended neighbour is reached, in (0, 1].
    """

    states: np.ndarray
    neighbors: np.ndarray
    features: np.ndarray
    feature_names: tuple[str, ...]
    start: int
    goal: int
    obs_states: np.ndarray
    obs_actions: np.ndarray
    subgoals: np.ndarray
    candidate_features: np.ndarray
    feature_grid: np.ndarray
    zeta: np.ndarray
    gamma: float
    p_success: float


def _check_rows(name: str, arr: np.ndarray, rows: int) -> None:
    if arr.shape[0] != rows:
        raise ModelInputError(f"{name} must have {rows} rows, got shape {arr.shape}")


def _validate_roadmap(p: Problem) -> tuple[int, int, int]:
    states = check_float_array("states", p.states, 2)
    num_states = states.shape[0]
    if num_states < 1:
        raise ModelInputError(f"states must hold at least one state, got shape {states.shape}")
    neighbors = check_int_array("neighbors", p.neighbors, 2, upper=num_states)
    _check_rows("neighbors", neighbors, num_states)
    if neighbors.shape[1] < 1:
        raise ModelInputError(f"neighbors must have at least one column, got {neighbors.shape}")
    features = check_float_array("features", p.features, 2)
    _check_rows("features", features, num_states)
    if len(p.feature_names) != features.shape[1]:
        raise ModelInputError(
            f"feature_names must have {features.shape[1]} entries, got {len(p.feature_names)}"
        )
    check_index("start", p.start, num_states)
    check_index("goal", p.goal, num_states)
    return num_states, neighbors.shape[1], features.shape[1]


def _validate_demo(p: Problem, num_states: int, num_actions: int) -> None:
    obs_states = check_int_array("obs_states", p.obs_states, 1, upper=num_states)
    if obs_states.size < 1:
        raise ModelInputError("obs_states must hold at least one observation, got none")
    obs_actions = check_int_array("obs_actions", p.obs_actions, 1, upper=num_actions)
    if obs_actions.shape != obs_states.shape:
        raise ModelInputError(
            f"obs_actions must have shape {obs_states.shape}, got {obs_actions.shape}"
        )
    subgoals = check_int_array("subgoals", p.subgoals, 1, upper=num_states)
    if subgoals.size < 1 or np.unique(subgoals).size != subgoals.size:
        raise ModelInputError(f"subgoals must be non-empty and distinct, got {subgoals}")


def _validate_constraints(p: Problem, num_features: int) -> None:
    cand = check_int_array("candidate_features", p.candidate_features, 1, upper=num_features)
    if np.unique(cand).size != cand.size:
        raise ModelInputError(f"candidate_features must be distinct, got {cand}")
    grid = check_float_array("feature_grid", p.feature_grid, 2)
    if grid.shape[1] != cand.size or (cand.size == 0 and grid.shape[0] != 0):
        expected = "(0, 0)" if cand.size == 0 else f"(M, {cand.size})"
        raise ModelInputError(f"feature_grid must have shape {expected}, got {grid.shape}")
    zeta = check_float_array("zeta", p.zeta, 1)
    if zeta.shape != cand.shape or np.any(zeta <= 0):
        raise ModelInputError(f"zeta must be {cand.size} positive numbers, got {zeta}")


def validate_problem(p: Problem) -> None:
    """Check shapes, index ranges, finiteness and parameter ranges of a :class:`Problem`.

    Parameters
    ----------
    p : Problem
        The problem to check.

    Raises
    ------
    ModelInputError
        Naming the first offending field.
    """
    num_states, num_actions, num_features = _validate_roadmap(p)
    _validate_demo(p, num_states, num_actions)
    _validate_constraints(p, num_features)
    check_scalar("gamma", p.gamma, 0.0, 1.0, low_open=True, high_open=True)
    check_scalar("p_success", p.p_success, 0.0, 1.0, low_open=True, high_open=False)
