"""One sweep of the generic kernel as pure functions on NamedTuples
(docs/architecture.md, "Generic blocked Gibbs").

For each block, slice by slice, every candidate value is substituted into the model (vmapped)
and scored by the block's terms alone: the log-probabilities of the sites that depend on the
block's sites (:attr:`BlockPlan.direct`, found from the model's jaxpr), summed over their
elements, and, for a model that declares a slot mixture, its likelihood terms read from the
mixture table (a slot block: the table's rows summed over the slot's members; a selector element
z_i: observation i's entry for each slot's parameters; a site the selector is computed from:
every observation's entry under the selector that candidate gives). Nothing else of the model
is computed. The draw is exact, from the normalised scores; likelihood sites are raised to the
replica's power ``beta``, and annealing raises everything to ``inv_t``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.generic.blocks import BlockPlan
from cbnirl.inference.generic.mixture import mixture_terms, selector_values
from cbnirl.inference.generic.program import Program
from cbnirl.inference.sampler.draws import sample_logits


class GenericState(NamedTuple):
    """One chain (or one replica) of the generic kernel."""

    latent: dict
    log_joint: jnp.ndarray  # log p(latent, observations)
    log_lik: jnp.ndarray  # log p(observations | latent): what tempering scales
    n_occupied: jnp.ndarray  # distinct selector values (0 without a slot mixture)
    iteration: jnp.ndarray
    rng_key: jax.Array


def _set(value: jnp.ndarray, plan: BlockPlan, j, new: jnp.ndarray) -> jnp.ndarray:
    if plan.block.plate is None:
        return value.reshape(-1).at[j].set(new).reshape(value.shape)
    return value.at[j].set(new)


def _selector(prog: Program, latent: dict) -> jnp.ndarray:
    return selector_values(
        prog.model, prog.model_args, prog.model_kwargs, latent, prog.mixture, prog.spec
    )


def _slot_rows(prog: Program, plan: BlockPlan, latent: dict, j, cands: dict) -> jnp.ndarray:
    """Joint slot-space index of each candidate of a slot block at slot j."""
    space = prog.space
    per_site = {}
    for name in space.sites:
        if name in cands:
            per_site[name] = space.site_index(name, cands[name])
        else:
            per_site[name] = jnp.broadcast_to(
                space.site_index(name, latent[name][j][None]), (plan_size(cands),)
            )
    return space.joint_index(per_site)


def plan_size(cands: dict) -> int:
    """Number of candidates of a block."""
    return next(iter(cands.values())).shape[0]


def slice_logits(prog: Program, plan: BlockPlan, latent: dict, j, table, beta, inv_t):
    """Unnormalised log conditional of slice ``j`` of a block over its candidates ``(C,)``."""
    cands = {k: jnp.asarray(v) for k, v in plan.candidates.items()}
    n_cand = plan_size(cands)
    prior_sites = [s for s in plan.direct if s not in plan.direct_lik]

    def one(c):
        lat = dict(latent)
        for name in plan.block.sites:
            lat[name] = _set(latent[name], plan, j, cands[name][c])
        lp, det = prog.log_probs(lat)
        score = sum((jnp.sum(lp[s]) for s in prior_sites), jnp.zeros(()))
        lik = sum((jnp.sum(lp[s]) for s in plan.direct_lik), jnp.zeros(()))
        if plan.role == "ancestor":
            sel = det[prog.mixture.selector] if prog.mixture.selector in det else lat[prog.mixture.selector]
            lik = lik + jnp.sum(mixture_terms(table, prog.space, lat, sel))
        return score, lik

    score, lik = jax.vmap(one)(jnp.arange(n_cand))
    if plan.role == "slots":
        members = (_selector(prog, latent) == j).astype(table.dtype)
        lik = lik + (table @ members)[_slot_rows(prog, plan, latent, j, cands)]
    elif plan.role == "selector":
        slot = prog.space.slot_index(latent)
        lik = lik + table[slot[cands[plan.block.sites[0]]], j]
    return (score + beta * lik) * inv_t


def block_step(prog: Program, plan: BlockPlan, latent: dict, table, key, beta, inv_t) -> dict:
    """Draw every slice of one block in turn from its exact conditional."""
    u = jax.random.uniform(key, (plan.n_slices,), minval=2.0**-24, maxval=1.0)
    cands = {k: jnp.asarray(v) for k, v in plan.candidates.items()}

    def visit(lat, x):
        j, uj = x
        pick = sample_logits(slice_logits(prog, plan, lat, j, table, beta, inv_t), uj)
        lat = dict(lat)
        for name in plan.block.sites:
            lat[name] = _set(lat[name], plan, j, cands[name][pick])
        return lat, None

    latent, _ = jax.lax.scan(visit, latent, (jnp.arange(plan.n_slices), u))
    return latent


def evaluate(prog: Program, latent: dict) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """``(log joint, log likelihood, occupied slots)`` at ``latent``."""
    lp, det = prog.log_probs(latent)
    lik = sum((jnp.sum(lp[s]) for s in prog.spec.likelihood), jnp.zeros(()))
    prior = sum((jnp.sum(lp[s]) for s in prog.spec.prior), jnp.zeros(()))
    occupied = jnp.zeros((), jnp.int32)
    if prog.mixture is not None:
        sel = det.get(prog.mixture.selector, latent.get(prog.mixture.selector))
        hit = jax.nn.one_hot(sel, prog.mixture.num_slots, dtype=jnp.int32).sum(0) > 0
        occupied = jnp.sum(hit).astype(jnp.int32)
    return prior + lik, lik, occupied
