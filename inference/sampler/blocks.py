"""The two blocks of a Gibbs sweep, their exact conditionals in readable form, and the log joint
assembled from what the blocks compute (docs/architecture.md, "Blocked Gibbs").

Block 1 (:func:`block_z`) only needs, per slot, the *cell* ``row * G + g`` of its parameters
(Block 2 redraws every slot's parameters from scratch, whatever Block 1 left) and the slot
counts. Both live in the loop carry and are updated with one-hot arithmetic (no scatter: slow on
CPU, slower still under ``vmap``); the old z_i comes in as a scan input, the new one goes out.

Block 2 (:func:`block_theta`) gets every slot's scores with one matmul, then samples (switch
pattern, mean index) from its marginal and the subgoal given it: exact, with a score table of
K (P M + G) entries to draw from instead of K G P M.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.draws import SweepDraws, prior_cells, sample_logits
from cbnirl.inference.sampler.state import (
    Anneal,
    GibbsConfig,
    SweepArrays,
    log_switch_prior,
    log_theta_prior,
    slot_rows,
    sweep_arrays,
)
from cbnirl.models.partitions import log_eppf, log_labelling


def crp_log_weights(counts: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    """``log p(z_i = k | z_-i)`` up to a constant, from the counts ``(K,)`` that exclude i.

    An occupied slot gets ``n_k - d``; the ``eta + J d`` of a new block is shared evenly among
    the ``K - J`` empty slots (the labelling of the padded prior).
    """
    k = cfg.num_slots
    occupied = counts > 0
    n_blocks = occupied.sum(-1, keepdims=True)
    # the new-block weight for every J, then looked up: one operation fewer per z_i than logs
    j = jnp.arange(k + 1)
    new = (jnp.log(cfg.eta + j * cfg.discount) - jnp.log(jnp.maximum(k - j, 1)))[n_blocks]
    old = jnp.log(jnp.maximum(counts - cfg.discount, 1e-30))
    return jnp.where(occupied, old, new)


def z_logits(
    z: jnp.ndarray,
    i: int,
    rows: jnp.ndarray,
    g: jnp.ndarray,
    loglik: jnp.ndarray,
    cfg: GibbsConfig,
    lik_beta: float = 1.0,
) -> jnp.ndarray:
    """Unnormalised log conditional of z_i over the K slots (temperature 1), with the
    likelihood to the power ``lik_beta`` (a tempered replica's target, as in :func:`block_z`).

    The readable form of what :func:`block_z` computes from its carried counts and cells.
    """
    counts = jax.nn.one_hot(z, cfg.num_slots, dtype=jnp.float32).sum(0)
    counts = counts.at[z[i]].add(-1.0)
    return crp_log_weights(counts, cfg) + lik_beta * loglik[rows, g, i]


def slot_scores(z: jnp.ndarray, by_obs: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    """``scores[k, c * G + g]``: summed log-likelihood of slot k's members under cell (c, g).

    One ``(K, N) @ (N, C G)`` matmul; empty slots score 0.
    """
    members = jax.nn.one_hot(z, cfg.num_slots, dtype=by_obs.dtype, axis=0)  # (K, N)
    return members @ by_obs


def theta_logits(
    z: jnp.ndarray,
    loglik: jnp.ndarray,
    table: jnp.ndarray,
    cfg: GibbsConfig,
    lik_beta: float = 1.0,
):
    """Unnormalised log conditional of every slot's (g, pattern, m), ``(K, G, P, M)``, with the
    likelihood to the power ``lik_beta`` (as in :func:`block_theta`).

    The readable, fully enumerated form of what :func:`block_theta` samples in two stages.
    """
    arrays = sweep_arrays(loglik, table, cfg)
    scores = slot_scores(z, arrays.by_obs, cfg).reshape(cfg.num_slots, -1, cfg.num_goals)
    by_option = lik_beta * scores[:, table, :]  # (K, P, M, G)
    logits = jnp.moveaxis(by_option, -1, 1) - jnp.log(cfg.num_goals)
    if cfg.num_switches:
        logits = logits + log_switch_prior(cfg)[None, None, :, None] - jnp.log(cfg.num_grid)
    return logits


def _switch_bits(pattern: jnp.ndarray, n_switches: int) -> jnp.ndarray:
    return ((pattern[..., None] >> jnp.arange(n_switches)) & 1).astype(jnp.int32)


def inverse_temperature(iteration: jnp.ndarray, anneal: Anneal | None):
    """Annealing's ``1 / T`` at sweep ``iteration`` (1 without annealing)."""
    if anneal is None:
        return 1.0
    span = max(anneal.stop - anneal.start, 1)
    frac = jnp.clip((iteration - anneal.start) / span, 0.0, 1.0)
    return jnp.exp(-frac * jnp.log(anneal.final_temperature))


class _Visit(NamedTuple):
    """Scan input of observation i."""

    z_old: jnp.ndarray  # () its assignment before this sweep
    fresh: jnp.ndarray  # (K,) prior cells for the slots that are empty when i is visited
    u: jnp.ndarray  # () uniform for the draw
    lik: jnp.ndarray  # (C * G,) its log-likelihood under every cell


def block_z(
    z, cells, arrays: SweepArrays, cfg: GibbsConfig, draws: SweepDraws, inv_t, lik_beta=1.0
):
    """Block 1: every z_i in turn. Returns the new z and the final slot counts.

    ``lik_beta`` scales the likelihood only (a tempered replica of parallel tempering: the
    prior, which empty slots draw from, stays as it is); ``inv_t`` (annealing) scales all.
    """
    k = cfg.num_slots
    visits = _Visit(z, prior_cells(draws.fresh, arrays, cfg), draws.z, arrays.by_obs)
    slots = jnp.arange(k, dtype=jnp.int32)
    counts = jnp.sum(z[:, None] == slots, axis=0, dtype=jnp.int32)

    def visit(carry, x: _Visit):
        counts, cells = carry
        cells = jnp.where(counts == 0, x.fresh, cells)  # empty slots: parameters from the prior
        counts = counts - (slots == x.z_old)  # exclude i
        logits = (crp_log_weights(counts, cfg) + x.lik[cells] * lik_beta) * inv_t
        z_new = sample_logits(logits, x.u)
        return (counts + (slots == z_new), cells), z_new

    (counts, _), z = jax.lax.scan(visit, (counts, cells), visits)
    return z, counts


def block_theta(z, arrays: SweepArrays, cfg: GibbsConfig, u: jnp.ndarray, inv_t, lik_beta=1.0):
    """Block 2: every slot's (g, pattern, m) from its exact conditional.

    Two exact stages: (pattern, m) from its marginal ``logsumexp_g``, then g given its row. The
    uniform priors of g and m are constants and drop out. Returns the new parameters (as latent
    sites), their rows, and the untempered scores (for the log joint).
    """
    k, n_goals = cfg.num_slots, cfg.num_goals
    n_pat, n_grid = arrays.table.shape
    scores = slot_scores(z, arrays.by_obs, cfg).reshape(k, -1, n_goals)  # (K, C, G)
    tempered = scores * (lik_beta * inv_t)
    option = jax.nn.logsumexp(tempered, axis=-1)[:, arrays.table]  # (K, P, M)
    if cfg.num_switches:
        option = option + (log_switch_prior(cfg) * inv_t)[:, None]
    option = option.reshape(k, n_pat * n_grid)
    pick = sample_logits(option, u[0])
    pattern, m = pick // n_grid, pick % n_grid
    rows = arrays.table[pattern, m]
    by_goal = jnp.take_along_axis(tempered, rows[:, None, None], axis=1)[:, 0]  # (K, G)
    g = sample_logits(by_goal, u[1])
    out = {"z": z, "g": g.astype(jnp.int32)}
    if cfg.num_switches:
        out["c"] = _switch_bits(pattern, cfg.num_switches)
        out["m"] = m.astype(jnp.int32)
    return out, rows, scores


def log_joint_from_parts(latent, counts, rows, scores, cfg: GibbsConfig):
    """:func:`~cbnirl.inference.sampler.state.log_joint` from the slot counts and scores: the
    same density, no N-sized gather, and its likelihood part.

    The likelihood of the members of slot k under its parameters is ``scores[k, row_k, g_k]``
    (empty slots score 0).
    """
    prior_z = log_eppf(counts, cfg.eta, cfg.discount) + log_labelling(counts)
    slots = jnp.arange(cfg.num_slots)
    lik = scores[slots, rows, latent["g"]].sum()
    return prior_z + log_theta_prior(latent, cfg) + lik, lik


def slot_cells(latent: dict, table: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    """The cell ``row * G + g`` of every slot's parameters, ``(K,)``."""
    return slot_rows(latent, table) * cfg.num_goals + latent["g"]
