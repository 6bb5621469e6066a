"""The slot-mixture table: it reproduces the model's likelihood terms where the declaration holds,
and a declaration the model does not satisfy is refused when the kernel starts."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest

from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.generic.mixture import build_table, check_table, mixture_terms
from cbnirl.inference.generic.program import Program, build_program
from cbnirl.inference.generic.sites import abstract_trace, model_spec
from cbnirl.models.annotations import mixture_factor, slot_mixture
from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import constraint_layout
from cbnirl.models.model import Hyper, ModelData, cbnirl_model, constraint_row
from cbnirl.models.partitions import TruncatedPartition

N_OBS, N_GOALS, N_GRID, K = 6, 4, 2, 4


def _args(family: str = "all", seed: int = 0):
    rng = np.random.default_rng(seed)
    layout = constraint_layout(2, N_GRID, family)
    q = jnp.asarray(rng.random((layout.n_rows, N_GOALS, N_OBS, 4)), jnp.float32)
    moves = jnp.asarray(rng.normal(size=(layout.n_rows, N_OBS)), jnp.float32)
    data = ModelData(q, jnp.asarray(rng.integers(0, 4, N_OBS)), jnp.asarray(layout.table), moves)
    return data, Hyper(alpha=3.0, eta=2.0, num_slots=K)


def _variant(extra: str, declared: bool = True):
    """cbnirl_model with an extra term in every observation's action logits: from slot 0's
    subgoal (``"g0"``, which breaks the mixture declaration), from its own slot's (``"own"``),
    or from a latent site outside the slots (``"outside"``)."""

    def model(data: ModelData, hyper: Hyper) -> None:
        q_obs, actions, table, log_trans = data
        _, n_goals, n_obs, n_actions = q_obs.shape
        n_grid = table.shape[1]
        k = hyper.num_slots
        z = numpyro.sample("z", TruncatedPartition(hyper.eta, n_obs, k, hyper.discount))
        with numpyro.plate("slots", k):
            g = numpyro.sample("g", dist.Categorical(logits=jnp.zeros(n_goals)))
            switch = dist.Bernoulli(probs=hyper.rho).expand([1]).to_event(1)
            c = numpyro.sample("c", switch).astype(jnp.int32)
            m = numpyro.sample("m", dist.Categorical(logits=jnp.zeros(n_grid)))
        w = numpyro.sample("w", dist.Bernoulli(0.5)) if extra == "outside" else None
        row = constraint_row(table, c, m)
        logits = hyper.alpha * q_obs[row[z], g[z], jnp.arange(n_obs)]
        if extra == "g0":
            shift = jnp.broadcast_to(g[0], (n_obs,))
        else:
            shift = g[z] if extra == "own" else jnp.broadcast_to(w, (n_obs,))
        logits = logits + shift[:, None] * jnp.arange(n_actions)  # changes the softmax
        infer = slot_mixture("z", "slots") if declared else None
        with numpyro.plate("obs", n_obs):
            numpyro.sample("a", dist.Categorical(logits=logits), obs=actions, infer=infer)
            mixture_factor("moves", log_trans[row[z], jnp.arange(n_obs)], "z", "slots")

    return model


def _latent(seed: int, outside: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    lat = {
        "z": jnp.asarray(rng.integers(0, K, N_OBS), jnp.int32),
        "g": jnp.asarray(rng.integers(0, N_GOALS, K), jnp.int32),
        "c": jnp.asarray(rng.integers(0, 2, (K, 1)), jnp.int32),
        "m": jnp.asarray(rng.integers(0, N_GRID, K), jnp.int32),
    }
    if outside:
        lat["w"] = jnp.asarray(1, jnp.int32)
    return lat


def _init(model, key=0, init_params=None, chains: int = 1):
    kernel = GenericGibbs(model)
    keys = jax.random.PRNGKey(key)
    if chains > 1:
        keys = jax.random.split(keys, chains)
    state = kernel.init(keys, 0, init_params, _args(), {})
    return kernel, state


def test_a_wrong_declaration_is_refused_at_a_state_that_shows_it() -> None:
    # Observation 0 in slot 1, whose subgoal differs from slot 0's: the table (every slot at
    # one value) cannot reproduce its term.
    lat = _latent(0)
    lat["z"] = lat["z"].at[0].set(1)
    lat["g"] = lat["g"].at[0].set(0).at[1].set(2)
    with pytest.raises(
        ModelInputError, match=r"slot mixture: sites \['a', 'moves'\].*slot_mixture"
    ):
        _init(_variant("g0"), init_params=lat)


def test_a_wrong_declaration_is_refused_at_prior_draws() -> None:
    with pytest.raises(ModelInputError, match="declared to depend on plate 'slots' only through"):
        _init(_variant("g0"), chains=3)


def test_a_correct_declaration_passes() -> None:
    kernel, state = _init(_variant("own"), chains=3)
    assert kernel.program.mixture.sites == ("a", "moves")
    assert state.table.shape == (3, N_GOALS * 2 * N_GRID, N_OBS)


def _program(model, args) -> Program:
    """The kernel's plan of ``model``, as its ``init`` makes it (without compiling anything)."""
    trace = abstract_trace(model, args, {})
    spec = model_spec(trace, {})
    example = {s.name: jnp.zeros(s.shape, s.dtype) for s in spec.latent}
    fns = {s.name: trace[s.name]["fn"] for s in spec.latent}
    return build_program(model, args, {}, spec, None, example, fns)


def test_the_same_model_undeclared_scores_that_site_directly() -> None:
    prog = _program(_variant("g0", declared=False), _args())
    # "moves" alone is still declared (and true): the table holds its terms only.
    assert prog.mixture.sites == ("moves",)
    roles = {plan.block.sites: (plan.role, plan.direct) for plan in prog.plans}
    assert roles[("z",)] == ("selector", ("a",))
    assert roles[("g", "c", "m")] == ("slots", ("a",))


def test_a_mixture_depending_on_another_latent_site_is_not_tabulated() -> None:
    """A sampled site outside the slots enters the likelihood: no one table serves every state,
    so every term is scored directly (exact, only slower)."""
    prog = _program(_variant("outside"), _args())
    assert prog.mixture is None and prog.space is None
    assert [plan.role for plan in prog.plans] == ["none"] * 3
    direct = {plan.block.sites: set(plan.direct) for plan in prog.plans}
    assert direct == {("z",): {"a", "moves"}, ("g", "c", "m"): {"a", "moves"}, ("w",): {"a", "w"}}


def test_the_table_reproduces_the_model_terms_at_any_state() -> None:
    args = _args("subsets")
    prog = _program(cbnirl_model, args)
    rng = np.random.default_rng(2)
    latents = []
    for _ in range(4):
        lat = {"z": jnp.asarray(rng.integers(0, K, N_OBS), jnp.int32)}
        for s in prog.spec.latent[1:]:
            lat[s.name] = jnp.asarray(rng.integers(s.lower, s.lower + s.size, s.shape), s.dtype)
        latents.append(lat)
    table_fn = jax.jit(lambda x: build_table(cbnirl_model, args, {}, x, prog.mixture, prog.space))
    table = table_fn(latents[0])
    assert table.shape == (prog.space.size, N_OBS) == (N_GOALS * 4 * N_GRID, N_OBS)
    check_table(cbnirl_model, args, {}, latents, prog.mixture, prog.space, table)
    # and by hand, at the first state
    lp, _ = prog.log_probs(latents[0])
    read = mixture_terms(table, prog.space, latents[0], latents[0]["z"])
    np.testing.assert_allclose(
        np.asarray(read), np.asarray(lp["a"] + lp["moves"]), rtol=1e-5, atol=1e-5
    )
