"""Plain NumPy value iteration, one (subgoal, constraint) solve at a time: the reference.

The same MDP as ``cbnirl.models`` (paper eq. 2 truncation, reward on arrival at the absorbing
subgoal), written as the obvious synchronous loop a user would write without JAX.
"""

from __future__ import annotations

import numpy as np


def numpy_value_iteration(
    neighbors: np.ndarray,
    mask: np.ndarray,
    goal: int,
    gamma: float,
    p: float,
    tol: float = 1e-6,
    max_iter: int = 10_000,
) -> tuple[np.ndarray, int]:
    """V* ``(S,)`` for one subgoal under one constraint mask, and the sweeps used."""
    n_states, n_actions = neighbors.shape
    q = (1.0 - p) / (n_actions - 1) if n_actions > 1 else 0.0
    valid = mask[neighbors].astype(float)
    # Expected-successor weights of action a over columns b: q everywhere, p on the diagonal.
    weights = np.full((n_actions, n_actions), q)
    np.fill_diagonal(weights, p)
    w = weights[None] * valid[:, None, :]  # (S, A, A)
    denom = w.sum(axis=2)
    stay = denom <= 0
    w = np.where(stay[..., None], 0.0, w / np.where(stay, 1.0, denom)[..., None])
    at_goal = neighbors == goal
    values = np.zeros(n_states)
    for sweep in range(1, max_iter + 1):
        x = np.where(at_goal, 1.0, gamma * values[neighbors])
        own_x = np.where(np.arange(n_states) == goal, 1.0, gamma * values)
        qsa = np.einsum("sab,sb->sa", w, x) + stay * own_x[:, None]
        new = qsa.max(axis=1)
        new[goal] = 0.0
        delta = np.abs(new - values).max()
        values = new
        if delta < tol:
            return values, sweep
    return values, max_iter
