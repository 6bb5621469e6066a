"""The random numbers of a Gibbs sweep and the categorical draws made from them
(docs/architecture.md, "Blocked Gibbs").

A sweep's randomness is one PRNG call made before the loop (each call site costs time to run
and, more so, to compile): one uniform per categorical draw (inverse CDF, not K Gumbels) and
one random word per fresh prior cell (not five).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.state import GibbsConfig, SweepArrays


def _to_uniform(bits: jnp.ndarray) -> jnp.ndarray:
    """Uniform on (0, 1] from 32 random bits (24-bit resolution, as float32 allows)."""
    return ((bits >> 8) + 1).astype(jnp.float32) * 2.0**-24


def _inverse_cdf(weights: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Index drawn with probability ``weights / weights.sum()`` along the last axis, from
    ``u`` in (0, 1]: the first index whose cumulative weight reaches ``u`` times the total."""
    cum = jnp.cumsum(weights, axis=-1)
    return jnp.sum(cum < u[..., None] * cum[..., -1:], axis=-1, dtype=jnp.int32)


def sample_logits(logits: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Categorical draw from unnormalised log-probabilities along the last axis.

    One uniform per draw instead of one Gumbel per category: random bits, not arithmetic,
    dominate a sweep's cost on a CPU.
    """
    return _inverse_cdf(jnp.exp(logits - logits.max(axis=-1, keepdims=True)), u)


# Up to this many Q-table rows, a fresh row is found by comparing with every cumulative
# probability at once (fast for the C = M + 1 rows of family "all"), beyond it by bisection.
_COMPARE_ALL_ROWS = 64


def prior_cells(bits: jnp.ndarray, arrays: SweepArrays, cfg: GibbsConfig) -> jnp.ndarray:
    """Cells ``row * G + g`` of slot parameters drawn from the prior, one per 32 random bits.

    ``g`` is the residue of the bits mod G and the row an inverse-CDF draw from the quotient
    (so both biases are below ``G / 2**32``): one random word per fresh parameter set, where
    sampling g, switches and m separately would take five.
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
