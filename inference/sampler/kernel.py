"""The blocked Gibbs sampler as a NumPyro ``MCMCKernel``, runnable under ``numpyro.infer.MCMC``."""

from __future__ import annotations

import inspect
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers
from numpyro.infer.mcmc import MCMCKernel

from cbnirl.inference.sampler.gibbs import (
    Anneal,
    GibbsState,
    init_state,
    make_config,
    sampler_tables,
    step,
)
from cbnirl.inference.sampler.tempering import check_betas, tempered_state, tempered_step
from cbnirl.models.model import Hyper, ModelData

LATENT_SITES = ("z", "g", "c", "m")


def _prior_latent(model, key: jax.Array, data: ModelData, hyper: Hyper) -> dict:
    trace = handlers.trace(handlers.seed(model, key)).get_trace(data, hyper)
    return {k: trace[k]["value"] for k in LATENT_SITES if k in trace}


# Jitted at module level, so repeated fits of one problem size reuse the compiled draw, and called
# once per chain: run eagerly, the model's prior draw would retrace its scan for every chain, and
# vmapped over the chains it compiles more slowly than for one chain.
@partial(jax.jit, static_argnames=("model", "hyper", "cfg"))
def _prior_state(key, data: ModelData, loglik, model, hyper: Hyper, cfg) -> GibbsState:
    k_init, k_run = jax.random.split(key)
    latent = _prior_latent(model, k_init, data, hyper)
    return init_state(latent, loglik, data.table, cfg, k_run)


@partial(jax.jit, static_argnames=("cfg",))
def _given_state(key, latent: dict, loglik, table, cfg) -> GibbsState:
    return init_state(latent, loglik, table, cfg, jax.random.split(key)[1])


def _stack(states):
    """States stacked on a new leading axis, on the host (one compile, whatever the leaves)."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack(xs)), *states)


def check_options(anneal, betas, split_merge, split_merge_replicas) -> None:
    """Raise ``ValueError`` naming the first bad setting a blocked Gibbs kernel is given (the
    fast and the generic kernel take the same)."""
    if anneal is not None and betas is not None:
        raise ValueError("annealing (MAP search) and tempering do not combine")
    if not (isinstance(split_merge, int) and split_merge >= 0):
        raise ValueError(f"split_merge: expected moves per sweep >= 0, got {split_merge!r}")
    n = split_merge_replicas
    if n is not None and not (isinstance(n, int) and n >= 1):
        raise ValueError(f"split_merge_replicas: expected at least 1, got {n!r}")


class BlockedGibbs(MCMCKernel):
    """Blocked Gibbs for a model with the signature ``model(data: ModelData, hyper: Hyper)``.

    Parameters
    ----------
    model : callable
        The NumPyro model (e.g. :func:`cbnirl.models.model.cbnirl_model`); kept as ``.model`` so
        ArviZ and ``numpyro.infer.util`` can use it.
    anneal : Anneal, optional
        Annealing for MAP search. ``None`` (default) samples the exact posterior.
    betas : tuple of float, optional
        Parallel tempering (:mod:`cbnirl.inference.sampler.tempering`): likelihood powers of the
        replicas of every chain, the first 1 (the posterior, the only one recorded). Exact;
        costs one sweep per replica.
    split_merge : int
        Split-merge moves on the partition per sweep (:mod:`cbnirl.inference.sampler.split_merge`;
        0: none). Exact; each costs about what a sweep's Block 1 does.
    split_merge_replicas : int, optional
        With tempering, the moves run on this many of the coldest replicas (default: all;
        see :func:`~cbnirl.inference.sampler.tempering.tempered_step`).

    Notes
    -----
    ``init`` draws the initial latent values from the model's prior (or takes ``init_params``).
    With ``chain_method="vectorized"`` NumPyro passes a batch of keys: the kernel then vmaps
    itself.
    """

    sample_field = "latent"

    def __init__(
        self,
        model,
        anneal: Anneal | None = None,
        betas=None,
        split_merge: int = 0,
        split_merge_replicas: int | None = None,
    ) -> None:
        check_options(anneal, betas, split_merge, split_merge_replicas)
        self.split_merge = split_merge
        self.split_merge_replicas = split_merge_replicas
        self.model = model
        self.anneal = anneal
        self.betas = None if betas is None else check_betas(betas)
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
        loglik, arrays = sampler_tables(data, hyper.alpha, cfg)
        self._cache = (cfg, loglik, arrays.table, arrays)
        return data, hyper

    def init(self, rng_key, num_warmup, init_params, model_args, model_kwargs) -> GibbsState:
        data, hyper = self._setup(model_args, model_kwargs)
        cfg, loglik, table, _ = self._cache
        batched = jnp.ndim(rng_key) == 2
        keys = rng_key if batched else rng_key[None]
        states = []
        for j, key in enumerate(keys):
            if init_params is None:
                state = self._from_prior(key, data, loglik, hyper, cfg)
            else:
                latent = jax.tree.map(lambda x, j=j: x[j] if batched else x, init_params)
                state = self._from_given(key, latent, loglik, table, cfg)
            states.append(state)
        if batched:  # stacked on the host: jnp.stack would compile once per leaf shape
            return _stack(states)
        return states[0]

    def _from_prior(self, key, data, loglik, hyper, cfg):
        if self.betas is None:
            return _prior_state(key, data, loglik, self.model, hyper, cfg)
        keys = jax.random.split(key, len(self.betas) + 1)
        reps = [_prior_state(k, data, loglik, self.model, hyper, cfg) for k in keys[1:]]
        return tempered_state(_stack(reps), keys[0])

    def _from_given(self, key, latent, loglik, table, cfg):
        if self.betas is None:
            return _given_state(key, latent, loglik, table, cfg)
        keys = jax.random.split(key, len(self.betas) + 1)
        reps = [_given_state(k, latent, loglik, table, cfg) for k in keys[1:]]
        return tempered_state(_stack(reps), keys[0])

    def sample(self, state: GibbsState, model_args, model_kwargs) -> GibbsState:
        cfg, _, _, arrays = self._cache
        if self.betas is None:
            fn = partial(
                step, arrays=arrays, cfg=cfg, anneal=self.anneal, split_merge=self.split_merge
            )
        else:
            betas = jnp.asarray(self.betas, jnp.float32)
            fn = partial(
                tempered_step,
                arrays=arrays,
                cfg=cfg,
                betas=betas,
                split_merge=self.split_merge,
                split_merge_replicas=self.split_merge_replicas,
            )
        if jnp.ndim(state.rng_key) == 2:
            return jax.vmap(fn)(state)
        return fn(state)

    def get_diagnostics_str(self, state: GibbsState) -> str:
        return f"{int(state.n_occupied)} partitions, log joint {float(state.log_joint):.1f}"
