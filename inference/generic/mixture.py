"""The table of a declared slot mixture (:mod:`cbnirl.models.annotations`): every likelihood
term of every observation for every value of one slot's parameters.

With the declaration, observation i's terms are ``T[v, i]`` where v is the joint value of the
slot sites at slot ``selector[i]``. The table is one model evaluation per value v, with every
slot set to v; the sweep then reads each candidate's terms from it instead of re-evaluating the
likelihood. :func:`check_table` tests the declaration against the model itself.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from cbnirl.inference.generic.blocks import element_values
from cbnirl.inference.generic.sites import Mixture, ModelSpec, site_log_probs
from cbnirl.models.errors import ModelInputError

# Values of v evaluated at once while building the table (bounds its memory).
_TABLE_BATCH = 128
# Largest table held, in entries (float32): about 400 MB.
MAX_TABLE_ENTRIES = 100_000_000


class SlotSpace:
    """The joint values of one slot's parameters: the product of the slot sites' values."""

    def __init__(self, spec: ModelSpec, mixture: Mixture):
        self.sites = mixture.slot_sites
        self.values = {}
        sizes = []
        for name in self.sites:
            site = spec.site(name)
            vals = element_values(site, tuple(site.shape[1:]))
            self.values[name] = vals
            sizes.append(len(vals))
        self.sizes = tuple(sizes)
        self.size = math.prod(sizes)
        grid = np.indices(sizes).reshape(len(sizes), -1)
        self.joint = {n: self.values[n][idx] for n, idx in zip(self.sites, grid, strict=True)}
        self._spec = spec

    def site_index(self, name: str, value: jnp.ndarray) -> jnp.ndarray:
        """Index among the site's slice values of ``value (..., *slice shape)``."""
        site = self._spec.site(name)
        elem_ndim = len(site.shape) - 1
        flat = (jnp.asarray(value, jnp.int32) - site.lower).reshape(
            value.shape[: value.ndim - elem_ndim] + (-1,)
        )
        n = flat.shape[-1]
        weights = jnp.asarray([site.size ** (n - 1 - k) for k in range(n)], jnp.int32)
        return jnp.sum(flat * weights, axis=-1)

    def joint_index(self, per_site: dict) -> jnp.ndarray:
        """Joint index from each slot site's index (same shapes)."""
        out = 0
        for name, size in zip(self.sites, self.sizes, strict=True):
            out = out * size + per_site[name]
        return out

    def slot_index(self, latent: dict) -> jnp.ndarray:
        """Joint index of every slot's current parameters, ``(K,)``."""
        return self.joint_index({n: self.site_index(n, latent[n]) for n in self.sites})


def build_table(model, model_args, model_kwargs, latent: dict, mixture: Mixture, space: SlotSpace):
    """``T (V, N)``: the mixture sites' summed terms of every observation, every slot at value v."""
    k = mixture.num_slots
    joint = {n: jnp.asarray(v) for n, v in space.joint.items()}

    def row(v):
        values = dict(latent)
        for name in space.sites:
            values[name] = jnp.broadcast_to(joint[name][v], (k, *joint[name].shape[1:]))
        lp, _ = site_log_probs(model, model_args, model_kwargs, values)
        return sum(jnp.reshape(lp[s], (-1,)) for s in mixture.sites).astype(jnp.float32)

    return jax.lax.map(row, jnp.arange(space.size), batch_size=_TABLE_BATCH)


def selector_values(model, model_args, model_kwargs, latent: dict, mixture: Mixture):
    """The selector's value at ``latent`` (a latent site, or a deterministic one the model
    computes)."""
    if mixture.selector in latent:
        return latent[mixture.selector]
    _, det = site_log_probs(model, model_args, model_kwargs, latent)
    return det[mixture.selector]


def mixture_terms(table, space: SlotSpace, latent: dict, selector: jnp.ndarray) -> jnp.ndarray:
    """The mixture sites' terms of every observation at ``latent``, read from the table."""
    slot = space.slot_index(latent)
    return table[slot[selector], jnp.arange(selector.shape[0])]


def check_table(model, model_args, model_kwargs, latents, mixture: Mixture, space, table):
    """Raise :class:`ModelInputError` unless ``table`` reproduces the model's own terms at each
    of ``latents`` (e.g. prior draws): the declaration is what makes the table exact."""

    @jax.jit
    def both(latent):
        lp, _ = site_log_probs(model, model_args, model_kwargs, latent)
        direct = sum(jnp.reshape(lp[s], (-1,)) for s in mixture.sites)
        sel = selector_values(model, model_args, model_kwargs, latent, mixture)
        return direct, mixture_terms(table, space, latent, jnp.asarray(sel))

    for latent in latents:
        direct, read = (np.asarray(x) for x in both(latent))
        scale = np.maximum(1.0, np.abs(direct))
        bad = (np.abs(read - direct) > 1e-4 * scale) & (np.isfinite(direct) | np.isfinite(read))
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ModelInputError(
                f"slot mixture: sites {list(mixture.sites)} are declared to depend on plate "
                f"{mixture.plate!r} only through slot {mixture.selector}[i], but at a prior draw "
                f"observation {i} has {direct[i]:.6g} from the model and {read[i]:.6g} from the "
                "table; fix the declaration (cbnirl.models.annotations.slot_mixture)"
            )


def check_size(space: SlotSpace, n_obs: int) -> None:
    """Refuse a table too large to hold."""
    if space.size * n_obs > MAX_TABLE_ENTRIES:
        raise ModelInputError(
            f"slot mixture: {space.size} slot values x {n_obs} observations is too large a "
            f"table (at most {MAX_TABLE_ENTRIES} entries)"
        )
