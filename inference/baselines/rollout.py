"""The trajectory a baseline produces from its learned state reward.

:func:`greedy_rollout` follows the optimal policy of the reward with the goal absorbing (hard
value iteration) from the start along roadmap edges. Public names are re-exported by
:mod:`cbnirl.inference.baselines`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cbnirl.models.errors import ModelInputError, check_float_array
from cbnirl.models.mdp import check_neighbors


class Rollout(NamedTuple):
    """Result of :func:`greedy_rollout`.

    Attributes
    ----------
    states : (n,) int32 visited states, the start first; each move is a roadmap edge.
    reached_goal : the last state is the goal.
    stop : why it stopped: ``"goal"``, ``"revisit"`` (the next state was already visited, so the
        deterministic policy loops), ``"dead_end"`` (no action leads to the goal) or
        ``"max_steps"``.
    values : (S,) state values of the learned reward (``-inf`` where the goal is unreachable).
    vi_iterations : value-iteration sweeps used.
    """

    states: np.ndarray
    reached_goal: bool
    stop: str
    values: np.ndarray
    vi_iterations: int


@jax.jit
def _hard_values(neighbors, valid, reward, goal, gamma, tol, max_iter):
    """Value iteration from ``-inf``: ``V(g) = r(g)``, ``V(s) = r(s) + gamma max_a V(s')``."""
    is_goal = jnp.arange(reward.shape[0]) == goal

    def backup(v):
        best = jnp.max(jnp.where(valid, v[neighbors], -jnp.inf), axis=1)
        return jnp.where(is_goal, reward, reward + gamma * best)

    def cond(carry):
        _, delta, it = carry
        return (delta >= tol) & (it < max_iter)

    def body(carry):
        v, _, it = carry
        new = backup(v)
        both = jnp.isfinite(new) & jnp.isfinite(v)
        change = jnp.where(both, jnp.abs(new - v), jnp.where(jnp.isfinite(new), jnp.inf, 0.0))
        return new, jnp.max(change), it + 1

    v0 = jnp.where(is_goal, reward, -jnp.inf)
    v, _, it = jax.lax.while_loop(cond, body, (v0, jnp.float32(jnp.inf), jnp.int32(0)))
    return v, it


def greedy_rollout(
    neighbors: np.ndarray,
    reward: np.ndarray,
    start: int,
    goal: int,
    max_steps: int | None = None,
    gamma: float = 1.0,
    tol: float = 1e-6,
    max_iter: int | None = None,
) -> Rollout:
    """Follow the optimal policy of a state reward from ``start`` until the goal.

    Values are those of paths that end at the (absorbing) goal, ``V(g) = r(g)`` and
    ``V(s) = r(s) + gamma max_a V(neighbors[s, a])`` over real edges (self-loop slots are no
    moves); with ``gamma == 1`` the rollout is the most probable path of the MaxEnt model, which
    is well defined while the reward has no positive cycle. Ties go to the first action.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    reward : numpy.ndarray
        (S,) state reward.
    start, goal : int
        Start and goal states.
    max_steps : int, optional
        Most moves (default S).
    gamma : float
        Discount in (0, 1].
    tol : float
        Value iteration stops once no value changes by ``tol`` or more.
    max_iter : int, optional
        Cap on value-iteration sweeps (default 2 S).

    Returns
    -------
    Rollout
        The visited states, whether the goal was reached, why it stopped, and the values.
    """
    nb = check_neighbors(neighbors)
    num_states = nb.shape[0]
    reward = check_float_array("reward", reward, 1)
    if reward.shape[0] != num_states:
        raise ModelInputError(f"reward must have {num_states} entries, got {reward.shape[0]}")
    for name, s in (("start", start), ("goal", goal)):
        if not 0 <= int(s) < num_states:
            raise ModelInputError(f"{name} must be a state index in [0, {num_states}), got {s}")
    if not 0.0 < gamma <= 1.0:
        raise ModelInputError(f"gamma must lie in (0, 1], got {gamma!r}")
    max_steps = num_states if max_steps is None else int(max_steps)
    max_iter = 2 * num_states if max_iter is None else int(max_iter)
    valid = nb != np.arange(num_states)[:, None]
    v, sweeps = _hard_values(
        jnp.asarray(nb),
        jnp.asarray(valid),
        jnp.asarray(reward, jnp.float32),
        jnp.int32(goal),
        jnp.float32(gamma),
        jnp.float32(tol),
        jnp.int32(max_iter),
    )
    values = np.asarray(v, dtype=np.float64)
    path, seen, stop = [int(start)], {int(start)}, "max_steps"
    s = int(start)
    for _ in range(max_steps):
        if s == goal:
            break
        succ = np.where(valid[s], values[nb[s]], -np.inf)
        a = int(np.argmax(succ))
        if not np.isfinite(succ[a]):
            stop = "dead_end"
            break
        s = int(nb[s, a])
        if s in seen:
            stop = "revisit"
            break
        path.append(s)
        seen.add(s)
    if path[-1] == goal:
        stop = "goal"
    return Rollout(np.asarray(path, np.int32), path[-1] == goal, stop, values, int(sweeps))
