"""The generic kernel under NumPyro MCMC: exact on a model with no declared structure, on a prior
with zero-probability values, beside NUTS for a continuous site; its chains, initial values and
seeds."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from numpyro.infer import MCMC

from cbnirl.inference.generic.blocks import Block
from cbnirl.inference.generic.compose import with_nuts
from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.models.annotations import slot_mixture
from cbnirl.models.errors import ModelInputError
from cbnirl.models.model import Hyper, ModelData, cbnirl_model, constraint_row
from cbnirl.models.partitions import TruncatedPartition


def _load_gibbs_tests():
    """The enumerated posteriors of ``tests/inference/sampler/test_gibbs.py`` (one problem,
    one brute force, for both kernels)."""
    path = Path(__file__).resolve().parents[1] / "sampler" / "test_gibbs.py"
    spec = importlib.util.spec_from_file_location("_gibbs_tests", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GIBBS = _load_gibbs_tests()


def _undeclared_model(data: ModelData, hyper: Hyper) -> None:
    """cbnirl_model without the slot-mixture declaration: every term scored from the model."""
    q_obs, actions, table, log_trans = data
    n_rows, n_goals, n_obs, _ = q_obs.shape
    n_patterns, n_grid = table.shape
    n_switches = n_patterns.bit_length() - 1
    k = hyper.num_slots
    z = numpyro.sample("z", TruncatedPartition(hyper.eta, n_obs, k, hyper.discount))
    c = m = None
    with numpyro.plate("slots", k):
        g = numpyro.sample("g", dist.Categorical(logits=jnp.zeros(n_goals)))
        if n_switches > 0:
            c = numpyro.sample(
                "c", dist.Bernoulli(probs=hyper.rho).expand([n_switches]).to_event(1)
            ).astype(jnp.int32)
            m = numpyro.sample("m", dist.Categorical(logits=jnp.zeros(n_grid)))
    row = constraint_row(table, c, m) if c is not None else jnp.zeros(k, jnp.int32)
    logits = hyper.alpha * q_obs[row[z], g[z], jnp.arange(n_obs)]
    with numpyro.plate("obs", n_obs):
        numpyro.sample("a", dist.Categorical(logits=logits), obs=actions)
    if log_trans is not None:
        numpyro.factor("moves", log_trans[row[z], jnp.arange(n_obs)].sum())


def _last_goal_model(data: ModelData, hyper: Hyper) -> None:
    """cbnirl_model with a subgoal prior one-hot on the last candidate."""
    q_obs, actions, table, log_trans = data
    _, n_goals, n_obs, _ = q_obs.shape
    n_grid = table.shape[1]
    k = hyper.num_slots
    z = numpyro.sample("z", TruncatedPartition(hyper.eta, n_obs, k, hyper.discount))
    with numpyro.plate("slots", k):
        last = jnp.where(jnp.arange(n_goals) == n_goals - 1, 0.0, -jnp.inf)
        g = numpyro.sample("g", dist.Categorical(logits=last))
        switch = dist.Bernoulli(probs=hyper.rho).expand([1]).to_event(1)
        c = numpyro.sample("c", switch).astype(jnp.int32)
        m = numpyro.sample("m", dist.Categorical(logits=jnp.zeros(n_grid)))
    row = constraint_row(table, c, m)
    logits = hyper.alpha * q_obs[row[z], g[z], jnp.arange(n_obs)]
    with numpyro.plate("obs", n_obs):
        numpyro.sample(
            "a", dist.Categorical(logits=logits), obs=actions, infer=slot_mixture("z", "slots")
        )


def _run(kernel, args, chains=2, samples=300, warmup=50, seed=0, method="vectorized", **kw):
    mcmc = MCMC(
        kernel,
        num_warmup=warmup,
        num_samples=samples,
        num_chains=chains,
        chain_method=method,
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(seed), *args, **kw)
    return mcmc


def test_a_model_without_declarations_samples_the_exact_posterior() -> None:
    data, hyper, _ = GIBBS._problem(7, "all", 4, 2, 2, 0.0, num_slots=3, alpha=3.0)
    p_part, p_obs0 = GIBBS._exact_posterior(data, hyper)
    kernel = GenericGibbs(_undeclared_model)
    mcmc = _run(kernel, (data, hyper), samples=15_000, warmup=500, seed=11)
    assert kernel.program.mixture is None  # nothing tabulated: every conditional from the model
    q_part, q_obs0 = GIBBS._sampled_marginals(mcmc, data)
    assert GIBBS._tv(p_part, q_part) < 0.02
    assert GIBBS._tv(p_obs0, q_obs0) < 0.02


def test_blocks_of_its_own_sample_the_exact_posterior() -> None:
    """Finer blocks in another order: (c, m) of every slot, then z, then g."""
    data, hyper, _ = GIBBS._problem(7, "all", 4, 2, 2, 0.0, num_slots=3, alpha=3.0)
    p_part, p_obs0 = GIBBS._exact_posterior(data, hyper)
    blocks = (Block(("c", "m"), "slots"), Block(("z",)), Block(("g",), "slots"))
    kernel = GenericGibbs(cbnirl_model, blocks=blocks)
    mcmc = _run(kernel, (data, hyper), samples=15_000, warmup=500, seed=12)
    assert [plan.role for plan in kernel.program.plans] == ["slots", "selector", "slots"]
    q_part, q_obs0 = GIBBS._sampled_marginals(mcmc, data)
    assert GIBBS._tv(p_part, q_part) < 0.02
    assert GIBBS._tv(p_obs0, q_obs0) < 0.02


@pytest.mark.parametrize("n_grid", [2, 9])  # 32 and 144 slot values: one- and two-stage draws
def test_a_prior_one_hot_on_the_last_subgoal_is_respected(n_grid: int) -> None:
    n_goals = 8
    data, hyper, _ = GIBBS._problem(3, "all", 6, n_goals, n_grid, 0.0, num_slots=4, alpha=3.0)
    mcmc = _run(GenericGibbs(_last_goal_model), (data, hyper), samples=300)
    g = np.asarray(mcmc.get_samples()["g"])
    assert g.shape == (600, 4)
    assert (g == n_goals - 1).all(), np.unique(g, return_counts=True)
    m = np.asarray(mcmc.get_samples()["m"])
    assert len(np.unique(m)) > 1  # the other slot sites do move


MU = np.array([-2.0, 0.5, 3.0])
P_K = np.array([0.3, 0.5, 0.2])
Y_OBS = 1.2


def _mixture_of_normals(y=None):
    k = numpyro.sample("k", dist.Categorical(probs=jnp.asarray(P_K)))
    x = numpyro.sample("x", dist.Normal(jnp.asarray(MU)[k], 1.0))
    numpyro.sample("y", dist.Normal(x, 1.0), obs=y)


def test_with_nuts_samples_a_continuous_site_exactly() -> None:
    # k | y: p_k N(y; mu_k, var 2); x | k, y: N((mu_k + y) / 2, var 1/2)
    log_w = np.log(P_K) - (Y_OBS - MU) ** 2 / 4.0
    post_k = np.exp(log_w - np.logaddexp.reduce(log_w))
    mean_x = float(np.sum(post_k * (MU + Y_OBS) / 2.0))
    kernel = with_nuts(GenericGibbs(_mixture_of_normals))
    mcmc = _run(kernel, (), chains=2, samples=10_000, warmup=500, method="sequential", y=Y_OBS)
    s = mcmc.get_samples()
    k, x = np.asarray(s["k"]), np.asarray(s["x"])
    var_x = 0.5 + float(np.sum(post_k * ((MU + Y_OBS) / 2.0 - mean_x) ** 2))
    freq = np.bincount(k, minlength=3) / len(k)
    np.testing.assert_allclose(freq, post_k, atol=0.01)  # the prior is 0.25 away
    assert x.mean() == pytest.approx(mean_x, abs=0.04)
    assert x.var() == pytest.approx(var_x, abs=0.06)


def _args(seed: int = 0):
    data, hyper, _ = GIBBS._problem(seed, "all", 6, 3, 2, 0.0, num_slots=4, alpha=3.0)
    return data, hyper


def test_draws_are_a_function_of_the_seed_alone() -> None:
    """Vectorized chains differ from each other, and chain 2 is, draw for draw, what a second
    run (a fresh kernel, one chain) gives from that chain's key."""
    args = _args(1)
    vec = _run(GenericGibbs(cbnirl_model), args, chains=3, samples=60, seed=4)
    z = np.asarray(vec.get_samples(group_by_chain=True)["z"])
    assert z.shape == (3, 60, 6)
    assert not np.array_equal(z[0], z[1]) and not np.array_equal(z[1], z[2])
    alone = MCMC(GenericGibbs(cbnirl_model), num_warmup=50, num_samples=60, progress_bar=False)
    alone.run(jax.random.split(jax.random.PRNGKey(4), 3)[2], *args)  # MCMC's key of chain 2
    for name, value in alone.get_samples().items():
        want = vec.get_samples(group_by_chain=True)[name][2]
        np.testing.assert_array_equal(np.asarray(value), np.asarray(want), err_msg=name)


def test_init_params_are_the_initial_state() -> None:
    args = _args()
    given = {
        "z": jnp.asarray([0, 0, 1, 1, 2, 2], jnp.int32),
        "g": jnp.asarray([2, 1, 0, 2], jnp.int32),
        "c": jnp.asarray([[1], [0], [1], [0]], jnp.int32),
        "m": jnp.asarray([1, 0, 1, 1], jnp.int32),
    }
    kernel = GenericGibbs(cbnirl_model)
    state = kernel.init(jax.random.PRNGKey(0), 0, given, args, {})
    for name, value in given.items():
        np.testing.assert_array_equal(np.asarray(state.latent[name]), np.asarray(value))
    assert int(state.n_occupied) == 3
    batched = {k: jnp.stack([v, v]) for k, v in given.items()}
    batched["z"] = batched["z"].at[1].set(0)
    state = kernel.init(jax.random.split(jax.random.PRNGKey(0), 2), 0, batched, args, {})
    np.testing.assert_array_equal(np.asarray(state.latent["z"]), np.asarray(batched["z"]))
    np.testing.assert_array_equal(np.asarray(state.n_occupied), [3, 1])
    with pytest.raises(ModelInputError, match=r"init_params: missing latent sites \['m'\]"):
        kernel.init(jax.random.PRNGKey(0), 0, {k: given[k] for k in "zgc"}, args, {})


def test_a_chain_started_in_a_merged_mode_stays_there_unless_split_merge_moves() -> None:
    """From init_params in a mode single-site moves cannot leave (tests/inference/sampler/
    test_gibbs.py, the same problem): the generic kernel's split-merge moves find the split."""
    n_half = 6
    q = np.zeros((1, 3, 2 * n_half, 2), np.float32)
    q[0, 0, :n_half] = q[0, 1, n_half:] = (10.0, 0.0)
    q[0, 0, n_half:] = q[0, 1, :n_half] = (0.0, 10.0)
    q[0, 2] = (-2.95, 0.0)
    data = ModelData(
        jnp.asarray(q), jnp.zeros(2 * n_half, jnp.int32), jnp.zeros((1, 1), jnp.int32), None
    )
    hyper = Hyper(alpha=1.0, eta=1e-6, rho=0.5, num_slots=4, discount=0.0)
    merged = {"z": jnp.zeros(2 * n_half, jnp.int32), "g": jnp.full(4, 2, jnp.int32)}
    blocks = {}
    for moves in (0, 1):
        mcmc = _run(
            GenericGibbs(cbnirl_model, split_merge=moves),
            (data, hyper),
            chains=1,
            samples=300,
            warmup=0,
            init_params=merged,
        )
        z = np.asarray(mcmc.get_samples()["z"])
        blocks[moves] = np.array([len(set(row)) for row in GIBBS._canonical(z).tolist()])
    assert (blocks[0] == 1).all()
    assert (blocks[1][100:] == 2).mean() > 0.9
