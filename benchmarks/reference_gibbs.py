"""The original blocked Gibbs kernel, frozen here as the in-run speed reference of
``bench_gibbs.py`` (benchmarks/README.md names the version it freezes). Do not optimise it.

It is the same sampler (same model, same conditionals); only the implementation differs.
"""

from __future__ import annotations

import inspect
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from numpyro import handlers
from numpyro.infer.mcmc import MCMCKernel

from cbnirl.models.model import Hyper, ModelData, switch_pattern
from cbnirl.models.partitions import TruncatedPartition


class GibbsConfig(NamedTuple):
    """Static sizes and hyperparameters of a sampler."""

    num_obs: int
    num_goals: int
    num_grid: int
    num_switches: int
    num_slots: int
    eta: float
    rho: float
    discount: float


class Anneal(NamedTuple):
    """Explicit annealing for MAP search (NOT posterior sampling): conditionals ** (1 / T).

    T is 1 before sweep ``start``, falls geometrically to ``final_temperature`` at sweep
    ``stop`` and stays there.
    """

    start: int
    stop: int
    final_temperature: float = 0.1


class GibbsState(NamedTuple):
    """The sampler's state; ``latent`` holds the model's latent sites."""

    latent: dict  # {"z": (N,), "g": (K,), "c": (K, n_sw), "m": (K,)} (c, m absent in BN-IRL)
    log_joint: jnp.ndarray  # log p(latent, observations) at temperature 1
    n_occupied: jnp.ndarray  # occupied slots
    iteration: jnp.ndarray
    rng_key: jax.Array


def make_config(data: ModelData, hyper: Hyper) -> GibbsConfig:
    """The static configuration of the sampler of ``cbnirl_model(data, hyper)``."""
    _, n_goals, n_obs, _ = data.q_obs.shape
    n_patterns, n_grid = data.table.shape
    return GibbsConfig(
        num_obs=int(n_obs),
        num_goals=int(n_goals),
        num_grid=int(n_grid),
        num_switches=int(n_patterns).bit_length() - 1,
        num_slots=int(hyper.num_slots),
        eta=float(hyper.eta),
        rho=float(hyper.rho),
        discount=float(hyper.discount),
    )


def loglik_table(data: ModelData, alpha: float) -> jnp.ndarray:
    """``L[c, g, i] = log softmax(alpha Q*(s_i, .; g, c))[a_i]``, shape ``(C, G, N)``."""
    logp = jax.nn.log_softmax(alpha * jnp.asarray(data.q_obs, jnp.float32), axis=-1)
    n_obs = logp.shape[2]
    return logp[:, :, jnp.arange(n_obs), jnp.asarray(data.actions)]


def slot_rows(latent: dict, table: jnp.ndarray) -> jnp.ndarray:
    """Q-table row of every slot's constraint, ``(K,)``."""
    if "c" not in latent:
        return jnp.zeros_like(latent["g"])
    return table[switch_pattern(latent["c"]), latent["m"]]


def _log_switch_prior(cfg: GibbsConfig) -> jnp.ndarray:
    """``log p(pattern)`` for every switch pattern, ``(2**n_sw,)``."""
    patterns = jnp.arange(2**cfg.num_switches)
    on = jnp.sum((patterns[:, None] >> jnp.arange(cfg.num_switches)) & 1, axis=1)
    return on * jnp.log(cfg.rho) + (cfg.num_switches - on) * jnp.log1p(-cfg.rho)


def log_theta_prior(latent: dict, cfg: GibbsConfig) -> jnp.ndarray:
    """Sum over slots of ``log p(g) + log p(c) + log p(m)``."""
    k = cfg.num_slots
    out = -k * jnp.log(cfg.num_goals)
    if "c" in latent:
        out += _log_switch_prior(cfg)[switch_pattern(latent["c"])].sum() - k * jnp.log(cfg.num_grid)
    return out


def log_joint(latent: dict, loglik: jnp.ndarray, table: jnp.ndarray, cfg: GibbsConfig):
    """``log p(z, theta, a)``: the model's own density, written out for speed."""
    prior_z = TruncatedPartition(cfg.eta, cfg.num_obs, cfg.num_slots, cfg.discount).log_prob(
        latent["z"]
    )
    rows = slot_rows(latent, table)
    z = latent["z"]
    lik = loglik[rows[z], latent["g"][z], jnp.arange(cfg.num_obs)].sum()
    return prior_z + log_theta_prior(latent, cfg) + lik


def _switch_bits(pattern: jnp.ndarray, n_switches: int) -> jnp.ndarray:
    return ((pattern[..., None] >> jnp.arange(n_switches)) & 1).astype(jnp.int32)


def prior_theta(key: jax.Array, cfg: GibbsConfig, shape: tuple) -> dict:
    """Slot parameters drawn from the prior, each of shape ``shape`` (+ switches)."""
    kg, kc, km = jax.random.split(key, 3)
    out = {"g": jax.random.randint(kg, shape, 0, cfg.num_goals)}
    if cfg.num_switches:
        out["c"] = jax.random.bernoulli(kc, cfg.rho, shape + (cfg.num_switches,)).astype(jnp.int32)
        out["m"] = jax.random.randint(km, shape, 0, cfg.num_grid)
    return out


def z_logits(
    z: jnp.ndarray, i: int, rows: jnp.ndarray, g: jnp.ndarray, loglik: jnp.ndarray, cfg: GibbsConfig
) -> jnp.ndarray:
    """Unnormalised log conditional of z_i over the K slots (temperature 1)."""
    k = cfg.num_slots
    counts = jax.nn.one_hot(z, k, dtype=jnp.float32).sum(0)
    counts = counts.at[z[i]].add(-1.0)
    n_blocks = jnp.sum(counts > 0)
    new = jnp.log(cfg.eta + n_blocks * cfg.discount) - jnp.log(jnp.maximum(k - n_blocks, 1))
    old = jnp.log(jnp.maximum(counts - cfg.discount, 1e-30))
    prior = jnp.where(counts > 0, old, new)
    return prior + loglik[rows, g, i]


def theta_logits(z: jnp.ndarray, loglik: jnp.ndarray, table: jnp.ndarray, cfg: GibbsConfig):
    """Unnormalised log conditional of every slot's (g, pattern, m), ``(K, G, P, M)``."""
    members = jax.nn.one_hot(z, cfg.num_slots, dtype=loglik.dtype)  # (N, K)
    scores = jnp.einsum("nk,cgn->kcg", members, loglik)  # (K, C, G)
    by_option = scores[:, table, :]  # (K, P, M, G)
    logits = jnp.moveaxis(by_option, -1, 1) - jnp.log(cfg.num_goals)
    if cfg.num_switches:
        logits = logits + _log_switch_prior(cfg)[None, None, :, None] - jnp.log(cfg.num_grid)
    return logits


def _temperature(iteration: jnp.ndarray, anneal: Anneal | None) -> jnp.ndarray:
    if anneal is None:
        return jnp.asarray(1.0)
    span = max(anneal.stop - anneal.start, 1)
    frac = jnp.clip((iteration - anneal.start) / span, 0.0, 1.0)
    return jnp.exp(frac * jnp.log(anneal.final_temperature))


def _block_z(latent, loglik, table, cfg, key, temperature):
    n, k = cfg.num_obs, cfg.num_slots
    k_gumbel, k_fresh = jax.random.split(key)
    gumbel = jax.random.gumbel(k_gumbel, (n, k))
    fresh = prior_theta(k_fresh, cfg, (n, k))

    def body(i, lat):
        counts = jax.nn.one_hot(lat["z"], k, dtype=jnp.int32).sum(0)
        empty = counts == 0
        lat = {
            name: jnp.where(empty if v.ndim == 1 else empty[:, None], fresh[name][i], v)
            if name != "z"
            else v
            for name, v in lat.items()
        }
        rows = slot_rows(lat, table)
        logits = z_logits(lat["z"], i, rows, lat["g"], loglik, cfg) / temperature
        lat["z"] = lat["z"].at[i].set(jnp.argmax(logits + gumbel[i]).astype(lat["z"].dtype))
        return lat

    return jax.lax.fori_loop(0, n, body, latent)


def _block_theta(latent, loglik, table, cfg, key, temperature):
    logits = theta_logits(latent["z"], loglik, table, cfg) / temperature
    flat = logits.reshape(cfg.num_slots, -1)
    pick = jnp.argmax(flat + jax.random.gumbel(key, flat.shape), axis=1)
    g, pattern, m = jnp.unravel_index(pick, logits.shape[1:])
    out = {"z": latent["z"], "g": g.astype(latent["g"].dtype)}
    if cfg.num_switches:
        out["c"] = _switch_bits(pattern, cfg.num_switches)
        out["m"] = m.astype(latent["m"].dtype)
    return out


def init_state(latent: dict, loglik, table, cfg: GibbsConfig, rng_key: jax.Array) -> GibbsState:
    """A state from initial latent values (e.g. a prior draw of the model)."""
    latent = {k: jnp.asarray(v, jnp.int32) for k, v in latent.items()}
    return GibbsState(
        latent=latent,
        log_joint=log_joint(latent, loglik, table, cfg),
        n_occupied=jnp.sum(jax.nn.one_hot(latent["z"], cfg.num_slots).sum(0) > 0),
        iteration=jnp.asarray(0, jnp.int32),
        rng_key=rng_key,
    )


def step(
    state: GibbsState, loglik, table, cfg: GibbsConfig, anneal: Anneal | None = None
) -> GibbsState:
    """One sweep: Block 1 (every z_i) then Block 2 (every slot's parameters)."""
    key, k1, k2 = jax.random.split(state.rng_key, 3)
    temperature = _temperature(state.iteration, anneal)
    latent = _block_z(state.latent, loglik, table, cfg, k1, temperature)
    latent = _block_theta(latent, loglik, table, cfg, k2, temperature)
    counts = jax.nn.one_hot(latent["z"], cfg.num_slots).sum(0)
    return GibbsState(
        latent=latent,
        log_joint=log_joint(latent, loglik, table, cfg),
        n_occupied=jnp.sum(counts > 0),
        iteration=state.iteration + 1,
        rng_key=key,
    )


LATENT_SITES = ("z", "g", "c", "m")


class ReferenceBlockedGibbs(MCMCKernel):
    """Blocked Gibbs for a model with the signature ``model(data: ModelData, hyper: Hyper)``.

    Parameters
    ----------
    model : callable
        The NumPyro model (e.g. :func:`cbnirl.models.model.cbnirl_model`); kept as ``.model`` so
        ArviZ and ``numpyro.infer.util`` can use it.
    anneal : Anneal, optional
        Annealing for MAP search. ``None`` (default) samples the exact posterior.
    betas, split_merge, split_merge_replicas
        Accepted so that :func:`cbnirl.inference.sampler.fit.fit` can build this kernel as it
        builds :class:`cbnirl.inference.sampler.kernel.BlockedGibbs`; the original kernel has
        neither tempering nor split-merge moves, so only their "off" values (``None``, ``0``,
        ``None``) are accepted.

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
        if betas is not None or split_merge != 0 or split_merge_replicas is not None:
            raise ValueError(
                "the reference kernel has no tempering or split-merge moves: "
                f"got betas={betas!r}, split_merge={split_merge!r}, "
                f"split_merge_replicas={split_merge_replicas!r}"
            )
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
        self._cache = (cfg, loglik, table)
        return data, hyper

    def _prior_latent(self, key: jax.Array, data: ModelData, hyper: Hyper) -> dict:
        trace = handlers.trace(handlers.seed(self.model, key)).get_trace(data, hyper)
        return {k: trace[k]["value"] for k in LATENT_SITES if k in trace}

    def init(self, rng_key, num_warmup, init_params, model_args, model_kwargs) -> GibbsState:
        data, hyper = self._setup(model_args, model_kwargs)
        cfg, loglik, table = self._cache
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
        cfg, loglik, table = self._cache
        fn = partial(step, loglik=loglik, table=table, cfg=cfg, anneal=self.anneal)
        if jnp.ndim(state.rng_key) == 2:
            return jax.vmap(fn)(state)
        return fn(state)

    def get_diagnostics_str(self, state: GibbsState) -> str:
        return f"{int(state.n_occupied)} partitions, log joint {float(state.log_joint):.1f}"
