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

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.generic.blocks import BlockPlan
from cbnirl.inference.generic.mixture import mixture_terms, selector_values
from cbnirl.inference.generic.program import Program
from cbnirl.inference.generic.sites import trace_at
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
    return selector_values(prog.model, prog.model_args, prog.model_kwargs, latent, prog.mixture)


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


def site_fns(prog: Program, latent: dict) -> dict:
    """The distribution of every sample site at ``latent``."""
    trace = trace_at(prog.model, prog.model_args, prog.model_kwargs, latent)
    return {name: site["fn"] for name, site in trace.items() if site["type"] == "sample"}


def static_table(prog: Program, plan: BlockPlan, latent: dict) -> jnp.ndarray:
    """``(C, slices)``: the block's static sites' log-probability at each slice for each
    candidate (their distributions depend on no latent site, so this holds for the whole fit)."""
    if not plan.static:
        return jnp.zeros((0, 0), jnp.float32)
    fns = site_fns(prog, latent)

    def one(c):
        total = jnp.zeros((plan.n_slices,), jnp.float32)
        for name in plan.static:
            cand = jnp.asarray(plan.candidates[name])[c]
            value = jnp.broadcast_to(cand, latent[name].shape)
            total = total + fns[name].log_prob(value).reshape(plan.n_slices)
        return total

    return jax.vmap(one)(jnp.arange(plan_size(plan.candidates)))


def block_context(prog: Program, plan: BlockPlan, latent: dict, table) -> jnp.ndarray:
    """What a block's slices share, as the block does not change it: for a slot block, every
    slot's summed mixture terms under every slot value ``(V, K)`` (the members stay put); for
    the selector's block, each slot's row of the table ``(K,)`` (the slots' values stay put)."""
    if plan.role == "slots":
        members = jax.nn.one_hot(_selector(prog, latent), prog.mixture.num_slots, dtype=table.dtype)
        return table @ members
    if plan.role == "selector":
        return prog.space.slot_index(latent)
    return jnp.zeros((0, 0), jnp.float32)


# Above this many candidates a draw goes in two stages (a group, then a candidate in it).
_ONE_STAGE = 128


def draw(logits: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Exact categorical draw from unnormalised log-probabilities with one uniform: inverse CDF,
    in two stages over groups of about sqrt(C) candidates when there are many (one cumulative
    sum over C values costs far more than two over sqrt(C))."""
    n = logits.shape[-1]
    if n <= _ONE_STAGE:
        return sample_logits(logits, u)
    width = int(math.ceil(math.sqrt(n)))
    groups = -(-n // width)
    padded = jnp.concatenate([logits, jnp.full(groups * width - n, -jnp.inf, logits.dtype)])
    w = jnp.exp(padded - jnp.max(logits)).reshape(groups, width)
    totals = w.sum(axis=1)
    cum = jnp.cumsum(totals)
    target = u * cum[-1]
    # rounding can carry a draw past the last candidate of positive weight: clamp to it
    last_group = jnp.max(jnp.where(totals > 0, jnp.arange(groups), 0))
    group = jnp.minimum(jnp.sum(cum < target), last_group)
    inner = jnp.cumsum(w[group])
    rest = target - (cum[group] - totals[group])
    last = jnp.max(jnp.where(w[group] > 0, jnp.arange(width), 0))
    pick = jnp.minimum(jnp.sum(inner < rest), last)
    return (group * width + pick).astype(jnp.int32)


def slice_logits(
    prog: Program, plan: BlockPlan, latent: dict, j, table, static, shared, beta, inv_t
):
    """Unnormalised log conditional of slice ``j`` of a block over its candidates ``(C,)``."""
    cands = {k: jnp.asarray(v) for k, v in plan.candidates.items()}
    n_cand = plan_size(cands)
    prior_sites = [s for s in plan.direct if s not in plan.direct_lik]
    score = jnp.zeros((n_cand,), jnp.float32)
    lik = jnp.zeros((n_cand,), jnp.float32)
    if plan.direct or plan.role == "ancestor":

        def one(c):
            lat = dict(latent)
            for name in plan.block.sites:
                lat[name] = _set(latent[name], plan, j, cands[name][c])
            lp, det = prog.log_probs(lat)
            prior = sum((jnp.sum(lp[s]) for s in prior_sites), jnp.zeros(()))
            like = sum((jnp.sum(lp[s]) for s in plan.direct_lik), jnp.zeros(()))
            if plan.role == "ancestor":
                sel = det.get(prog.mixture.selector, lat.get(prog.mixture.selector))
                like = like + jnp.sum(mixture_terms(table, prog.space, lat, sel))
            return prior, like

        prior, like = jax.vmap(one)(jnp.arange(n_cand))
        score, lik = score + prior, lik + like
    if plan.static:
        score = score + static[:, j]
    if plan.element is not None:
        fn = site_fns(prog, latent)[plan.element]
        score = score + fn.element_log_probs(latent[plan.element].reshape(-1), j)
    if plan.role == "slots":
        lik = lik + shared[_slot_rows(prog, plan, latent, j, cands), j]
    elif plan.role == "selector":
        lik = lik + table[shared[cands[plan.block.sites[0]]], j]
    return (score + beta * lik) * inv_t


def block_step(prog: Program, plan: BlockPlan, latent: dict, table, static, key, beta, inv_t):
    """Draw every slice of one block in turn from its exact conditional."""
    u = jax.random.uniform(key, (plan.n_slices,), minval=2.0**-24, maxval=1.0)
    cands = {k: jnp.asarray(v) for k, v in plan.candidates.items()}
    shared = block_context(prog, plan, latent, table)

    def visit(lat, x):
        j, uj = x
        logits = slice_logits(prog, plan, lat, j, table, static, shared, beta, inv_t)
        pick = draw(logits, uj)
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
