"""Optimal values towards every subgoal under one constraint.

Reward 1 is collected on arrival at the subgoal ``g``, which is absorbing (``V(g) = 0``)::

    Q(s, a) = sum_s' T(s, a, s') * (1{s' == g} + gamma * V(s') * 1{s' != g})
    V(s) = max_a Q(s, a)   for s != g

:func:`value_iteration` solves this for all goals at once with a jitted JAX loop;
:func:`bfs_values` is the exact closed form for ``p == 1``, ``V(s) = gamma ** (h(s) - 1)`` with
``h`` the hop distance to ``g`` in the truncated graph; :func:`q_values` performs one backup.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from cbnirl.models.errors import ModelInputError, check_int_array, check_scalar
from cbnirl.models.mdp import TransitionRows, check_mask, check_neighbors, transition_rows

# Elements of one (S, A, G) temporary; the backup keeps a few of them alive, so this bounds the
# peak memory of a chunk of goals to a few hundred MB.
CHUNK_ELEMENTS = 1 << 24


def _check_goals(goals: np.ndarray, num_states: int) -> np.ndarray:
    goals = check_int_array("goals", goals, 1, upper=num_states)
    if goals.size < 1:
        raise ModelInputError("goals must hold at least one state, got none")
    return goals


def _backup(v, reward, not_goal, nbr, valid, other, own_valid, stay, gamma):
    """One Bellman backup in the (S, G) layout, so the neighbour gather copies whole rows."""
    # V[g, g] == 0 is kept as an invariant, so 1{s'==g} + gamma V(s') 1{s'!=g} == reward + gamma V.
    arrive = reward + gamma * v
    x = arrive[nbr]  # (S, A, G)
    # A contraction over the valid columns is measurably faster on CPU than a masked sum.
    valid_sum = jnp.einsum("sa,sag->sg", valid, x)
    q = (
        other[:, :, None] * valid_sum[:, None, :]
        + own_valid[:, :, None] * x
        + stay[:, :, None] * arrive[:, None, :]
    )
    return jnp.where(not_goal, jnp.max(q, axis=1), 0.0)


@jax.jit
def _solve(nbr, valid, other, own_valid, stay, goals, gamma, tol, max_iter):
    """Synchronous value iteration from V = 0 until the sup-norm change drops below ``tol``."""
    num_states, num_goals = nbr.shape[0], goals.shape[0]
    is_goal = jnp.zeros((num_states, num_goals), bool).at[goals, jnp.arange(num_goals)].set(True)
    reward = is_goal.astype(jnp.float32)
    not_goal = ~is_goal

    def cond(carry):
        _, delta, it = carry
        return (delta >= tol) & (it < max_iter)

    def body(carry):
        v, _, it = carry
        v_new = _backup(v, reward, not_goal, nbr, valid, other, own_valid, stay, gamma)
        return v_new, jnp.max(jnp.abs(v_new - v)), it + 1

    init = (jnp.zeros((num_states, num_goals), jnp.float32), jnp.float32(jnp.inf), jnp.int32(0))
    v, _, it = jax.lax.while_loop(cond, body, init)
    return v.T, it


def _goal_chunks(goals: np.ndarray, chunk: int) -> list[np.ndarray]:
    """Split goals into equal-size chunks, padding the last one so every call shares one trace."""
    padded = np.concatenate([goals, np.full(-goals.size % chunk, goals[-1], dtype=goals.dtype)])
    return np.split(padded, padded.size // chunk)


def chunk_size(num_states: int, num_actions: int, num_goals: int) -> int:
    """Number of goals solved per jitted call so one (S, A, G) temporary stays bounded.

    Parameters
    ----------
    num_states, num_actions, num_goals : int
        S, A and G.

    Returns
    -------
    int
        Goals per chunk, between 1 and ``num_goals``.
    """
    largest = max(1, CHUNK_ELEMENTS // (num_states * num_actions))
    num_chunks = -(-num_goals // largest)
    # Even chunks keep the padding of the last one below num_chunks goals.
    return -(-num_goals // num_chunks)


def value_iteration(
    neighbors: np.ndarray,
    mask: np.ndarray | None,
    goals: np.ndarray,
    gamma: float,
    p: float,
    tol: float = 1e-6,
    max_iter: int = 10_000,
) -> tuple[np.ndarray, int]:
    """Batched value iteration (JAX, float32) for every goal under one constraint.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    mask : numpy.ndarray or None
        (S,) bool, states satisfying the constraint (``None``: all).
    goals : numpy.ndarray
        (G,) int goal states.
    gamma : float
        Discount in (0, 1).
    p : float
        Success probability in (0, 1].
    tol : float
        Stop when ``max |V_new - V| < tol``.
    max_iter : int
        Cap on the number of sweeps.

    Returns
    -------
    V : numpy.ndarray
        (G, S) float32 optimal values, ``V[g, goals[g]] == 0``.
    n_iter : int
        Sweeps used (the maximum over goal chunks).
    """
    neighbors = check_neighbors(neighbors)
    num_states, num_actions = neighbors.shape
    goals = _check_goals(goals, num_states)
    gamma = check_scalar("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
    tol = check_scalar("tol", tol, 0.0, np.inf, low_open=True, high_open=True)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise ModelInputError(f"max_iter must be a positive integer, got {max_iter!r}")
    rows = transition_rows(neighbors, p, check_mask(mask, num_states))
    args = _device_rows(neighbors, rows)
    scalars = (jnp.float32(gamma), jnp.float32(tol), jnp.int32(min(max_iter, 2**31 - 1)))
    chunk = chunk_size(num_states, num_actions, goals.size)
    values, sweeps = [], 0
    for part in _goal_chunks(goals, chunk):
        v, it = _solve(*args, jnp.asarray(part, jnp.int32), *scalars)
        values.append(np.asarray(v))
        sweeps = max(sweeps, int(it))
    return np.concatenate(values)[: goals.size], sweeps


def _device_rows(neighbors: np.ndarray, rows: TransitionRows) -> tuple[jax.Array, ...]:
    return (
        jnp.asarray(neighbors, jnp.int32),
        jnp.asarray(rows.valid, jnp.float32),
        jnp.asarray(rows.other, jnp.float32),
        jnp.asarray(rows.own * rows.valid, jnp.float32),
        jnp.asarray(rows.stay, jnp.float32),
    )


def hop_distances(neighbors: np.ndarray, mask: np.ndarray | None, goals: np.ndarray) -> np.ndarray:
    """Hop distance from every state to every goal in the truncated directed graph.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    mask : numpy.ndarray or None
        (S,) bool; the edge ``s -> neighbors[s, b]`` exists when its target satisfies the mask
        and differs from ``s``.
    goals : numpy.ndarray
        (G,) int goal states.

    Returns
    -------
    numpy.ndarray
        (G, S) float64 hop counts, ``inf`` where the goal is unreachable.
    """
    neighbors = check_neighbors(neighbors)
    num_states = neighbors.shape[0]
    goals = _check_goals(goals, num_states)
    # Reversed edges: a search from g then yields distances *to* g; duplicates are harmless
    # because the search is unweighted.
    graph = truncated_graph(neighbors, check_mask(mask, num_states), reverse=True)
    return csgraph.shortest_path(graph, method="D", unweighted=True, indices=goals)


def truncated_graph(neighbors: np.ndarray, mask: np.ndarray, reverse: bool = False):
    """The moves of the constraint-truncated MDP (eq. 2) as a sparse ``(S, S)`` graph.

    The edge ``s -> neighbors[s, b]`` exists when its target satisfies ``mask`` and differs from
    ``s``; ``reverse`` flips every edge (for searches towards a goal).
    """
    num_states, num_actions = neighbors.shape
    src = np.repeat(np.arange(num_states), num_actions)
    dst = neighbors.ravel()
    keep = mask[dst] & (dst != src)
    rows, cols = (dst[keep], src[keep]) if reverse else (src[keep], dst[keep])
    return sp.csr_matrix((np.ones(keep.sum()), (rows, cols)), shape=(num_states, num_states))


def bfs_values(
    neighbors: np.ndarray, mask: np.ndarray | None, goals: np.ndarray, gamma: float
) -> tuple[np.ndarray, int]:
    """Exact optimal values for deterministic transitions (``p == 1``) by breadth-first search.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    mask : numpy.ndarray or None
        (S,) bool, states satisfying the constraint (``None``: all).
    goals : numpy.ndarray
        (G,) int goal states.
    gamma : float
        Discount in (0, 1).

    Returns
    -------
    V : numpy.ndarray
        (G, S) float32, ``gamma ** (h - 1)`` off the goal, 0 on the goal and where unreachable.
    diameter : int
        Largest finite hop distance to any goal.
    """
    gamma = check_scalar("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
    hops = hop_distances(neighbors, mask, goals)
    finite = np.isfinite(hops)
    values = np.where(finite & (hops > 0), gamma ** np.where(finite, hops - 1.0, 0.0), 0.0)
    return values.astype(np.float32), int(hops[finite].max())


def q_values(
    neighbors: np.ndarray,
    mask: np.ndarray | None,
    goals: np.ndarray,
    values: np.ndarray,
    gamma: float,
    p: float,
    states: np.ndarray | None = None,
) -> np.ndarray:
    """One Bellman backup from ``values``: Q at the given states for every goal.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    mask : numpy.ndarray or None
        (S,) bool, states satisfying the constraint (``None``: all).
    goals : numpy.ndarray
        (G,) int goal states.
    values : numpy.ndarray
        (G, S) state values; ``values[g, goals[g]]`` is ignored (the goal is absorbing).
    gamma : float
        Discount in (0, 1).
    p : float
        Success probability in (0, 1].
    states : numpy.ndarray, optional
        (n,) int states to evaluate (default: all S, in order).

    Returns
    -------
    numpy.ndarray
        (G, n, A) float64 ``Q(s, a) = sum_s' T(s, a, s') (1{s'==g} + gamma V(s') 1{s'!=g})``.
    """
    neighbors = check_neighbors(neighbors)
    num_states = neighbors.shape[0]
    goals = _check_goals(goals, num_states)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (goals.size, num_states):
        raise ModelInputError(
            f"values must have shape ({goals.size}, {num_states}), got {values.shape}"
        )
    gamma = check_scalar("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
    rows = transition_rows(neighbors, p, check_mask(mask, num_states))
    idx = (
        np.arange(num_states)
        if states is None
        else check_int_array("states", states, 1, upper=num_states)
    )
    g = goals[:, None, None]
    targets = neighbors[idx]  # (n, A)
    x = np.where(targets[None] == g, 1.0, gamma * values[:, targets])  # (G, n, A)
    here = np.where(idx[None, :] == goals[:, None], 1.0, gamma * values[:, idx])  # (G, n)
    valid = rows.valid[idx]
    valid_sum = np.sum(np.where(valid[None], x, 0.0), axis=2, keepdims=True)
    return (
        rows.other[idx][None] * valid_sum
        + (rows.own[idx] * valid)[None] * x
        + rows.stay[idx][None] * here[:, :, None]
    )
