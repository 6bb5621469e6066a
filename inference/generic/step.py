"""The generic kernel's state and its step: every replica's sweep, the split-merge moves, and
the swaps of parallel tempering, as pure functions (docs/architecture.md, "Generic blocked
Gibbs")."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.generic import split_merge as sm
from cbnirl.inference.generic.program import Program
from cbnirl.inference.generic.sweep import GenericState, block_step, evaluate
from cbnirl.inference.sampler.blocks import inverse_temperature
from cbnirl.inference.sampler.state import Anneal
from cbnirl.inference.sampler.tempering import swap_permutation


class Moves(NamedTuple):
    """The step's static settings."""

    betas: tuple[float, ...]  # likelihood powers of the replicas, the first 1
    anneal: Anneal | None
    split_merge: int  # split-merge moves per sweep
    split_merge_replicas: int  # on this many of the coldest replicas


class GenericKernelState(NamedTuple):
    """What ``numpyro.infer.MCMC`` carries: replica 0 in front, every replica behind it."""

    latent: dict
    log_joint: jnp.ndarray
    n_occupied: jnp.ndarray
    replicas: GenericState  # every field with a leading (R,) axis
    swaps: jnp.ndarray  # (R - 1,) accepted swaps of each neighbouring pair
    table: jnp.ndarray  # (V, N) the slot mixture's table; (0, 0) without one
    statics: tuple  # per block, its static sites' table (C, slices); (0, 0) without
    slot_prior: jnp.ndarray  # (V,) one slot's normalised log prior, for split-merge; (0,)
    rng_key: jax.Array


def replica_sweep(
    prog: Program, rep: GenericState, tables: tuple, beta, moves: Moves, sm_on: bool
) -> GenericState:
    """One sweep of one replica at likelihood power ``beta``."""
    key, sub = jax.random.split(rep.rng_key)
    keys = jax.random.split(sub, len(prog.plans) + 1)
    inv_t = inverse_temperature(rep.iteration, moves.anneal)
    table, statics, slot_prior = tables
    latent = rep.latent
    for b, plan in enumerate(prog.plans):
        if sm_on and moves.split_merge and plan.role == "slots":
            latent = sm.moves(
                prog, latent, table, slot_prior, keys[-1], moves.split_merge, beta, inv_t
            )
        latent = block_step(prog, plan, latent, table, statics[b], keys[b], beta, inv_t)
    log_joint, log_lik, occupied = evaluate(prog, latent)
    return GenericState(latent, log_joint, log_lik, occupied, rep.iteration + 1, key)


def step(prog: Program, state: GenericKernelState, moves: Moves) -> GenericKernelState:
    """One sweep of every replica, then (with tempering) swaps between one parity of pairs."""
    betas = jnp.asarray(moves.betas, jnp.float32)
    n_sm = min(moves.split_merge_replicas, len(moves.betas))

    def sweep(reps, b, on):
        return jax.vmap(lambda r, beta: replica_sweep(prog, r, tables, beta, moves, on))(reps, b)

    tables = (state.table, state.statics, state.slot_prior)
    reps = state.replicas
    if 0 < n_sm < len(moves.betas):
        head = sweep(jax.tree.map(lambda x: x[:n_sm], reps), betas[:n_sm], True)
        tail = sweep(jax.tree.map(lambda x: x[n_sm:], reps), betas[n_sm:], False)
        reps = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), head, tail)
    else:
        reps = sweep(reps, betas, n_sm > 0)
    key, sub = jax.random.split(state.rng_key)
    swaps = state.swaps
    if len(moves.betas) > 1:
        u = jax.random.uniform(sub, (len(moves.betas) - 1,), minval=1e-12)
        perm, accept = swap_permutation(reps.log_lik, betas, reps.iteration[0] % 2, u)
        moved = jax.tree.map(
            lambda x: x[perm], (reps.latent, reps.log_joint, reps.log_lik, reps.n_occupied)
        )
        reps = reps._replace(
            latent=moved[0], log_joint=moved[1], log_lik=moved[2], n_occupied=moved[3]
        )
        swaps = swaps + accept.astype(jnp.int32)
    return state._replace(
        latent=jax.tree.map(lambda x: x[0], reps.latent),
        log_joint=reps.log_joint[0],
        n_occupied=reps.n_occupied[0],
        replicas=reps,
        swaps=swaps,
        rng_key=key,
    )
