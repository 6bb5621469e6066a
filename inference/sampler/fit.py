"""Fitting a model variant to a problem: chains of a blocked Gibbs kernel (the fast one or the
generic one, :mod:`cbnirl.inference.kernels`) under NumPyro MCMC."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer import MCMC

from cbnirl.inference.generic.compose import continuous_sites, with_nuts
from cbnirl.inference.kernels import make_kernel, resolve_kernel
from cbnirl.inference.sampler.gibbs import Anneal
from cbnirl.inference.sampler.posterior import Derived, Mode, derived, posterior_mode
from cbnirl.inference.sampler.tempering import check_betas
from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import constraint_layout
from cbnirl.models.mdp import observed_transition_logp
from cbnirl.models.model import Hyper, ModelData
from cbnirl.models.problem import Problem
from cbnirl.models.qtables import QTables
from cbnirl.models.variants import get_variant

CHAIN_METHODS = ("vectorized", "sequential")


@dataclass(frozen=True)
class FitConfig:
    """Sampler settings. ``anneal_final_temperature`` turns on annealing for MAP search: the
    last half of the warm-up cools the conditionals to that temperature and sampling stays
    there, so the draws are then NOT posterior samples."""

    method: str = "cbnirl"
    alpha: float = 100.0
    eta: float = 0.1
    rho: float = 0.5
    num_slots: int = 10
    chains: int = 4
    warmup: int = 500
    samples: int = 3000
    seed: int = 0
    chain_method: str = "vectorized"
    anneal_final_temperature: float | None = None
    # Parallel tempering: likelihood powers of each chain's replicas, the first 1 (exact; R x
    # the cost). None: plain blocked Gibbs.
    tempering: tuple[float, ...] | None = None
    # Split-merge moves on the partition per sweep (exact; cbnirl.inference.sampler.split_merge).
    split_merge: int = 0
    # With tempering, the moves run on this many of the coldest replicas (None: all of them).
    split_merge_replicas: int | None = None
    # Which kernel samples the model: "auto" (the fast one where one is registered for the
    # variant's model), "fast" or "generic" (cbnirl.inference.kernels).
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if self.tempering is not None:  # JSON gives a list back
            object.__setattr__(self, "tempering", tuple(float(b) for b in self.tempering))

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)

    def validate(self) -> None:
        """Raise :class:`ModelInputError` naming the first bad setting."""
        positive = {"alpha": self.alpha, "eta": self.eta}
        for name, value in positive.items():
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ModelInputError(f"{name}: expected a positive number, got {value!r}")
        if not 0.0 < self.rho < 1.0:
            raise ModelInputError(f"rho: expected a number in (0, 1), got {self.rho!r}")
        for name in ("num_slots", "chains", "samples"):
            if int(getattr(self, name)) < 1:
                raise ModelInputError(f"{name}: expected at least 1, got {getattr(self, name)!r}")
        if self.warmup < 0:
            raise ModelInputError(f"warmup: expected >= 0, got {self.warmup!r}")
        if self.chain_method not in CHAIN_METHODS:
            raise ModelInputError(f"chain_method: expected one of {CHAIN_METHODS}")
        t = self.anneal_final_temperature
        if t is not None and not 0.0 < t <= 1.0:
            raise ModelInputError(f"anneal temperature: expected a number in (0, 1], got {t!r}")
        if not (isinstance(self.split_merge, int) and self.split_merge >= 0):
            raise ModelInputError(
                f"split_merge: expected moves per sweep >= 0, got {self.split_merge!r}"
            )
        n = self.split_merge_replicas
        if n is not None and not (isinstance(n, int) and n >= 1):
            raise ModelInputError(f"split_merge_replicas: expected at least 1, got {n!r}")
        variant = get_variant(self.method)
        resolve_kernel(self.kernel, variant.model, variant.blocks)
        if self.tempering is not None:
            try:
                check_betas(self.tempering)
            except ValueError as exc:
                raise ModelInputError(str(exc)) from None
            if t is not None:
                raise ModelInputError("tempering: does not combine with annealing (--anneal)")


class FitResult(NamedTuple):
    """Raw draws, their label-invariant summaries and the posterior mode."""

    samples: dict[str, np.ndarray]  # (chain, draw, ...) z, g[, c, m]
    log_joint: np.ndarray  # (chain, draw)
    derived: Derived
    mode: Mode
    config: FitConfig
    table: np.ndarray  # (2**n_switches, M) constraint rows of the Q tables
    seconds: float
    kernel: str = "fast"  # the kernel that ran: "fast" or "generic"


def model_inputs(problem: Problem, qtables: QTables, cfg: FitConfig) -> tuple[ModelData, Hyper]:
    """The model's arguments for a problem, its Q tables and a configuration."""
    variant = get_variant(cfg.method)
    layout = qtables.layout or constraint_layout(
        len(problem.candidate_features), len(problem.feature_grid), "all"
    )
    # BN-IRL reads row 0 ("no constraint") of any tables; tables without switches serve anyone.
    compatible = variant.family in (layout.family, "none") or layout.n_switches == 0
    if not compatible:
        raise ModelInputError(
            f"method: variant {variant.name!r} needs Q tables of family {variant.family!r}, "
            f"these are {layout.family!r}"
        )
    q_obs, masks = qtables.q_obs, qtables.masks
    table = layout.table
    if variant.family == "none":
        q_obs, masks, table = q_obs[:1], masks[:1], np.zeros((1, 1), np.int32)
    moves = observed_transition_logp(
        problem.neighbors, problem.obs_states, problem.obs_actions, problem.p_success, masks
    )
    data = ModelData(
        jnp.asarray(q_obs),
        jnp.asarray(problem.obs_actions),
        jnp.asarray(table),
        jnp.asarray(moves),
    )
    hyper = Hyper(cfg.alpha, cfg.eta, cfg.rho, int(cfg.num_slots), variant.discount)
    return data, hyper


def fit(problem: Problem, qtables: QTables, cfg: FitConfig, progress: bool = True) -> FitResult:
    """Run ``cfg.chains`` chains of blocked Gibbs and summarise them."""
    cfg.validate()
    if len(problem.obs_states) == 0:
        raise ModelInputError("problem: it has no observations")
    variant = get_variant(cfg.method)
    data, hyper = model_inputs(problem, qtables, cfg)
    anneal = None
    if cfg.anneal_final_temperature is not None:
        anneal = Anneal(cfg.warmup // 2, cfg.warmup, cfg.anneal_final_temperature)
    kernel_name = resolve_kernel(cfg.kernel, variant.model, variant.blocks)
    kernel = make_kernel(
        kernel_name,
        variant.model,
        variant.blocks,
        anneal=anneal,
        betas=cfg.tempering,
        split_merge=cfg.split_merge,
        split_merge_replicas=cfg.split_merge_replicas,
    )
    chain_method, fields = cfg.chain_method, ("log_joint",)
    if kernel_name == "generic" and continuous_sites(variant.model, (data, hyper)):
        if cfg.tempering is not None or anneal is not None:
            raise ModelInputError(
                f"method: {variant.name!r} has continuous sites, sampled by NUTS; tempering and "
                "annealing need a model with discrete sites only"
            )
        # numpyro's Gibbs composite takes one key per run, so its chains run one by one
        kernel, kernel_name = with_nuts(kernel), "generic+nuts"
        chain_method, fields = "sequential", ("block_states.0.log_joint",)
    mcmc = MCMC(
        kernel,
        num_warmup=cfg.warmup,
        num_samples=cfg.samples,
        num_chains=cfg.chains,
        chain_method=chain_method,
        progress_bar=progress,
    )
    t0 = time.perf_counter()
    mcmc.run(jax.random.PRNGKey(cfg.seed), data, hyper, extra_fields=fields)
    samples = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}
    extra = mcmc.get_extra_fields(group_by_chain=True)
    seconds = time.perf_counter() - t0
    table = np.asarray(data.table)
    d = derived(samples, table)
    return FitResult(
        samples,
        np.asarray(extra[fields[0]]),
        d,
        posterior_mode(d),
        cfg,
        table,
        seconds,
        kernel_name,
    )
