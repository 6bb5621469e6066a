"""Constraint masks and the truncated transition model (paper eq. 2 on padded neighbour lists).

For a state ``s`` with neighbour list ``n[s, 0..A-1]`` and action ``a`` the base weight of
column ``b`` is ``w_a(b) = p`` if ``b == a`` else ``q = (1 - p) / (A - 1)`` (``q = 0`` when
``A == 1``). Column ``b`` is valid when its target ``n[s, b]`` satisfies the constraint. With
``D(s, a) = sum_b w_a(b) valid[s, b]``, a valid column carries probability ``w_a(b) / D``;
when ``D == 0`` the agent stays in ``s`` with probability one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.models.errors import (
    ModelInputError,
    check_float_array,
    check_int_array,
    check_scalar,
)
from cbnirl.models.problem import Problem


class TransitionRows(NamedTuple):
    """Per-(s, a) transition weights in O(S * A) form.

    The probability of moving along column ``b`` under action ``a`` is
    ``valid[s, b] * (other[s, a] + own[s, a] * (b == a))``, plus ``stay[s, a]`` on ``s`` itself.

    Attributes
    ----------
    valid : numpy.ndarray
        (S, A) bool, the target ``neighbors[s, b]`` satisfies the constraint.
    other : numpy.ndarray
        (S, A) float64, ``q / D(s, a)`` (0 where ``D == 0``): weight of every valid column.
    own : numpy.ndarray
        (S, A) float64, ``(p - q) / D(s, a)`` (0 where ``D == 0``): extra weight of column ``a``.
    stay : numpy.ndarray
        (S, A) float64, 1 where ``D(s, a) == 0`` (no valid successor) else 0.
    """

    valid: np.ndarray
    other: np.ndarray
    own: np.ndarray
    stay: np.ndarray


def check_neighbors(neighbors: np.ndarray) -> np.ndarray:
    """Return ``neighbors`` as int32 after checking it is (S, A) with entries in [0, S).

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) neighbour table.

    Returns
    -------
    numpy.ndarray
        (S, A) int32.
    """
    arr = np.asarray(neighbors)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ModelInputError(f"neighbors must be a non-empty (S, A) array, got shape {arr.shape}")
    return check_int_array("neighbors", arr, 2, upper=arr.shape[0])


def check_mask(mask: np.ndarray | None, num_states: int) -> np.ndarray:
    """Return ``mask`` as an (S,) bool array; ``None`` means every state is allowed.

    Parameters
    ----------
    mask : numpy.ndarray or None
        (S,) bool constraint mask.
    num_states : int
        Expected length S.

    Returns
    -------
    numpy.ndarray
        (S,) bool.
    """
    if mask is None:
        return np.ones(num_states, dtype=bool)
    arr = np.asarray(mask)
    if arr.shape != (num_states,) or arr.dtype != bool:
        raise ModelInputError(
            f"mask must be a bool array of shape ({num_states},), got {arr.dtype} {arr.shape}"
        )
    return arr


def base_weights(p: float, num_actions: int) -> tuple[float, float]:
    """Return ``(p, q)``: weight of the intended column and of every other column.

    Parameters
    ----------
    p : float
        Success probability in (0, 1].
    num_actions : int
        Number of columns A.

    Returns
    -------
    tuple of float
        ``(p, q)`` with ``q = (1 - p) / (A - 1)``, or 0 when ``A == 1``.
    """
    p = check_scalar("p", p, 0.0, 1.0, low_open=True, high_open=False)
    q = (1.0 - p) / (num_actions - 1) if num_actions > 1 else 0.0
    return p, q


def transition_rows(neighbors: np.ndarray, p: float, mask: np.ndarray | None) -> TransitionRows:
    """Vectorised truncated transition weights for every (s, a).

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    p : float
        Success probability in (0, 1].
    mask : numpy.ndarray or None
        (S,) bool, states satisfying the constraint (``None``: all).

    Returns
    -------
    TransitionRows
        Weights whose rows sum to one.
    """
    neighbors = check_neighbors(neighbors)
    mask = check_mask(mask, neighbors.shape[0])
    p, q = base_weights(p, neighbors.shape[1])
    valid = mask[neighbors]
    num_valid = valid.sum(axis=1, keepdims=True).astype(np.float64)
    denom = q * num_valid + (p - q) * valid
    # D is a sum of non-negative terms, so "no valid successor" is decided structurally, not by
    # comparing a float against zero.
    reachable = valid if q == 0.0 else np.broadcast_to(num_valid > 0, valid.shape)
    safe = np.where(reachable, denom, 1.0)
    other = np.where(reachable, q / safe, 0.0)
    own = np.where(reachable, (p - q) / safe, 0.0)
    return TransitionRows(valid=valid, other=other, own=own, stay=(~reachable).astype(np.float64))


def column_weights(rows: TransitionRows) -> np.ndarray:
    """Materialise the (S, A, A) weights ``[s, a, b]`` of column ``b`` under action ``a``.

    Parameters
    ----------
    rows : TransitionRows
        Output of :func:`transition_rows`.

    Returns
    -------
    numpy.ndarray
        (S, A, A) float64; ``column_weights(rows).sum(-1) + rows.stay == 1``.
    """
    num_actions = rows.valid.shape[1]
    eye = np.eye(num_actions, dtype=np.float64)
    per_column = rows.other[:, :, None] + rows.own[:, :, None] * eye[None]
    return per_column * rows.valid[:, None, :]


def dense_transitions(
    neighbors: np.ndarray, p: float, mask: np.ndarray | None = None
) -> np.ndarray:
    """Dense (S, A, S) truncated transition tensor; a reference for small problems.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    p : float
        Success probability in (0, 1].
    mask : numpy.ndarray, optional
        (S,) bool, states satisfying the constraint (default: all).

    Returns
    -------
    numpy.ndarray
        (S, A, S) float64 with ``T[s, a, :]`` summing to one; duplicate targets accumulate.
    """
    rows = transition_rows(neighbors, p, mask)
    neighbors = check_neighbors(neighbors)
    num_states, num_actions = neighbors.shape
    weights = column_weights(rows)
    trans = np.zeros((num_states, num_actions, num_states))
    s_idx = np.arange(num_states)[:, None, None]
    a_idx = np.arange(num_actions)[None, :, None]
    np.add.at(trans, (s_idx, a_idx, neighbors[:, None, :]), weights)
    trans[np.arange(num_states), :, np.arange(num_states)] += rows.stay
    return trans


def constraint_mask(
    features: np.ndarray, candidate_features: np.ndarray, center: np.ndarray, zeta: np.ndarray
) -> np.ndarray:
    """States whose candidate features all lie within ``zeta`` of ``center``.

    Parameters
    ----------
    features : numpy.ndarray
        (S, K) feature matrix.
    candidate_features : numpy.ndarray
        (Kc,) int column indices into ``features``.
    center : numpy.ndarray
        (Kc,) constraint mean.
    zeta : numpy.ndarray
        (Kc,) positive tolerances.

    Returns
    -------
    numpy.ndarray
        (S,) bool, ``all_k |f_k(s) - center[k]| <= zeta[k]`` (all True when Kc == 0).
    """
    features = check_float_array("features", features, 2)
    cand = check_int_array("candidate_features", candidate_features, 1, upper=features.shape[1])
    center = check_float_array("center", center, 1)
    zeta = check_float_array("zeta", zeta, 1)
    if center.shape != cand.shape or zeta.shape != cand.shape:
        raise ModelInputError(
            f"center and zeta must have shape {cand.shape}, got {center.shape} and {zeta.shape}"
        )
    if np.any(zeta <= 0):
        raise ModelInputError(f"zeta must be positive, got {zeta}")
    return np.all(np.abs(features[:, cand] - center) <= zeta, axis=1)


def constraint_masks(problem: Problem) -> np.ndarray:
    """Masks of every constraint of a problem.

    Parameters
    ----------
    problem : Problem
        Supplies ``features``, ``candidate_features``, ``feature_grid`` and ``zeta``.

    Returns
    -------
    numpy.ndarray
        (C, S) bool with C = M + 1: row 0 is "no constraint" (all True), row ``c`` the
        conjunction around ``feature_grid[c - 1]``. C = 1 when there are no candidate features.
    """
    num_states = np.asarray(problem.features).shape[0]
    rows = [np.ones(num_states, dtype=bool)]
    cand = np.asarray(problem.candidate_features)
    if cand.size:
        for center in np.asarray(problem.feature_grid):
            rows.append(constraint_mask(problem.features, cand, center, problem.zeta))
    return np.stack(rows)


# An observed move out of a constraint's band is impossible under the truncated dynamics
# (probability 0). A finite floor keeps chains started from the prior finite (and float32 sums
# exact enough); e^-100 is a leak no partition can pay for: an observation's policy term is a
# few nats (alpha times about one hop of Q).
LOG_VIOLATION = -100.0


def observed_transition_logp(
    neighbors: np.ndarray,
    obs_states: np.ndarray,
    obs_actions: np.ndarray,
    p: float,
    masks: np.ndarray,
) -> np.ndarray:
    """``log T_c(s'_i | s_i, a_i)`` of every observed move under every constraint row.

    The policy term of the likelihood scores the *chosen* action; this one scores the *outcome*
    the demonstration shows, ``s'_i = neighbors[s_i, a_i]``. Under eq. (2) a move into a state
    outside the band has probability 0 (floored at :data:`LOG_VIOLATION`); without it a
    constrained partition explains observations far outside its band at ``1 / A`` each (every
    action there is a stay), which is no explanation at all.

    Parameters
    ----------
    neighbors : (S, A) int neighbour table.
    obs_states, obs_actions : (N,) observed states and actions.
    p : success probability of the intended move.
    masks : (C, S) bool, the band of every row (row 0 all True).

    Returns
    -------
    numpy.ndarray
        (C, N) float32.
    """
    full = check_neighbors(neighbors)
    s_obs = np.asarray(obs_states)
    nb = full[s_obs]  # (N, A)
    a = np.asarray(obs_actions)
    target = nb[np.arange(len(a)), a]
    same = nb == target[:, None]  # columns landing where the demonstration went
    out = np.empty((len(masks), len(a)), np.float32)
    for c, mask in enumerate(np.asarray(masks, bool)):
        rows = TransitionRows(*(f[s_obs] for f in transition_rows(full, p, mask)))
        weights = column_weights(rows)[np.arange(len(a)), a]  # (N, A)
        prob = (weights * same).sum(axis=1)
        out[c] = np.where(prob > 0, np.log(np.maximum(prob, 1e-300)), LOG_VIOLATION)
    return np.maximum(out, LOG_VIOLATION)
