"""Parallel tempering of the blocked Gibbs sampler: replicas at likelihood powers
``1 = beta_0 > beta_1 > ... > beta_{R-1}``, with swaps between neighbours.

Replica r targets ``prior x likelihood ** beta_r``: the flatter replicas cross between partition
structures that single-site Gibbs updates of z cannot leave (merging two partitions one
observation at a time passes through states of far lower density). After every sweep the pairs
``(r, r + 1)`` of one parity (even pairs on even sweeps, odd on odd, the deterministic even-odd
scheme) exchange their states with probability ``min(1, exp((beta_r - beta_{r+1}) (L_{r+1} -
L_r)))``, L the log-likelihood: a Metropolis move on the product of the replicas' targets, so
replica 0 samples the exact posterior. Only replica 0 is reported.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.gibbs import (
    GibbsConfig,
    GibbsState,
    SweepArrays,
    block_theta_step,
    block_z_step,
    split_merge_step,
)


class TemperedState(NamedTuple):
    """Replicas stacked on a leading axis; ``latent``, ``log_joint``, ``n_occupied`` mirror
    replica 0 (the posterior), which is what a run records."""

    latent: dict
    log_joint: jnp.ndarray
    n_occupied: jnp.ndarray
    replicas: GibbsState  # every field with a leading (R,) axis
    swaps: jnp.ndarray  # (R - 1,) accepted swaps of each neighbouring pair, so far
    rng_key: jax.Array


def check_betas(betas) -> tuple[float, ...]:
    """The inverse temperatures as a tuple: first 1, strictly decreasing, positive.

    Raises
    ------
    ValueError
        Naming what is wrong.
    """
    b = tuple(float(x) for x in betas)
    if len(b) < 2 or b[0] != 1.0:
        raise ValueError(f"tempering: expected at least two powers, the first 1, got {b}")
    if any(not (0.0 < y < x) for x, y in zip(b, b[1:], strict=False)):
        raise ValueError(f"tempering: expected strictly decreasing powers in (0, 1], got {b}")
    return b


def tempered_state(replicas: GibbsState, rng_key: jax.Array) -> TemperedState:
    """Wrap stacked replicas (leading axis R)."""
    n = replicas.log_joint.shape[0]
    return TemperedState(
        latent=jax.tree.map(lambda x: x[0], replicas.latent),
        log_joint=replicas.log_joint[0],
        n_occupied=replicas.n_occupied[0],
        replicas=replicas,
        swaps=jnp.zeros(n - 1, jnp.int32),
        rng_key=rng_key,
    )


def swap_permutation(lik: jnp.ndarray, betas: jnp.ndarray, parity, u: jnp.ndarray):
    """Which replica's state each slot takes after this sweep's swaps, and the accepted pairs."""
    n = lik.shape[0]
    pairs = jnp.arange(n - 1)
    log_ratio = (betas[:-1] - betas[1:]) * (lik[1:] - lik[:-1])
    accept = (pairs % 2 == parity) & (jnp.log(u) < log_ratio)
    idx = jnp.arange(n)
    up = jnp.concatenate([accept, jnp.zeros(1, bool)])  # slot r takes r + 1
    down = jnp.concatenate([jnp.zeros(1, bool), accept])  # slot r + 1 takes r
    perm = jnp.where(up, idx + 1, jnp.where(down, idx - 1, idx))
    return perm, accept


def tempered_step(
    state: TemperedState,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    betas: jnp.ndarray,
    split_merge: int = 0,
    split_merge_replicas: int | None = None,
) -> TemperedState:
    """One sweep of every replica at its power, then swaps between one parity of pairs.

    ``split_merge`` split-merge moves (:func:`~cbnirl.inference.sampler.gibbs.step`) run on the
    ``split_merge_replicas`` coldest replicas (default: all). Each replica's sweep leaves its
    own target invariant with or without them, so the tempered chain is exact either way.

    Why fewer: under ``vmap`` the moves' sequential allocation costs every replica in full,
    while the single-site sweep costs about what one replica's does, so the moves' cost grows
    with the number of replicas that make them. Why all by default: moves on the flat replicas
    reach the posterior through the swaps, and with the moves on the coldest replica only the
    eta 1e-3 arm fit of Table 1 does not mix.
    """
    reps = state.replicas
    halves = jax.vmap(lambda s, b: block_z_step(s, arrays, cfg, None, b))(reps, betas)
    n = betas.shape[0] if split_merge_replicas is None else min(split_merge_replicas, len(betas))
    if split_merge and n > 0:
        cold = jax.tree.map(lambda x: x[:n], halves)
        cold = jax.vmap(lambda h, b: split_merge_step(h, arrays, cfg, split_merge, b))(
            cold, betas[:n]
        )
        halves = jax.tree.map(lambda x, y: x.at[:n].set(y), halves, cold)
    reps = jax.vmap(lambda s, h, b: block_theta_step(s, h, arrays, cfg, b))(reps, halves, betas)
    key, sub = jax.random.split(state.rng_key)
    u = jax.random.uniform(sub, (betas.shape[0] - 1,), minval=1e-12)
    perm, accept = swap_permutation(reps.log_lik, betas, reps.iteration[0] % 2, u)
    moved = jax.tree.map(
        lambda x: x[perm], (reps.latent, reps.log_joint, reps.log_lik, reps.n_occupied)
    )
    reps = reps._replace(latent=moved[0], log_joint=moved[1], log_lik=moved[2], n_occupied=moved[3])
    return TemperedState(
        latent=jax.tree.map(lambda x: x[0], reps.latent),
        log_joint=reps.log_joint[0],
        n_occupied=reps.n_occupied[0],
        replicas=reps,
        swaps=state.swaps + accept.astype(jnp.int32),
        rng_key=key,
    )
