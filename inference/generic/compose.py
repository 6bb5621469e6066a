"""The generic kernel beside NUTS: discrete sites by blocked Gibbs, continuous ones by NumPyro's
own NUTS, one after the other in every sweep (``numpyro.infer.Gibbs``, the composition
``HMCGibbs`` is a case of)."""

from __future__ import annotations

from collections.abc import Callable

from numpyro.infer import NUTS, Gibbs

from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.generic.sites import abstract_trace


def continuous_sites(model: Callable, model_args, model_kwargs=None) -> tuple[str, ...]:
    """The model's latent sample sites that are not discrete."""
    trace = abstract_trace(model, model_args, dict(model_kwargs or {}))
    return tuple(
        name
        for name, site in trace.items()
        if site["type"] == "sample"
        and not site["is_observed"]
        and not site["fn"].support.is_discrete
    )


def discrete_sites(trace: dict) -> tuple[str, ...]:
    """The latent sample sites with a discrete support (``numpyro.infer.gibbs``'s own selector
    asks for ``enumerate_support``, which a partition prior does not offer)."""
    return tuple(
        name
        for name, site in trace.items()
        if site["type"] == "sample" and not site["is_observed"] and site["fn"].support.is_discrete
    )


def with_nuts(discrete: GenericGibbs, **nuts_options) -> Gibbs:
    """A sweep of ``discrete`` over the discrete sites, then a NUTS step over every other
    latent site. Run it with ``chain_method="sequential"``: the composite takes one key."""
    nuts_options.setdefault("find_heuristic_step_size", False)
    return Gibbs([(discrete, discrete_sites), (NUTS(discrete.model, **nuts_options), None)])
