"""The blocked Gibbs sampler's types, its tables and the model's density in its layouts
(docs/architecture.md, "Blocked Gibbs").

The log-likelihoods are stored observation-major, ``(N, C * G)``
(:class:`SweepArrays`), so observation i's K slot likelihoods are one small gather from one
contiguous row.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.models.model import Hyper, ModelData, switch_pattern
from cbnirl.models.partitions import TruncatedPartition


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
    return SweepArrays(by_obs, table, row_prior_cdf(table, n_rows, cfg))


@partial(jax.jit, static_argnames=("alpha", "cfg"))
def sampler_tables(data: ModelData, alpha: float, cfg: GibbsConfig):
    """``(loglik_table(data, alpha), SweepArrays)`` in one compiled call (op by op, each of
    their small operations would be compiled on its own, at the start of every fit)."""
    loglik = loglik_table(data, alpha)
    return loglik, sweep_arrays(loglik, data.table, cfg)


def slot_rows(latent: dict, table: jnp.ndarray) -> jnp.ndarray:
    """Q-table row of every slot's constraint, ``(K,)``."""
    if "c" not in latent:
        return jnp.zeros_like(latent["g"])
    return table[switch_pattern(latent["c"]), latent["m"]]


def log_switch_prior(cfg: GibbsConfig) -> jnp.ndarray:
    """``log p(pattern)`` for every switch pattern, ``(2**n_sw,)``."""
    patterns = jnp.arange(2**cfg.num_switches)
    on = jnp.sum((patterns[:, None] >> jnp.arange(cfg.num_switches)) & 1, axis=1)
    return on * jnp.log(cfg.rho) + (cfg.num_switches - on) * jnp.log1p(-cfg.rho)


def log_theta_prior(latent: dict, cfg: GibbsConfig) -> jnp.ndarray:
    """Sum over slots of ``log p(g) + log p(c) + log p(m)``."""
    k = cfg.num_slots
    out = -k * jnp.log(cfg.num_goals)
    if "c" in latent:
        out += log_switch_prior(cfg)[switch_pattern(latent["c"])].sum() - k * jnp.log(cfg.num_grid)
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


def row_prior_cdf(table: jnp.ndarray, n_rows: int, cfg: GibbsConfig) -> jnp.ndarray:
    """Cumulative prior probability of the Q-table rows, ``(C,)``: (pattern, m) pushed through
    the table (pattern 0 maps every m to row 0)."""
    option = jnp.broadcast_to(jnp.exp(log_switch_prior(cfg))[:, None] / cfg.num_grid, table.shape)
    return jnp.cumsum(jnp.zeros(n_rows).at[table.ravel()].add(option.ravel()))
