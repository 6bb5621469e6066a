"""Structure a model declares about itself, for samplers that read it
(docs/architecture.md, "Generic blocked Gibbs").

A likelihood site annotated with :func:`slot_mixture` says: element i of its log-probability
depends on the sites of plate ``plate`` (the slots' parameters) only through their values at slot
``selector[i]``, the same function for every slot, and on the selector (and whatever it is
computed from) only through that choice. The generic kernel then tabulates the site once per
value of a slot's parameters instead of re-evaluating it for every candidate, and checks the
declaration against the model when it starts.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

SLOT_MIXTURE = "slot_mixture"


def slot_mixture(selector: str, plate: str) -> dict:
    """The ``infer`` entry that declares a site a mixture over the slots of ``plate``."""
    return {SLOT_MIXTURE: {"selector": selector, "plate": plate}}


def mixture_factor(name: str, log_factor: jnp.ndarray, selector: str, plate: str) -> None:
    """``numpyro.factor`` with the :func:`slot_mixture` declaration (one term per element)."""
    unit = dist.Unit(log_factor)
    numpyro.sample(
        name,
        unit,
        obs=unit.sample(None),
        infer={"is_auxiliary": True, **slot_mixture(selector, plate)},
    )
