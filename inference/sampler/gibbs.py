"""Blocked Gibbs sampling of the CBN-IRL model: pure ``init``/``step`` functions on NamedTuples
(docs/architecture.md, "Blocked Gibbs").

Block 1 resamples each assignment z_i in turn given the others (counts exclude i). Slots that
are empty are the "new partition" options: before each z_i update their parameters are redrawn
from the prior (Neal's algorithm 8; with the padded model this is the exact Gibbs conditional of
an empty slot). Block 2 draws every slot's (subgoal, switches, mean index) from its exact
conditional over all G x 2**n_switches x M options (empty slots: the prior).

Speed (``benchmarks/bench_gibbs.py``). The z loop is sequential, so on a CPU its cost is the
number of small operations per observation, not arithmetic; and random bits are costly to draw,
and each PRNG call site costly to compile. Hence the sweep's pieces:

* :mod:`~cbnirl.inference.sampler.state`: the types, and the log-likelihoods stored
  observation-major, so observation i's slot likelihoods are one contiguous row.
* :mod:`~cbnirl.inference.sampler.draws`: a sweep's randomness from one PRNG call made before
  the loop, one uniform per categorical draw and one random word per fresh prior cell.
* :mod:`~cbnirl.inference.sampler.blocks`: Block 1 on carried slot cells and counts (one-hot
  arithmetic, no scatter), Block 2 by one matmul and two exact stages, and the log joint of the
  new state assembled from the counts and scores already at hand: the same density as
  :func:`~cbnirl.inference.sampler.state.log_joint` (which the tests check against the model).
* this module: the state-level steps, with the split-merge moves of
  :mod:`cbnirl.inference.sampler.split_merge` between the blocks.

The names other modules use are re-exported here.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.blocks import (
    block_theta,
    block_z,
    crp_log_weights,
    inverse_temperature,
    log_joint_from_parts,
    slot_cells,
    slot_scores,
    theta_logits,
    z_logits,
)
from cbnirl.inference.sampler.draws import SweepDraws, prior_cells, sample_logits, sweep_draws
from cbnirl.inference.sampler.split_merge import split_merge_moves
from cbnirl.inference.sampler.state import (
    Anneal,
    GibbsConfig,
    GibbsState,
    SweepArrays,
    log_joint,
    log_theta_prior,
    loglik_table,
    make_config,
    sampler_tables,
    slot_rows,
    sweep_arrays,
)

__all__ = [
    "Anneal",
    "GibbsConfig",
    "GibbsState",
    "HalfSweep",
    "SweepArrays",
    "SweepDraws",
    "block_theta_step",
    "block_z_step",
    "crp_log_weights",
    "init_state",
    "log_joint",
    "log_theta_prior",
    "loglik_table",
    "make_config",
    "prior_cells",
    "sample_logits",
    "sampler_tables",
    "slot_rows",
    "slot_scores",
    "split_merge_step",
    "step",
    "sweep_arrays",
    "sweep_draws",
    "theta_logits",
    "z_logits",
]


def init_state(latent: dict, loglik, table, cfg: GibbsConfig, rng_key: jax.Array) -> GibbsState:
    """A state from initial latent values (e.g. a prior draw of the model)."""
    latent = {k: jnp.asarray(v, jnp.int32) for k, v in latent.items()}
    rows = slot_rows(latent, table)
    lik = loglik[rows[latent["z"]], latent["g"][latent["z"]], jnp.arange(cfg.num_obs)].sum()
    return GibbsState(
        latent=latent,
        log_joint=log_joint(latent, loglik, table, cfg),
        log_lik=lik,
        n_occupied=jnp.sum(jax.nn.one_hot(latent["z"], cfg.num_slots).sum(0) > 0),
        iteration=jnp.asarray(0, jnp.int32),
        rng_key=rng_key,
    )


class HalfSweep(NamedTuple):
    """A sweep between Block 1 and Block 2: the new z, its slot counts, and what the rest of
    the sweep draws from (so that a tempered sweep can run the split-merge moves on some of
    its replicas only, see :func:`cbnirl.inference.sampler.tempering.tempered_step`)."""

    z: jnp.ndarray  # (N,)
    counts: jnp.ndarray  # (K,) slot counts of z
    theta_u: jnp.ndarray  # uniforms of Block 2
    inv_t: jnp.ndarray  # () annealing's inverse temperature
    sm_key: jax.Array  # the split-merge moves' own stream
    key: jax.Array  # the state's key after this sweep


def block_z_step(
    state: GibbsState,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    anneal: Anneal | None = None,
    lik_beta: float | jnp.ndarray = 1.0,
) -> HalfSweep:
    """The first part of :func:`step`: Block 1."""
    key, sub = jax.random.split(state.rng_key)
    draws = sweep_draws(sub, cfg)
    inv_t = inverse_temperature(state.iteration, anneal)
    cells = slot_cells(state.latent, arrays.table, cfg)
    z, counts = block_z(state.latent["z"], cells, arrays, cfg, draws, inv_t, lik_beta)
    # The split-merge stream is folded from the sweep's, so without moves nothing changes.
    inv_t = jnp.asarray(inv_t, jnp.float32)  # an array, so that a vmap can return it
    return HalfSweep(z, counts, draws.theta, inv_t, jax.random.fold_in(sub, 1), key)


def split_merge_step(
    half: HalfSweep,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    n_moves: int,
    lik_beta: float | jnp.ndarray = 1.0,
    annealed: bool = False,
) -> HalfSweep:
    """``n_moves`` split-merge moves on the partition after Block 1 (at the sweep's annealing
    temperature where ``annealed``; without annealing the moves skip the annealed weights)."""
    inv_t = half.inv_t if annealed else 1.0
    z, _ = split_merge_moves(half.z, half.sm_key, arrays, cfg, n_moves, lik_beta, inv_t)
    counts = jnp.sum(z[:, None] == jnp.arange(cfg.num_slots), axis=0, dtype=jnp.int32)
    return half._replace(z=z, counts=counts)


def block_theta_step(
    state: GibbsState,
    half: HalfSweep,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    lik_beta: float | jnp.ndarray = 1.0,
) -> GibbsState:
    """The last part of :func:`step`: Block 2 and the new state's log joint."""
    latent, rows, scores = block_theta(half.z, arrays, cfg, half.theta_u, half.inv_t, lik_beta)
    joint, lik = log_joint_from_parts(latent, half.counts, rows, scores, cfg)
    return GibbsState(
        latent=latent,
        log_joint=joint,
        log_lik=lik,
        n_occupied=jnp.sum(half.counts > 0),
        iteration=state.iteration + 1,
        rng_key=half.key,
    )


def step(
    state: GibbsState,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    anneal: Anneal | None = None,
    lik_beta: float | jnp.ndarray = 1.0,
    split_merge: int = 0,
) -> GibbsState:
    """One sweep: Block 1 (every z_i), ``split_merge`` split-merge moves on the partition with
    the slots' parameters summed out (:mod:`cbnirl.inference.sampler.split_merge`), then Block 2
    (every slot's parameters).

    ``lik_beta < 1`` targets the tempered posterior ``prior x likelihood ** lik_beta`` (a
    replica of parallel tempering); 1 is the posterior.
    """
    half = block_z_step(state, arrays, cfg, anneal, lik_beta)
    if split_merge:
        half = split_merge_step(half, arrays, cfg, split_merge, lik_beta, anneal is not None)
    return block_theta_step(state, half, arrays, cfg, lik_beta)
