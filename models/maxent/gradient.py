"""The MaxEnt gradient with respect to the state reward, and the log-likelihood of a path
(:mod:`cbnirl.models.maxent`)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cbnirl.models.errors import check_int_array
from cbnirl.models.maxent.graph import Transitions
from cbnirl.models.maxent.passes import Backward, Forward, backward_pass, forward_pass


class RewardGradient(NamedTuple):
    """Result of :func:`reward_gradient`.

    Attributes
    ----------
    loss : jax.Array
        Negative log-likelihood ``log Z(start) - sum_s mu_D(s) r(s)`` of the demonstration.
    grad : jax.Array
        (S,) ``d log P / d r = mu_D - E[mu]`` (ascent direction; the loss gradient is ``-grad``).
    svf : jax.Array
        (S,) expected SVF ``E[mu]``.
    backward : Backward
        The backward pass.
    forward : Forward
        The forward pass.
    """

    loss: jax.Array
    grad: jax.Array
    svf: jax.Array
    backward: Backward
    forward: Forward


@jax.jit
def reward_gradient(
    transitions: Transitions,
    reward: jax.Array,
    mu_demo: jax.Array,
    p_initial: jax.Array,
    terminal: jax.Array,
    horizon: int | jax.Array,
    tol: float | jax.Array = 0.0,
    absorbing: bool | jax.Array = True,
) -> RewardGradient:
    """MaxEnt log-likelihood gradient with respect to the state rewards.

    Parameters
    ----------
    transitions : Transitions
        Dynamics.
    reward : jax.Array
        (S,) state rewards.
    mu_demo : jax.Array
        (S,) demonstration visit counts (:func:`empirical_svf`), averaged over demonstrations.
    p_initial : jax.Array
        (S,) start distribution (the demonstrations' start states).
    terminal : jax.Array
        (S,) bool terminal mask.
    horizon : int
        Cap on backups and on forward steps.
    tol : float
        Early-stop tolerance of both passes.
    absorbing : bool
        Terminal convention of :func:`backward_pass`.

    Returns
    -------
    RewardGradient
        Loss, ``mu_D - E[mu]``, expected SVF and both passes. The loss is the exact negative
        log-likelihood only with ``absorbing=True``; it uses ``log Z`` under ``p_initial``.
    """
    reward = jnp.asarray(reward)
    back = backward_pass(transitions, reward, terminal, horizon, tol, absorbing)
    fwd = forward_pass(transitions, back.policy, p_initial, terminal, horizon, tol)
    p0 = jnp.asarray(p_initial, reward.dtype)
    mu = jnp.asarray(mu_demo, reward.dtype)
    # Only states with start mass enter log Z; masking avoids 0 * -inf.
    log_z0 = jnp.sum(jnp.where(p0 > 0, p0 * back.log_z, 0.0))
    loss = log_z0 - jnp.dot(mu, reward)
    return RewardGradient(loss, mu - fwd.svf, fwd.svf, back, fwd)


def feature_gradient(features: jax.Array, mu_demo: jax.Array, svf: jax.Array) -> jax.Array:
    """Gradient for a linear reward ``r = features @ w``: ``features.T @ (mu_D - E[mu])``.

    Parameters
    ----------
    features : jax.Array
        (S, K) state features.
    mu_demo : jax.Array
        (S,) demonstration visit counts.
    svf : jax.Array
        (S,) expected SVF.

    Returns
    -------
    jax.Array
        (K,) empirical minus expected feature expectation.
    """
    return features.T @ (mu_demo - svf)


def log_likelihood(
    transitions: Transitions,
    reward: jax.Array,
    visited: np.ndarray,
    terminal: jax.Array,
    horizon: int,
    tol: float = 0.0,
) -> jax.Array:
    """Log-probability of one state path under the MaxEnt path distribution (absorbing goal).

    For deterministic transitions its gradient in ``reward`` is :func:`reward_gradient`'s
    ``grad`` (once both passes have converged).

    Parameters
    ----------
    transitions : Transitions
        Dynamics.
    reward : jax.Array
        (S,) state rewards.
    visited : numpy.ndarray
        (N + 1,) state path from its start to a terminal.
    terminal : jax.Array
        (S,) bool terminal mask.
    horizon : int
        Cap on backups (paths of at most ``horizon`` steps are counted in ``Z``).
    tol : float
        Early-stop tolerance of the backward pass.

    Returns
    -------
    jax.Array
        ``sum_t r(s_t) - log Z(s_0)``.
    """
    reward = jnp.asarray(reward)
    idx = jnp.asarray(check_int_array("visited", visited, 1, upper=reward.shape[0]))
    back = backward_pass(transitions, reward, terminal, horizon, tol, True)
    return jnp.sum(reward[idx]) - back.log_z[idx[0]]
