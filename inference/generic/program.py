"""The generic kernel's static plan of one model at one set of arguments: sites, blocks, the
terms that score each block, and whether a declared slot mixture can be tabulated
(docs/architecture.md, "Generic blocked Gibbs")."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp

from cbnirl.inference.generic.blocks import (
    Block,
    BlockPlan,
    candidates,
    check_blocks,
    default_blocks,
)
from cbnirl.inference.generic.deps import dependencies
from cbnirl.inference.generic.mixture import SlotSpace, check_size, selector_values
from cbnirl.inference.generic.sites import Mixture, ModelSpec, site_log_probs
from cbnirl.models.errors import ModelInputError


@dataclass(frozen=True, eq=False)
class Program:
    """Everything about a model the sweep needs that does not change while it runs."""

    model: Callable
    model_args: tuple
    model_kwargs: dict
    spec: ModelSpec
    plans: tuple[BlockPlan, ...]
    mixture: Mixture | None  # a declared mixture the sweep tabulates (None: none usable)
    space: SlotSpace | None
    ancestors: frozenset  # latent sites the selector is computed from (itself if latent)
    num_obs: int  # length of the mixture's selector (0 without one)
    deps: dict  # site -> the latent sites its log-probability depends on

    def log_probs(self, latent: dict):
        """Every sample site's log-probability array and the deterministic values."""
        return site_log_probs(self.model, self.model_args, self.model_kwargs, latent)

    def split_merge_ready(self) -> str | None:
        """Why split-merge moves cannot run on this model (``None``: they can)."""
        mix = self.mixture
        if mix is None:
            return "the model declares no slot mixture its likelihood could be tabulated from"
        if mix.selector not in {s.name for s in self.spec.latent}:
            return f"the selector {mix.selector!r} is not a latent site"
        roles = {p.role for p in self.plans}
        slot_plans = [p for p in self.plans if p.role == "slots"]
        if "selector" not in roles or len(slot_plans) != 1:
            return "the blocks must draw the selector element by element and all slot sites jointly"
        if set(slot_plans[0].block.sites) != set(mix.slot_sites):
            return "one block must draw every slot site jointly"
        slots = set(mix.slot_sites)
        for name in mix.slot_sites:
            if not self.deps[name] <= slots:
                return f"the prior of slot site {name!r} depends on other sites"
        for name in self.partition_sites():
            if self.deps[name] & slots:
                return f"site {name!r} depends on both the selector and the slots"
        return None

    def partition_sites(self) -> tuple[str, ...]:
        """The sites that score the selector besides the mixture (its prior)."""
        plan = next(p for p in self.plans if p.role == "selector")
        own = () if plan.element is None else (plan.element,)
        return (*plan.direct, *plan.static, *own)


def _roles(block: Block, mixture: Mixture | None, ancestors: frozenset, latent: set) -> str:
    if mixture is None:
        return "none"
    sites = set(block.sites)
    if block.plate == mixture.plate and sites <= set(mixture.slot_sites):
        return "slots"
    if block.plate is None and sites == {mixture.selector} and mixture.selector in latent:
        return "selector"
    if sites <= ancestors:
        return "ancestor"
    return "none"


def build_program(
    model, model_args, model_kwargs, spec: ModelSpec, blocks, latent: dict, fns: dict
) -> Program:
    """Plan the blocks of ``model`` (``blocks=None``: :func:`default_blocks`); ``fns`` are the
    latent sites' distributions in a prototype trace."""
    blocks = default_blocks(spec) if blocks is None else tuple(blocks)
    check_blocks(spec, blocks)
    names = {s.name for s in spec.latent}

    def lps(lat):
        return site_log_probs(model, model_args, model_kwargs, lat)[0]

    deps = dependencies(lps, latent)
    mixture, ancestors, space, n_obs = spec.mixture, frozenset(), None, 0
    if mixture is not None:
        if mixture.selector in names:
            ancestors = frozenset({mixture.selector})
        else:
            det = dependencies(
                lambda lat: site_log_probs(model, model_args, model_kwargs, lat)[1], latent
            )
            if mixture.selector not in det:
                raise ModelInputError(
                    f"slot mixture: selector {mixture.selector!r} is neither a latent nor a "
                    "deterministic site"
                )
            ancestors = det[mixture.selector] & names
        if ancestors & set(mixture.slot_sites):
            raise ModelInputError("slot mixture: the selector may not depend on the slot sites")
        table_deps = frozenset().union(*(deps[s] for s in mixture.sites))
        # The table holds every latent it depends on fixed: if a sampled site other than the
        # slots and the selector's own enters it, it cannot be reused, and terms are direct.
        if (table_deps - set(mixture.slot_sites) - ancestors) & names:
            mixture, ancestors = None, frozenset()
        else:
            space = SlotSpace(spec, mixture)
            n_obs = int(jnp.size(selector_values(model, model_args, model_kwargs, latent, mixture)))
            check_size(space, n_obs)
    plans = []
    for block in blocks:
        n, cands = candidates(spec, block)
        role = _roles(block, mixture, ancestors, names)
        dependent = [t for t, d in deps.items() if d & set(block.sites)]
        if role != "none":
            dependent = [t for t in dependent if t not in mixture.sites]
        static = tuple(
            t for t in dependent if block.plate is not None and t in block.sites and deps[t] <= {t}
        )
        own = block.sites[0]
        element = None
        if block.plate is None and own in dependent and hasattr(fns[own], "element_log_probs"):
            element = own
        dependent = [t for t in dependent if t not in static and t != element]
        lik = tuple(t for t in dependent if t in spec.likelihood)
        plans.append(BlockPlan(block, n, cands, tuple(dependent), lik, role, static, element))
    if mixture is not None:
        sel_site = next((s for s in spec.latent if s.name == mixture.selector), None)
        if sel_site is not None and (sel_site.lower != 0 or sel_site.size != mixture.num_slots):
            raise ModelInputError(
                f"slot mixture: selector {mixture.selector!r} must take the values "
                f"0 .. {mixture.num_slots - 1} (the slots of plate {mixture.plate!r})"
            )
    return Program(
        model,
        tuple(model_args),
        dict(model_kwargs or {}),
        spec,
        tuple(plans),
        mixture,
        space,
        ancestors,
        n_obs,
        deps,
    )
