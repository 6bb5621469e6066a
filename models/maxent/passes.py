"""Backward and forward passes of MaxEnt IRL (Ziebart et al. 2008, Algorithm 1) in log space.

The recursions, the terminal conventions and the gradient the passes feed are described in
:mod:`cbnirl.models.maxent`, which re-exports everything public here; the dynamics come from
:mod:`cbnirl.models.maxent.graph`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.models.maxent.graph import Transitions


class Backward(NamedTuple):
    """Result of :func:`backward_pass`.

    Attributes
    ----------
    log_z : jax.Array
        (S,) log partition function ``log Z(s)`` (``-inf`` where no terminal can be reached).
    log_za : jax.Array
        (S, A) ``log Za(s, a)`` (``-inf`` for missing actions).
    policy : jax.Array
        (S, A) local action probabilities; rows of states with ``Z == 0`` are zero.
    iterations : jax.Array
        Number of backups performed.
    """

    log_z: jax.Array
    log_za: jax.Array
    policy: jax.Array
    iterations: jax.Array


class Forward(NamedTuple):
    """Result of :func:`forward_pass`.

    Attributes
    ----------
    svf : jax.Array
        (S,) expected state visitation frequencies summed over the horizon.
    steps : jax.Array
        Number of time steps summed (the start distribution counts as one).
    remaining : jax.Array
        Probability mass still on non-terminal states after the last step (paths cut off by the
        horizon; 0 once every path has ended).
    """

    svf: jax.Array
    steps: jax.Array
    remaining: jax.Array


def _successor_log_z(transitions: Transitions, log_z: jax.Array) -> jax.Array:
    """(S, A) ``log sum_s' T(s, a, s') Z(s')``, ``-inf`` for missing actions."""
    if transitions.p is None:
        return jnp.where(transitions.valid, log_z[transitions.neighbors], -jnp.inf)
    # logsumexp with b = T handles T == 0 and Z == 0 entries without NaN.
    p = transitions.p.astype(log_z.dtype)
    return jax.nn.logsumexp(jnp.broadcast_to(log_z, p.shape), b=p, axis=2)


def _step_change(new: jax.Array, old: jax.Array) -> jax.Array:
    """Sup-norm change between two log arrays; an entry turning finite counts as infinite."""
    both = jnp.isfinite(new) & jnp.isfinite(old)
    diff = jnp.where(both, jnp.abs(new - old), jnp.where(jnp.isfinite(new), jnp.inf, 0.0))
    return jnp.max(diff)


def _scaled_kernel(transitions: Transitions, reward: jax.Array, scale: jax.Array) -> jax.Array:
    """``T(s, a, s') exp(r(s) + L(s') - L(s))``: one backup of ``z = Z / exp(L)`` in linear space.

    Graph form: (A, S), the factor of ``z(neighbors[s, a])``, action-major so each action's
    column is contiguous; dense form: (S, A, S').
    """
    finite = jnp.isfinite(scale)
    base = jnp.where(finite, reward - scale, 0.0)
    if transitions.p is None:
        succ = scale[transitions.neighbors]
        ok = transitions.valid & finite[:, None] & jnp.isfinite(succ)
        return jnp.where(ok, jnp.exp(base[:, None] + jnp.where(ok, succ, 0.0)), 0.0).T
    ok = finite[:, None, None] & finite[None, None, :]
    expo = base[:, None, None] + jnp.where(finite, scale, 0.0)[None, None, :]
    return jnp.where(ok, transitions.p.astype(reward.dtype) * jnp.exp(expo), 0.0)


def _scaled_backup(transitions: Transitions, kernel: jax.Array, z: jax.Array) -> jax.Array:
    if transitions.p is None:
        # One 1-D gather per action: on CPU several times faster than a single (S, A) gather.
        columns = transitions.neighbors.T
        total = jnp.zeros_like(z)
        for a in range(columns.shape[0]):
            total = total + kernel[a] * z.at[columns[a]].get(mode="promise_in_bounds")
        return total
    return jnp.einsum("sat,t->s", kernel, z)


# Rescale the linear-space iterate once it exceeds RESCALE: far from float32's limit (about 1e38)
# even after further backups, each of which grows Z by a bounded factor (about A exp(max r)).
RESCALE = 1e8


@jax.jit
def backward_pass(
    transitions: Transitions,
    reward: jax.Array,
    terminal: jax.Array,
    horizon: int | jax.Array,
    tol: float | jax.Array = 0.0,
    absorbing: bool | jax.Array = True,
) -> Backward:
    """Backward pass of Algorithm 1 in log space: partition functions and local policy.

    With ``absorbing=True`` the backups run in log space only until every state that can reach
    a terminal has a finite ``log Z`` (the farthest one's hop count); the remaining backups act
    on ``z = Z / exp(L)`` in linear space, ``L`` the log values reached so far, re-absorbed into
    ``L`` whenever ``z`` drifts far from 1. The iterates are the same in exact arithmetic; the
    linear backups avoid one ``exp`` per edge, the bulk of a log-space backup's cost.

    Parameters
    ----------
    transitions : Transitions
        From :func:`graph_transitions` or :func:`dense_transitions`.
    reward : jax.Array
        (S,) state rewards; their dtype sets the computation's.
    terminal : jax.Array
        (S,) bool terminal mask (:func:`terminal_mask`).
    horizon : int
        Number of backups, at least 1 (``2 * S`` in ``irl_maxent``).
    tol : float
        Stop early once no ``log Z`` changes by ``tol`` or more in one backup (relative change
        of ``Z`` in the linear phase); 0 runs the full horizon.
    absorbing : bool
        ``True``: terminals end paths (``log Z(g) = r(g)``). ``False``: the literal Algorithm 1
        of the paper and ``irl_maxent`` (terminal initialised to ``Z = 1``, then updated); its
        backups all run in log space.

    Returns
    -------
    Backward
        ``log_z``, ``log_za``, ``policy`` and the number of backups.
    """
    reward = jnp.asarray(reward)
    dtype = reward.dtype
    absorbing = jnp.asarray(absorbing, bool)
    fixed = terminal & absorbing
    log_z0 = jnp.where(terminal, jnp.where(absorbing, reward, 0.0), -jnp.inf)
    # All but the last backup happen in the loops; the last one, in log space, yields Za.
    loops = horizon - 1

    def log_backup(log_z):
        new = jax.nn.logsumexp(reward[:, None] + _successor_log_z(transitions, log_z), axis=1)
        return jnp.where(fixed, reward, new)

    def log_cond(carry):
        _, delta, it, grew = carry
        return (it < loops) & (delta >= tol) & (grew | ~absorbing)

    def log_body(carry):
        log_z, _, it, _ = carry
        new = log_backup(log_z)
        grew = jnp.sum(jnp.isfinite(new)) > jnp.sum(jnp.isfinite(log_z))
        return new, _step_change(new, log_z), it + 1, grew

    init = (log_z0, jnp.asarray(jnp.inf, dtype), jnp.int32(0), jnp.bool_(True))
    log_z, delta, it, _ = jax.lax.while_loop(log_cond, log_body, init)

    # The states with Z > 0 are fixed by now (those within reach of a terminal), so z > 0
    # exactly there and a unit denominator elsewhere keeps the relative change finite.
    unit = (~jnp.isfinite(log_z)).astype(dtype)

    def linear_sweeps(carry):
        """Absorb z into the scale, then back up in linear space until z drifts too far."""
        scale, z, delta, it = carry
        scale = jnp.where(z > 0, scale + jnp.log(jnp.where(z > 0, z, 1.0)), scale)
        # The kernel is loop-invariant below; carrying it through a lax.cond per backup instead
        # would copy it each time and double the cost of a backup.
        kernel = _scaled_kernel(transitions, reward, scale)

        def cond(inner):
            _, delta, top, it = inner
            return (it < loops) & (delta >= tol) & (top <= RESCALE)

        def body(inner):
            z, _, _, it = inner
            new = jnp.where(fixed, 1.0, _scaled_backup(transitions, kernel, z))
            return new, jnp.max(jnp.abs(new - z) / (z + unit)), jnp.max(new), it + 1

        init = (1.0 - unit, delta, jnp.asarray(1.0, dtype), it)
        z, delta, _, it = jax.lax.while_loop(cond, body, init)
        return scale, z, delta, it

    def lin_cond(carry):
        *_, delta, it = carry
        return (it < loops) & (delta >= tol)

    carry = (log_z, 1.0 - unit, delta, it)
    scale, z, _, it = jax.lax.while_loop(lin_cond, linear_sweeps, carry)
    log_z = jnp.where(z > 0, scale + jnp.log(jnp.where(z > 0, z, 1.0)), -jnp.inf)

    log_za = reward[:, None] + _successor_log_z(transitions, log_z)
    # The policy is the last backup's Za over its own sum (irl_maxent's za / zs), on terminals
    # too, whose rows the forward pass never uses.
    norm = jax.nn.logsumexp(log_za, axis=1, keepdims=True)
    reachable = jnp.isfinite(norm)
    policy = jnp.where(reachable, jnp.exp(log_za - jnp.where(reachable, norm, 0.0)), 0.0)
    log_z = jnp.where(fixed, reward, norm[:, 0])
    return Backward(log_z, log_za, policy, it + 1)


def _propagate(transitions: Transitions, mass: jax.Array, policy: jax.Array) -> jax.Array:
    """One step of the state distribution: ``D'(s') = sum_{s, a} D(s) pi(a|s) T(s, a, s')``.

    ``policy`` must be zero on missing actions (as :attr:`Backward.policy` is).
    """
    flow = mass[:, None] * policy
    if transitions.p is None:
        return (
            jnp.zeros_like(mass)
            .at[transitions.neighbors.ravel()]
            .add(flow.ravel(), mode="promise_in_bounds")
        )
    return jnp.einsum("sa,sat->t", flow, transitions.p.astype(mass.dtype))


@jax.jit
def forward_pass(
    transitions: Transitions,
    policy: jax.Array,
    p_initial: jax.Array,
    terminal: jax.Array,
    horizon: int | jax.Array,
    tol: float | jax.Array = 0.0,
) -> Forward:
    """Forward pass of Algorithm 1: expected state visitation frequencies.

    ``svf = sum_{t < T} D_t`` with ``D_0 = p_initial`` and ``D_{t+1}`` the image of ``D_t`` under
    ``policy``; mass on a terminal is counted on arrival and then leaves (the path ends).

    Parameters
    ----------
    transitions : Transitions
        The dynamics the policy was computed for.
    policy : jax.Array
        (S, A) local action probabilities (:attr:`Backward.policy`); its dtype is used.
    p_initial : jax.Array
        (S,) start distribution.
    terminal : jax.Array
        (S,) bool terminal mask.
    horizon : int
        Maximum number of time steps ``T`` summed (at least 1).
    tol : float
        Stop early once the last step added at most ``tol`` to every state (``irl_maxent``'s
        ``eps`` rule, with that last step included).

    Returns
    -------
    Forward
        ``svf``, the number of steps summed and the mass cut off by the horizon.
    """
    policy = jnp.asarray(policy)
    d0 = jnp.asarray(p_initial, policy.dtype)
    live = ~terminal
    # Terminal rows are zeroed once: mass arriving there is counted, then leaves.
    moving = jnp.where(live[:, None] & transitions.valid, policy, 0.0)

    def cond(carry):
        _, _, delta, t = carry
        return (t < horizon) & (delta > tol)

    def body(carry):
        svf, d, _, t = carry
        d_next = _propagate(transitions, d, moving)
        return svf + d_next, d_next, jnp.max(d_next), t + 1

    init = (d0, d0, jnp.asarray(jnp.inf, policy.dtype), jnp.int32(1))
    svf, d, _, steps = jax.lax.while_loop(cond, body, init)
    return Forward(svf, steps, jnp.sum(jnp.where(live, d, 0.0)))
