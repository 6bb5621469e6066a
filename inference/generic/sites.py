"""What the generic kernel reads from a model: its latent discrete sites with their supports
element by element, its likelihood sites, its declared mixtures, and every site's log-probability
array at given latent values (docs/architecture.md, "Generic blocked Gibbs")."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers
from numpyro.distributions import constraints
from numpyro.infer.gibbs import GIBBS_SITES_KWARG

from cbnirl.models.annotations import SLOT_MIXTURE
from cbnirl.models.errors import ModelInputError


class SiteSpec(NamedTuple):
    """A latent discrete site: its value's shape, plates and per-element support."""

    name: str
    shape: tuple[int, ...]
    event_ndim: int
    plates: tuple[tuple[str, int], ...]  # (plate name, axis of the value array)
    lower: int  # every scalar element takes a value in lower .. lower + size - 1
    size: int
    dtype: str


class Mixture(NamedTuple):
    """Likelihood sites declared mixtures over one plate's slots, with one selector."""

    sites: tuple[str, ...]
    selector: str
    plate: str
    slot_sites: tuple[str, ...]  # the latent sites of that plate, in trace order
    num_slots: int


class ModelSpec(NamedTuple):
    """The static facts of one model at one set of arguments."""

    latent: tuple[SiteSpec, ...]
    likelihood: tuple[str, ...]  # observed sites: what tempering raises to a power
    prior: tuple[str, ...]  # latent sample sites (discrete and conditioned continuous)
    deterministic: tuple[str, ...]
    mixture: Mixture | None

    def site(self, name: str) -> SiteSpec:
        """The latent site called ``name``."""
        return next(s for s in self.latent if s.name == name)


class TracedSupport(Exception):
    """A support whose bounds the model computes: readable only from a concrete trace."""


def _element_support(name: str, support) -> tuple[int, int]:
    """``(lower, size)`` of one scalar element of a site with this support constraint."""
    base = support
    while isinstance(base, constraints._IndependentConstraint):
        base = base.base_constraint
    if isinstance(base, constraints._Boolean):
        return 0, 2
    if isinstance(base, constraints._IntegerInterval):
        if any(isinstance(b, jax.core.Tracer) for b in (base.lower_bound, base.upper_bound)):
            raise TracedSupport(name)
        lo, hi = np.asarray(base.lower_bound), np.asarray(base.upper_bound)
        if lo.size != 1 and np.ptp(lo) or hi.size != 1 and np.ptp(hi):
            raise ModelInputError(
                f"site {name!r}: the generic kernel needs one support for all its elements"
            )
        lo, hi = int(lo.ravel()[0]), int(hi.ravel()[0])
        return lo, hi - lo + 1
    raise ModelInputError(
        f"site {name!r}: the generic kernel samples discrete sites with a finite support "
        f"(integer interval or boolean), this one has {support}"
    )


def _plates(site: dict, value_ndim: int, event_ndim: int) -> tuple[tuple[str, int], ...]:
    return tuple(
        (f.name, value_ndim - event_ndim + f.dim) for f in site.get("cond_indep_stack", ())
    )


def prototype(model: Callable, model_args, model_kwargs, key=None) -> dict:
    """One trace of the model with its latent sites drawn from the prior."""
    key = jax.random.PRNGKey(0) if key is None else key
    return handlers.trace(handlers.seed(model, key)).get_trace(*model_args, **model_kwargs)


def abstract_trace(model: Callable, model_args, model_kwargs) -> dict:
    """The model's trace with abstract values: its sites, shapes, distributions' types and
    supports, without running it (read only these: the values are tracers)."""
    box = {}

    def run(key):
        box["trace"] = prototype(model, model_args, model_kwargs, key)
        return {
            k: v["value"]
            for k, v in box["trace"].items()
            if v["type"] in ("sample", "deterministic")
        }

    jax.eval_shape(run, jax.random.PRNGKey(0))
    return box["trace"]


def read_model(model: Callable, model_args, model_kwargs, key) -> tuple[dict, ModelSpec]:
    """A trace of the model and its :class:`ModelSpec`: from abstract values where they say
    enough, else from one prior draw (a support whose bounds the model computes)."""
    try:
        trace = abstract_trace(model, model_args, model_kwargs)
        return trace, model_spec(trace, model_kwargs)
    except TracedSupport:
        trace = prototype(model, model_args, model_kwargs, key)
        return trace, model_spec(trace, model_kwargs)


def model_spec(trace: dict, model_kwargs: dict) -> ModelSpec:
    """Read a :class:`ModelSpec` off a prototype trace.

    Raises
    ------
    ModelInputError
        A latent site that is neither discrete with a finite support nor conditioned by an
        enclosing kernel, or an inconsistent mixture declaration.
    """
    given = set((model_kwargs or {}).get(GIBBS_SITES_KWARG, {}))
    latent, likelihood, prior, det = [], [], [], []
    for name, site in trace.items():
        if site["type"] == "deterministic":
            det.append(name)
        if site["type"] != "sample":
            continue
        if site["is_observed"] and name not in given:
            likelihood.append(name)
            continue
        prior.append(name)
        if name in given:
            continue
        fn = site["fn"]
        if not fn.support.is_discrete:
            raise ModelInputError(
                f"site {name!r} is continuous: sample it with NUTS in a numpyro.infer.Gibbs "
                "composite (cbnirl.inference.generic.compose)"
            )
        shape, dtype = tuple(jnp.shape(site["value"])), str(jnp.result_type(site["value"]))
        lo, size = _element_support(name, fn.support)
        ev = len(fn.event_shape)
        latent.append(SiteSpec(name, shape, ev, _plates(site, len(shape), ev), lo, size, dtype))
    return ModelSpec(
        tuple(latent), tuple(likelihood), tuple(prior), tuple(det), _mixture(trace, latent)
    )


def _mixture(trace: dict, latent: list[SiteSpec]) -> Mixture | None:
    declared = {
        name: site["infer"][SLOT_MIXTURE]
        for name, site in trace.items()
        if site["type"] == "sample" and SLOT_MIXTURE in (site.get("infer") or {})
    }
    if not declared:
        return None
    keys = {(d["selector"], d["plate"]) for d in declared.values()}
    if len(keys) != 1:
        raise ModelInputError(f"slot mixtures: one selector and plate for all sites, got {keys}")
    selector, plate = keys.pop()
    if selector not in trace:
        raise ModelInputError(f"slot mixture: selector site {selector!r} is not in the model")
    slot_sites = tuple(s.name for s in latent if plate in dict(s.plates))
    if not slot_sites:
        raise ModelInputError(f"slot mixture: plate {plate!r} has no latent discrete sites")
    sizes = {s.shape[dict(s.plates)[plate]] for s in latent if s.name in slot_sites}
    for s in latent:
        if s.name in slot_sites and (len(s.plates) != 1 or dict(s.plates)[plate] != 0):
            raise ModelInputError(
                f"slot mixture: site {s.name!r} must lie in plate {plate!r} alone, "
                "as its first axis"
            )
    return Mixture(tuple(declared), selector, plate, slot_sites, sizes.pop())


def trace_at(model: Callable, model_args, model_kwargs, values: dict) -> dict:
    """The model's trace with its latent sites set to ``values``."""
    seeded = handlers.seed(handlers.substitute(model, data=values), jax.random.PRNGKey(0))
    return handlers.trace(seeded).get_trace(*model_args, **(model_kwargs or {}))


def site_log_probs(model: Callable, model_args, model_kwargs, values: dict):
    """Every sample site's log-probability array, and the deterministic sites' values, with the
    latent sites set to ``values``.

    Each array keeps the site's batch shape (its plates), so a caller can sum only the terms it
    needs; the ones it leaves out are never computed once jitted.
    """
    trace = trace_at(model, model_args, model_kwargs, values)
    log_probs, det = {}, {}
    for name, site in trace.items():
        if site["type"] == "deterministic":
            det[name] = site["value"]
        if site["type"] != "sample":
            continue
        fn, value = site["fn"], site["value"]
        if site.get("intermediates"):
            lp = fn.log_prob(value, site["intermediates"])
        else:
            lp = fn.log_prob(value)
        if site.get("scale") is not None:
            lp = site["scale"] * lp
        log_probs[name] = lp
    return log_probs, det
