"""Blocked Gibbs sampling of the CBN-IRL model: pure ``init``/``step`` functions on NamedTuples.

Block 1 resamples each assignment z_i in turn given the others (counts exclude i). Slots that
are empty are the "new partition" options: before each z_i update their parameters are redrawn
from the prior (Neal's algorithm 8; with the padded model this is the exact Gibbs conditional of
an empty slot). Block 2 draws every slot's (subgoal, switches, mean index) from its exact
conditional over all G x 2**n_switches x M options (empty slots: the prior).

Speed (``benchmarks/bench_gibbs.py``). The z loop is sequential, so on a CPU its cost is the
number of small operations per observation, not arithmetic; and threefry random bits cost
about 10 ns each to draw and a tenth of a second per call site to compile. Hence:

* Block 1 only needs, per slot, the *cell* ``row * G + g`` of its parameters (Block 2 redraws
  every slot's parameters from scratch, whatever Block 1 left) and the slot counts. Both live in
  the loop carry and are updated with one-hot arithmetic (no scatter: slow on CPU, slower still
  under ``vmap``); the old z_i comes in as a scan input, the new one goes out.
* The log-likelihoods are stored observation-major, ``(N, C * G)``, so observation i's K slot
  likelihoods are one small gather from one contiguous row.
* A sweep's randomness is one PRNG call made before the loop: one uniform per categorical draw
  (inverse CDF, not K Gumbels) and one random word per fresh prior cell (not five).
* Block 2 gets every slot's scores with one matmul, then samples (switch pattern, mean index)
  from its marginal and the subgoal given it: exact, with a score table of K (P M + G) entries to
  draw from instead of K G P M.
* The log joint of the new state is assembled from the counts and scores already at hand; it
  is the same density as :func:`log_joint` (which the tests check against the model).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.split_merge import split_merge_moves
from cbnirl.models.model import Hyper, ModelData, switch_pattern
from cbnirl.models.partitions import TruncatedPartition, log_eppf, log_labelling


class GibbsConfig(NamedTuple):
    """Static sizes and hyperparameters of a sampler."""

    num_obs: int
    num_goals: int
    num_grid: int
    num_switches: int
    num_slots: int
    eta: float
    rho: float
    discount: float


class Anneal(NamedTuple):
    """Explicit annealing for MAP search (NOT posterior sampling): conditionals ** (1 / T).

    T is 1 before sweep ``start``, falls geometrically to ``final_temperature`` at sweep
    ``stop`` and stays there.
    """

    start: int
    stop: int
    final_temperature: float = 0.1


class GibbsState(NamedTuple):
    """The sampler's state; ``latent`` holds the model's latent sites."""

    latent: dict  # {"z": (N,), "g": (K,), "c": (K, n_sw), "m": (K,)} (c, m absent in BN-IRL)
    log_joint: jnp.ndarray  # log p(latent, observations) at temperature 1
    n_occupied: jnp.ndarray  # occupied slots
    iteration: jnp.ndarray
    rng_key: jax.Array
    log_lik: jnp.ndarray | float = 0.0  # log p(observations | latent): what tempering scales


class SweepArrays(NamedTuple):
    """The model's arrays in the layouts a sweep reads (built once per fit)."""

    by_obs: jnp.ndarray  # (N, C * G) float32: ``by_obs[i, c * G + g] = L[c, g, i]``
    table: jnp.ndarray  # (2**n_sw, M) int32 Q-table row of each (switch pattern, mean index)
    row_cdf: jnp.ndarray  # (C,) cumulative prior probability of the rows (for fresh cells)


def make_config(data: ModelData, hyper: Hyper) -> GibbsConfig:
    """The static configuration of the sampler of ``cbnirl_model(data, hyper)``."""
    _, n_goals, n_obs, _ = data.q_obs.shape
    n_patterns, n_grid = data.table.shape
    return GibbsConfig(
        num_obs=int(n_obs),
        num_goals=int(n_goals),
        num_grid=int(n_grid),
        num_switches=int(n_patterns).bit_length() - 1,
        num_slots=int(hyper.num_slots),
        eta=float(hyper.eta),
        rho=float(hyper.rho),
        discount=float(hyper.discount),
    )


def loglik_table(data: ModelData, alpha: float) -> jnp.ndarray:
    """``L[c, g, i] = log softmax(alpha Q*(s_i, .; g, c))[a_i] + log T_c(s'_i | s_i, a_i)``,
    shape ``(C, G, N)`` (the second term where ``data.log_trans`` is given)."""
    logp = jax.nn.log_softmax(alpha * jnp.asarray(data.q_obs, jnp.float32), axis=-1)
    n_obs = logp.shape[2]
    out = logp[:, :, jnp.arange(n_obs), jnp.asarray(data.actions)]
    if data.log_trans is not None:
        out = out + jnp.asarray(data.log_trans, jnp.float32)[:, None, :]
    return out


def sweep_arrays(loglik: jnp.ndarray, table: jnp.ndarray, cfg: GibbsConfig) -> SweepArrays:
    """``loglik (C, G, N)`` transposed to observation-major cells, and the constraint table."""
    n_rows, n_goals, n_obs = loglik.shape
    by_obs = jnp.asarray(loglik, jnp.float32).reshape(n_rows * n_goals, n_obs).T
    table = jnp.asarray(table, jnp.int32)
    return SweepArrays(by_obs, table, _row_prior_cdf(table, n_rows, cfg))


@partial(jax.jit, static_argnames=("alpha", "cfg"))
def sampler_tables(data: ModelData, alpha: float, cfg: GibbsConfig):
    """``(loglik_table(data, alpha), SweepArrays)`` in one compiled call (op by op, each of
    their small operations would be compiled on its own: seconds at the start of a fit)."""
    loglik = loglik_table(data, alpha)
    return loglik, sweep_arrays(loglik, data.table, cfg)


def slot_rows(latent: dict, table: jnp.ndarray) -> jnp.ndarray:
    """Q-table row of every slot's constraint, ``(K,)``."""
    if "c" not in latent:
        return jnp.zeros_like(latent["g"])
    return table[switch_pattern(latent["c"]), latent["m"]]


def _log_switch_prior(cfg: GibbsConfig) -> jnp.ndarray:
    """``log p(pattern)`` for every switch pattern, ``(2**n_sw,)``."""
    patterns = jnp.arange(2**cfg.num_switches)
    on = jnp.sum((patterns[:, None] >> jnp.arange(cfg.num_switches)) & 1, axis=1)
    return on * jnp.log(cfg.rho) + (cfg.num_switches - on) * jnp.log1p(-cfg.rho)


def log_theta_prior(latent: dict, cfg: GibbsConfig) -> jnp.ndarray:
    """Sum over slots of ``log p(g) + log p(c) + log p(m)``."""
    k = cfg.num_slots
    out = -k * jnp.log(cfg.num_goals)
    if "c" in latent:
        out += _log_switch_prior(cfg)[switch_pattern(latent["c"])].sum() - k * jnp.log(cfg.num_grid)
    return out


def log_joint(latent: dict, loglik: jnp.ndarray, table: jnp.ndarray, cfg: GibbsConfig):
    """``log p(z, theta, a)``: the model's own density, written out for speed."""
    prior_z = TruncatedPartition(cfg.eta, cfg.num_obs, cfg.num_slots, cfg.discount).log_prob(
        latent["z"]
    )
    rows = slot_rows(latent, table)
    z = latent["z"]
    lik = loglik[rows[z], latent["g"][z], jnp.arange(cfg.num_obs)].sum()
    return prior_z + log_theta_prior(latent, cfg) + lik


def _switch_bits(pattern: jnp.ndarray, n_switches: int) -> jnp.ndarray:
    return ((pattern[..., None] >> jnp.arange(n_switches)) & 1).astype(jnp.int32)


def _to_uniform(bits: jnp.ndarray) -> jnp.ndarray:
    """Uniform on (0, 1] from 32 random bits (24-bit resolution, as float32 allows)."""
    return ((bits >> 8) + 1).astype(jnp.float32) * 2.0**-24


def _inverse_cdf(weights: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Index drawn with probability ``weights / weights.sum()`` along the last axis, from
    ``u`` in (0, 1]: the first index whose cumulative weight reaches ``u`` times the total."""
    cum = jnp.cumsum(weights, axis=-1)
    return jnp.sum(cum < u[..., None] * cum[..., -1:], axis=-1, dtype=jnp.int32)


def _sample_logits(logits: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Categorical draw from unnormalised log-probabilities along the last axis.

    One uniform per draw instead of one Gumbel per category: random bits, not arithmetic,
    dominate a sweep's cost on a CPU.
    """
    return _inverse_cdf(jnp.exp(logits - logits.max(axis=-1, keepdims=True)), u)


def _row_prior_cdf(table: jnp.ndarray, n_rows: int, cfg: GibbsConfig) -> jnp.ndarray:
    """Cumulative prior probability of the Q-table rows, ``(C,)``: (pattern, m) pushed through
    the table (pattern 0 maps every m to row 0)."""
    option = jnp.broadcast_to(jnp.exp(_log_switch_prior(cfg))[:, None] / cfg.num_grid, table.shape)
    return jnp.cumsum(jnp.zeros(n_rows).at[table.ravel()].add(option.ravel()))


# Up to this many Q-table rows, a fresh row is found by comparing with every cumulative
# probability at once (fast for the C = M + 1 rows of family "all"), beyond it by bisection.
_COMPARE_ALL_ROWS = 64


def prior_cells(bits: jnp.ndarray, arrays: SweepArrays, cfg: GibbsConfig) -> jnp.ndarray:
    """Cells ``row * G + g`` of slot parameters drawn from the prior, one per 32 random bits.

    ``g`` is the residue of the bits mod G and the row an inverse-CDF draw from the quotient
    (so both biases are below ``G / 2**32``): one random word per fresh parameter set, where
    sampling g, switches and m separately took five.
    """
    g = (bits % cfg.num_goals).astype(jnp.int32)
    if not cfg.num_switches:
        return g
    span = (2**32 - 1) // cfg.num_goals + 1  # number of distinct quotients
    u = ((bits // cfg.num_goals).astype(jnp.float32) + 0.5) * (1.0 / span)
    target = u * arrays.row_cdf[-1]
    if arrays.row_cdf.shape[0] <= _COMPARE_ALL_ROWS:
        row = jnp.sum(arrays.row_cdf < target[..., None], axis=-1, dtype=jnp.int32)
    else:  # many rows (family "subsets"): binary search
        row = jnp.searchsorted(arrays.row_cdf, target, side="left").astype(jnp.int32)
    return jnp.minimum(row, arrays.row_cdf.shape[0] - 1) * cfg.num_goals + g


class SweepDraws(NamedTuple):
    """Every random number of one sweep, from one call of the PRNG (each call costs time to run
    and, more so, to compile)."""

    z: jnp.ndarray  # (N,) uniforms of the z_i draws
    fresh: jnp.ndarray  # (N, K) random bits of the prior cells offered to z_i
    theta: jnp.ndarray  # (2, K) uniforms of each slot's (pattern, m) and g draws


def sweep_draws(key: jax.Array, cfg: GibbsConfig) -> SweepDraws:
    """The random numbers of one sweep."""
    n, k = cfg.num_obs, cfg.num_slots
    bits = jax.random.bits(key, (n * k + n + 2 * k,), jnp.uint32)
    return SweepDraws(
        _to_uniform(bits[:n]),
        bits[n : n + n * k].reshape(n, k),
        _to_uniform(bits[n + n * k :]).reshape(2, k),
    )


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
    z: jnp.ndarray, i: int, rows: jnp.ndarray, g: jnp.ndarray, loglik: jnp.ndarray, cfg: GibbsConfig
) -> jnp.ndarray:
    """Unnormalised log conditional of z_i over the K slots (temperature 1).

    The readable form of what :func:`_block_z` computes from its carried counts and cells.
    """
    counts = jax.nn.one_hot(z, cfg.num_slots, dtype=jnp.float32).sum(0)
    counts = counts.at[z[i]].add(-1.0)
    return crp_log_weights(counts, cfg) + loglik[rows, g, i]


def slot_scores(z: jnp.ndarray, by_obs: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    """``scores[k, c * G + g]``: summed log-likelihood of slot k's members under cell (c, g).

    One ``(K, N) @ (N, C G)`` matmul; empty slots score 0.
    """
    members = jax.nn.one_hot(z, cfg.num_slots, dtype=by_obs.dtype, axis=0)  # (K, N)
    return members @ by_obs


def theta_logits(z: jnp.ndarray, loglik: jnp.ndarray, table: jnp.ndarray, cfg: GibbsConfig):
    """Unnormalised log conditional of every slot's (g, pattern, m), ``(K, G, P, M)``.

    The readable, fully enumerated form of what :func:`_block_theta` samples in two stages.
    """
    arrays = sweep_arrays(loglik, table, cfg)
    scores = slot_scores(z, arrays.by_obs, cfg).reshape(cfg.num_slots, -1, cfg.num_goals)
    by_option = scores[:, table, :]  # (K, P, M, G)
    logits = jnp.moveaxis(by_option, -1, 1) - jnp.log(cfg.num_goals)
    if cfg.num_switches:
        logits = logits + _log_switch_prior(cfg)[None, None, :, None] - jnp.log(cfg.num_grid)
    return logits


def _inverse_temperature(iteration: jnp.ndarray, anneal: Anneal | None):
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


def _block_z(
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
        z_new = _sample_logits(logits, x.u)
        return (counts + (slots == z_new), cells), z_new

    (counts, _), z = jax.lax.scan(visit, (counts, cells), visits)
    return z, counts


def _block_theta(z, arrays: SweepArrays, cfg: GibbsConfig, u: jnp.ndarray, inv_t, lik_beta=1.0):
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
        option = option + (_log_switch_prior(cfg) * inv_t)[:, None]
    option = option.reshape(k, n_pat * n_grid)
    pick = _sample_logits(option, u[0])
    pattern, m = pick // n_grid, pick % n_grid
    rows = arrays.table[pattern, m]
    by_goal = jnp.take_along_axis(tempered, rows[:, None, None], axis=1)[:, 0]  # (K, G)
    g = _sample_logits(by_goal, u[1])
    out = {"z": z, "g": g.astype(jnp.int32)}
    if cfg.num_switches:
        out["c"] = _switch_bits(pattern, cfg.num_switches)
        out["m"] = m.astype(jnp.int32)
    return out, rows, scores


def _log_joint_from_parts(latent, counts, rows, scores, cfg: GibbsConfig):
    """:func:`log_joint` from the slot counts and scores: the same density, no N-sized gather,
    and its likelihood part.

    The likelihood of the members of slot k under its parameters is ``scores[k, row_k, g_k]``
    (empty slots score 0).
    """
    prior_z = log_eppf(counts, cfg.eta, cfg.discount) + log_labelling(counts)
    slots = jnp.arange(cfg.num_slots)
    lik = scores[slots, rows, latent["g"]].sum()
    return prior_z + log_theta_prior(latent, cfg) + lik, lik


def _cells(latent: dict, table: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    return slot_rows(latent, table) * cfg.num_goals + latent["g"]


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
    inv_t = _inverse_temperature(state.iteration, anneal)
    cells = _cells(state.latent, arrays.table, cfg)
    z, counts = _block_z(state.latent["z"], cells, arrays, cfg, draws, inv_t, lik_beta)
    # The split-merge stream is folded from the sweep's, so without moves nothing changes.
    inv_t = jnp.asarray(inv_t, jnp.float32)  # an array, so that a vmap can return it
    return HalfSweep(z, counts, draws.theta, inv_t, jax.random.fold_in(sub, 1), key)


def split_merge_step(
    half: HalfSweep,
    arrays: SweepArrays,
    cfg: GibbsConfig,
    n_moves: int,
    lik_beta: float | jnp.ndarray = 1.0,
) -> HalfSweep:
    """``n_moves`` split-merge moves on the partition after Block 1."""
    z, _ = split_merge_moves(half.z, half.sm_key, arrays, cfg, n_moves, lik_beta, half.inv_t)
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
    latent, rows, scores = _block_theta(half.z, arrays, cfg, half.theta_u, half.inv_t, lik_beta)
    joint, lik = _log_joint_from_parts(latent, half.counts, rows, scores, cfg)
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
        half = split_merge_step(half, arrays, cfg, split_merge, lik_beta)
    return block_theta_step(state, half, arrays, cfg, lik_beta)
