"""The blocked Gibbs sampler as a NumPyro ``MCMCKernel``, runnable under ``numpyro.infer.MCMC``."""

from __future__ import annotations

import inspect
from functools import partial

import jax
import jax.numpy as jnp
from numpyro import handlers
from numpyro.infer.mcmc import MCMCKernel

from cbnirl.inference.gibbs import (
    Anneal,
    GibbsState,
    init_state,
    loglik_table,
    make_config,
    step,
    sweep_arrays,
)
from cbnirl.models.model import Hyper, ModelData

LATENT_SITES = ("z", "g", "c", "m")


class BlockedGibbs(MCMCKernel):
    """Blocked Gibbs for a model with the signature ``model(data: ModelData, hyper: Hyper)``.

    Parameters
    ----------
    model : callable
        The NumPyro model (e.g. :func:`cbnirl.models.model.cbnirl_model`); kept as ``.model`` so
        ArviZ and ``numpyro.infer.util`` can use it.
    anneal : Anneal, optional
        Annealing for MAP search. ``None`` (default) samples the exact posterior.

    Notes
    -----
    ``init`` draws the initial latent values from the model's prior (or takes ``init_params``).
    With ``chain_method="vectorized"`` NumPyro passes a batch of keys: the kernel then vmaps
    itself.
    """

    sample_field = "latent"

    def __init__(self, model, anneal: Anneal | None = None) -> None:
        self.model = model
        self.anneal = anneal
        self._cache = None

    @property
    def default_fields(self) -> tuple[str, ...]:
        return ("latent", "log_joint", "n_occupied")

    def _bind(self, model_args, model_kwargs) -> tuple[ModelData, Hyper]:
        bound = inspect.signature(self.model).bind(*model_args, **(model_kwargs or {}))
        bound.apply_defaults()
        data, hyper = bound.arguments["data"], bound.arguments["hyper"]
        return data, hyper

    def _setup(self, model_args, model_kwargs):
        data, hyper = self._bind(model_args, model_kwargs)
        cfg = make_config(data, hyper)
        loglik = loglik_table(data, hyper.alpha)
        table = jnp.asarray(data.table)
        self._cache = (cfg, loglik, table, sweep_arrays(loglik, table, cfg))
        return data, hyper

    def _prior_latent(self, key: jax.Array, data: ModelData, hyper: Hyper) -> dict:
        trace = handlers.trace(handlers.seed(self.model, key)).get_trace(data, hyper)
        return {k: trace[k]["value"] for k in LATENT_SITES if k in trace}

    def init(self, rng_key, num_warmup, init_params, model_args, model_kwargs) -> GibbsState:
        data, hyper = self._setup(model_args, model_kwargs)
        cfg, loglik, table, _ = self._cache
        keys = rng_key if jnp.ndim(rng_key) == 2 else rng_key[None]
        states = []
        for j, key in enumerate(keys):
            k_init, k_run = jax.random.split(key)
            if init_params is None:
                latent = self._prior_latent(k_init, data, hyper)
            else:
                latent = jax.tree.map(
                    lambda x, j=j: x[j] if jnp.ndim(rng_key) == 2 else x, init_params
                )
            states.append(init_state(latent, loglik, table, cfg, k_run))
        if jnp.ndim(rng_key) == 2:
            return jax.tree.map(lambda *xs: jnp.stack(xs), *states)
        return states[0]

    def sample(self, state: GibbsState, model_args, model_kwargs) -> GibbsState:
        cfg, _, _, arrays = self._cache
        fn = partial(step, arrays=arrays, cfg=cfg, anneal=self.anneal)
        if jnp.ndim(state.rng_key) == 2:
            return jax.vmap(fn)(state)
        return fn(state)

    def get_diagnostics_str(self, state: GibbsState) -> str:
        return f"{int(state.n_occupied)} partitions, log joint {float(state.log_joint):.1f}"
