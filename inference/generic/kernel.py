"""The generic blocked Gibbs kernel as a NumPyro ``MCMCKernel``: conditionals read from any model
whose latent sites are discrete with a finite support (docs/architecture.md, "Generic blocked
Gibbs")."""

from __future__ import annotations

import copy
import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer.mcmc import MCMCKernel

from cbnirl.inference.generic import split_merge as sm
from cbnirl.inference.generic.mixture import build_table, check_table
from cbnirl.inference.generic.program import Program, build_program
from cbnirl.inference.generic.sites import prototype, read_model, site_log_probs
from cbnirl.inference.generic.step import GenericKernelState, Moves, step
from cbnirl.inference.generic.sweep import GenericState, evaluate, static_table
from cbnirl.inference.sampler.kernel import check_options
from cbnirl.inference.sampler.state import Anneal
from cbnirl.inference.sampler.tempering import check_betas
from cbnirl.models.errors import ModelInputError


def _statics(prog: Program, latent: dict) -> tuple:
    return tuple(static_table(prog, plan, latent) for plan in prog.plans)


class GenericGibbs(MCMCKernel):
    """Blocked Gibbs for any NumPyro model whose latent sites are discrete with finite support.

    Every conditional is computed from the model: a block's candidate values are substituted
    into it (vmapped) and scored by the terms that depend on the block and no others
    (:mod:`cbnirl.inference.generic.sweep`). Recomputed for every candidate: the
    log-probability arrays of the sites whose value or distribution depends on the block's
    sites, found from the model's jaxpr. Read instead of recomputed, each exactly: the element
    at the slice of a plate site whose distribution depends on no latent site (tabulated once
    per fit), a site's ``element_log_probs`` where its distribution offers it (the
    ``TruncatedPartition``), and the likelihood sites declared a slot mixture
    (:mod:`cbnirl.models.annotations`), tabulated once per fit and checked against the model at
    the start. Every other site of the model is not computed.

    Parameters
    ----------
    model : callable
        The NumPyro model.
    blocks : sequence of Block, optional
        The blocks, in sweep order (default:
        :func:`~cbnirl.inference.generic.blocks.default_blocks`).
    anneal : Anneal, optional
        Annealing for MAP search (the draws are then NOT posterior samples).
    betas : tuple of float, optional
        Parallel tempering: likelihood powers of every chain's replicas, the first 1. The
        likelihood is the model's observed sites.
    split_merge : int
        Split-merge moves per sweep (:mod:`cbnirl.inference.generic.split_merge`); they need a
        declared slot mixture with exchangeable slots.
    split_merge_replicas : int, optional
        With tempering, the moves run on this many of the coldest replicas (default: all).

    Notes
    -----
    Runs under ``numpyro.infer.MCMC`` (vectorized chains vmap the kernel) and as the discrete
    block of a ``numpyro.infer.Gibbs`` composite whose other block samples continuous sites
    with NUTS (:func:`cbnirl.inference.generic.compose.with_nuts`).
    """

    sample_field = "latent"

    def __init__(
        self,
        model,
        blocks=None,
        anneal: Anneal | None = None,
        betas=None,
        split_merge: int = 0,
        split_merge_replicas: int | None = None,
    ) -> None:
        check_options(anneal, betas, split_merge, split_merge_replicas)
        self.model = model
        self.blocks = None if blocks is None else tuple(blocks)
        self.anneal = anneal
        self.betas = (1.0,) if betas is None else check_betas(betas)
        self.split_merge = split_merge
        self.split_merge_replicas = split_merge_replicas
        self._prog: Program | None = None

    @property
    def default_fields(self) -> tuple[str, ...]:
        return ("latent", "log_joint", "n_occupied")

    @property
    def program(self) -> Program | None:
        """The plan of the model being sampled (after ``init``)."""
        return self._prog

    def _moves(self) -> Moves:
        n = len(self.betas) if self.split_merge_replicas is None else self.split_merge_replicas
        return Moves(self.betas, self.anneal, self.split_merge, n if self.split_merge else 0)

    def init(self, rng_key, num_warmup, init_params, model_args, model_kwargs):
        kwargs = dict(model_kwargs or {})
        batched = jnp.ndim(rng_key) == 2
        keys = rng_key if batched else rng_key[None]
        trace, spec = read_model(self.model, model_args, kwargs, keys[0])
        if not spec.latent:
            raise ModelInputError("model: it has no latent discrete sites to sample")
        example = {s.name: jnp.zeros(s.shape, s.dtype) for s in spec.latent}
        fns = {s.name: trace[s.name]["fn"] for s in spec.latent}
        self._prog = prog = build_program(
            self.model, model_args, kwargs, spec, self.blocks, example, fns
        )
        if self.split_merge:
            reason = prog.split_merge_ready()
            if reason is not None:
                raise ModelInputError(f"split-merge: {reason}")
        n_rep = len(self.betas)
        draw = jax.jit(self._prior_latent)  # compiled once, run per chain and replica
        starts = []
        for c, key in enumerate(keys):
            rep_keys = jax.random.split(key, n_rep + 1)
            if init_params is None:
                reps = [draw(k) for k in rep_keys[1:]]
            else:
                given = {
                    k: jnp.asarray(v)[c] if batched else jnp.asarray(v)
                    for k, v in init_params.items()
                }
                reps = [self._given_latent(given)] * n_rep
            starts.append((reps, rep_keys))
        first = starts[0][0][0]
        table = self._table_fn(prog)(first)
        if prog.mixture is not None:  # the table depends on no latent site: one serves all
            latents = [r for reps, _ in starts[:3] for r in reps[:1]]
            check_table(self.model, model_args, kwargs, latents, prog.mixture, prog.space, table)
        statics = jax.jit(partial(_statics, prog))(first)
        slot_prior = jnp.zeros((0,), jnp.float32)
        if self.split_merge:
            sm.check_exchangeable(prog, [r for reps, _ in starts[:2] for r in reps[:1]])
            slot_prior = jax.jit(partial(sm.slot_log_prior, prog))(first)
        ev = jax.jit(partial(evaluate, prog))
        states = [self._state(ev, reps, rk, (table, statics, slot_prior)) for reps, rk in starts]
        if batched:
            return jax.tree.map(lambda *xs: jnp.asarray(np.stack(xs)), *states)
        return states[0]

    def _prior_latent(self, key) -> dict:
        trace = prototype(self.model, self._prog.model_args, self._prog.model_kwargs, key)
        return {s.name: jnp.asarray(trace[s.name]["value"]) for s in self._prog.spec.latent}

    def _given_latent(self, given: dict) -> dict:
        missing = [s.name for s in self._prog.spec.latent if s.name not in given]
        if missing:
            raise ModelInputError(f"init_params: missing latent sites {missing}")
        return {s.name: jnp.asarray(given[s.name], s.dtype) for s in self._prog.spec.latent}

    @staticmethod
    def _table_fn(prog: Program):
        if prog.mixture is None:
            return lambda latent: jnp.zeros((0, 0), jnp.float32)
        return jax.jit(
            lambda latent: build_table(
                prog.model, prog.model_args, prog.model_kwargs, latent, prog.mixture, prog.space
            )
        )

    def _state(self, ev, reps, rep_keys, tables) -> GenericKernelState:
        table, statics, slot_prior = tables
        states = []
        for latent, key in zip(reps, rep_keys[1:], strict=True):
            lj, lik, occ = ev(latent)
            states.append(GenericState(latent, lj, lik, occ, jnp.zeros((), jnp.int32), key))
        stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *states)
        return GenericKernelState(
            latent=states[0].latent,
            log_joint=states[0].log_joint,
            n_occupied=states[0].n_occupied,
            replicas=stacked,
            swaps=jnp.zeros(len(self.betas) - 1, jnp.int32),
            table=table,
            statics=statics,
            slot_prior=slot_prior,
            rng_key=rep_keys[0],
        )

    def _bound(self, model_args, model_kwargs) -> Program:
        return dataclasses.replace(
            self._prog, model_args=tuple(model_args), model_kwargs=dict(model_kwargs or {})
        )

    def sample(self, state: GenericKernelState, model_args, model_kwargs) -> GenericKernelState:
        prog = self._bound(model_args, model_kwargs)
        fn = partial(step, prog, moves=self._moves())
        if jnp.ndim(state.rng_key) == 2:
            return jax.vmap(fn)(state)
        return fn(state)

    def refresh(self, state: GenericKernelState, model_args, model_kwargs) -> GenericKernelState:
        """Rebuild the mixture table and the replicas' densities under new conditioning values
        (a ``numpyro.infer.Gibbs`` composite calls this when its other blocks move)."""
        prog = self._bound(model_args, model_kwargs)

        def one(s: GenericKernelState) -> GenericKernelState:
            table = s.table
            if prog.mixture is not None:
                table = build_table(
                    prog.model,
                    prog.model_args,
                    prog.model_kwargs,
                    s.latent,
                    prog.mixture,
                    prog.space,
                )
            lj, lik, occ = jax.vmap(partial(evaluate, prog))(s.replicas.latent)
            reps = s.replicas._replace(log_joint=lj, log_lik=lik, n_occupied=occ)
            return s._replace(
                table=table,
                statics=_statics(prog, s.latent),
                replicas=reps,
                log_joint=lj[0],
                n_occupied=occ[0],
            )

        if jnp.ndim(state.rng_key) == 2:
            return jax.vmap(one)(state)
        return one(state)

    def wrap_model(self, wrapper) -> GenericGibbs:
        kernel = copy.copy(self)
        kernel.model = wrapper(self.model)
        kernel._prog = None
        return kernel

    def get_constrain_fn(self, model_args, model_kwargs):
        return lambda z: z

    def postprocess_fn(self, model_args, model_kwargs):
        """Adds the model's deterministic sites (e.g. a partition computed from other sites)."""
        if self._prog is None or not self._prog.spec.deterministic:
            return lambda z: z
        model, kwargs = self.model, dict(model_kwargs or {})

        def fn(z):
            _, det = site_log_probs(model, model_args, kwargs, z)
            return {**z, **det}

        return fn

    def get_diagnostics_str(self, state: GenericKernelState) -> str:
        return f"{int(state.n_occupied)} partitions, log joint {float(state.log_joint):.1f}"
