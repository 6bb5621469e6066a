"""The CBN-IRL joint as a NumPyro model: the single source of truth for every sampler.

For N observed state-action pairs (s_i, a_i)::

    z ~ TruncatedPartition(eta, N, K)                      CRP (or Pitman-Yor) partition prior
    for each slot j < K:
        g_j ~ Uniform{0..G-1}                              subgoal among the observed states
        c_j ~ Bernoulli(rho)^n_switches                    constraint switch(es)
        m_j ~ Uniform{0..M-1}                              constraint mean index into F
    a_i ~ Categorical(softmax(alpha * Q*(s_i, . ; g_{z_i}, row(c_{z_i}, m_{z_i}))))
    s'_i ~ T_row(. | s_i, a_i)                             the observed move, under the
                                                           partition's truncated dynamics

``row(c, m)`` is the Q-table row of the constraint (:mod:`cbnirl.models.layout`); pattern 0 is
"no constraint". BN-IRL has no switches (every partition unconstrained).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

from cbnirl.models.annotations import mixture_factor, slot_mixture
from cbnirl.models.partitions import TruncatedPartition


class ModelData(NamedTuple):
    """The arrays the model conditions on."""

    q_obs: jnp.ndarray  # (C, G, N, A) Q* at the observed states, for every constraint row
    actions: jnp.ndarray  # (N,) observed action indices
    table: jnp.ndarray  # (2**n_switches, M) Q-table row of each (switch pattern, mean index)
    # (C, N) log T_c(s'_i | s_i, a_i) of the observed moves (models.mdp.observed_transition_logp);
    # None: the policy term only (moves leaving a band are not penalised).
    log_trans: jnp.ndarray | None = None


class Hyper(NamedTuple):
    """Model hyperparameters (all static for jit)."""

    alpha: float = 100.0  # rationality of the Boltzmann policy
    eta: float = 0.1  # partition concentration
    rho: float = 0.5  # prior probability of each constraint switch
    num_slots: int = 10  # truncation level K
    discount: float = 0.0  # Pitman-Yor discount (0: CRP)


def switch_pattern(c: jnp.ndarray) -> jnp.ndarray:
    """Integer pattern ``sum_k c_k 2**k`` of switch vectors ``(..., n_switches)``."""
    weights = 2 ** jnp.arange(c.shape[-1], dtype=jnp.int32)
    return jnp.sum(c.astype(jnp.int32) * weights, axis=-1)


def constraint_row(table: jnp.ndarray, c: jnp.ndarray | None, m: jnp.ndarray | None) -> jnp.ndarray:
    """Q-table row of each slot from its switches ``c (K, n_sw)`` and mean index ``m (K,)``."""
    if c is None:
        return jnp.zeros((), jnp.int32) if m is None else jnp.zeros_like(m)
    return table[switch_pattern(c), m]


DEFAULT_HYPER = Hyper()


def cbnirl_model(data: ModelData, hyper: Hyper = DEFAULT_HYPER) -> None:
    """The CBN-IRL joint over partitions, subgoals, constraints and observed actions.

    With ``data.table`` of shape ``(1, M)`` (no switches) this is BN-IRL.
    """
    q_obs, actions, table, log_trans = data
    n_rows, n_goals, n_obs, _ = q_obs.shape
    n_patterns, n_grid = table.shape
    n_switches = n_patterns.bit_length() - 1
    k = hyper.num_slots
    z = numpyro.sample("z", TruncatedPartition(hyper.eta, n_obs, k, hyper.discount))
    c = m = None
    with numpyro.plate("slots", k):
        g = numpyro.sample("g", dist.Categorical(logits=jnp.zeros(n_goals)))
        if n_switches > 0:
            c = numpyro.sample(
                "c", dist.Bernoulli(probs=hyper.rho).expand([n_switches]).to_event(1)
            ).astype(jnp.int32)
            m = numpyro.sample("m", dist.Categorical(logits=jnp.zeros(n_grid)))
    row = constraint_row(table, c, m) if c is not None else jnp.zeros(k, jnp.int32)
    logits = hyper.alpha * q_obs[row[z], g[z], jnp.arange(n_obs)]
    # Each observation's terms depend on the slots only through slot z_i: declared, so that the
    # generic kernel can tabulate them (cbnirl.models.annotations).
    with numpyro.plate("obs", n_obs):
        numpyro.sample(
            "a", dist.Categorical(logits=logits), obs=actions, infer=slot_mixture("z", "slots")
        )
        if log_trans is not None:
            mixture_factor("moves", log_trans[row[z], jnp.arange(n_obs)], "z", "slots")
