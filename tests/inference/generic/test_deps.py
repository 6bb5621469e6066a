"""Which latent sites each output depends on, read from the jaxpr: exact where the data flow is
plain, conservative (never missing one) through calls, branches and loops, and the site-level
dependencies of the CBN-IRL model's log-probabilities."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from jax import lax
from numpyro.infer import MCMC

from cbnirl.inference.generic.deps import dependencies
from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.generic.sites import site_log_probs
from cbnirl.models.layout import constraint_layout
from cbnirl.models.model import Hyper, ModelData, cbnirl_model

ZEROS = {"a": jnp.zeros(3), "b": jnp.zeros(3), "c": jnp.zeros(3)}


def test_plain_data_flow_is_exact() -> None:
    def fn(x):
        return {
            "double": x["a"] * 2.0,
            "sum": x["a"] + x["b"],
            "const": jnp.ones(3),
            "gather": x["b"][x["c"].astype(jnp.int32)],
            "pair": (x["a"], x["c"]),  # several leaves: the union
        }

    deps = dependencies(fn, ZEROS)
    assert deps == {
        "double": {"a"},
        "sum": {"a", "b"},
        "const": set(),
        "gather": {"b", "c"},
        "pair": {"a", "c"},
    }


def test_calls_are_walked_output_by_output() -> None:
    inner = jax.jit(lambda u, v: (u * 2.0, v + 1.0))

    def fn(x):
        p, q = inner(x["a"], x["b"])
        return {"p": p, "q": q}

    assert dependencies(fn, ZEROS) == {"p": {"a"}, "q": {"b"}}


def test_branches_and_selects_keep_the_condition() -> None:
    def fn(x):
        branch = lax.cond(x["c"].sum() > 0, lambda: x["a"], lambda: jnp.zeros(3))
        return {"cond": branch, "where": jnp.where(x["c"] > 0, x["a"], 0.0)}

    deps = dependencies(fn, ZEROS)
    assert deps["cond"] >= {"a", "c"}
    assert deps["where"] == {"a", "c"}


def test_a_while_loop_is_conservative() -> None:
    def fn(x):
        def body(carry):
            i, u, v = carry
            return i + 1, v, u + x["b"]

        _, u, _ = lax.while_loop(lambda c: c[0] < 2, body, (0, x["a"], jnp.zeros(3)))
        return {"u": u}

    assert dependencies(fn, ZEROS)["u"] >= {"a", "b"}


def test_a_loop_whose_carry_mixes_across_iterations_keeps_every_input() -> None:
    """After two steps of ``(u, v) -> (v, u + b)`` from ``(a, 0)``, u is ``a + b``: a walk of the
    loop body taken once sees u come from v's start (a literal) and misses a and b."""

    def fn(x):
        def body(_, carry):
            u, v = carry
            return v, u + x["b"]

        u, _ = lax.fori_loop(0, 2, body, (x["a"], jnp.zeros(3)))
        return {"u": u}

    value = fn({"a": jnp.ones(3), "b": jnp.full(3, 10.0)})["u"]
    np.testing.assert_allclose(np.asarray(value), 11.0)  # u does depend on both
    assert dependencies(fn, ZEROS)["u"] >= {"a", "b"}


def _scan_model(y=None):
    k = numpyro.sample("k", dist.Categorical(probs=jnp.asarray([0.5, 0.5])))

    def body(_, carry):
        u, v = carry
        return v, u + k

    loc, _ = lax.fori_loop(0, 2, body, (k * 1.0, 0.0))  # 2 k
    numpyro.sample("y", dist.Normal(loc, 0.3), obs=y)


def test_a_likelihood_computed_in_such_a_loop_still_scores_its_site() -> None:
    """The consequence for the kernel: with the likelihood's dependence on k missed, k is drawn
    from its prior (1/2) instead of its posterior given y = 2 (k = 1 almost surely)."""
    mcmc = MCMC(GenericGibbs(_scan_model), num_warmup=10, num_samples=400, progress_bar=False)
    mcmc.run(jax.random.PRNGKey(0), y=2.0)
    assert np.asarray(mcmc.get_samples()["k"]).mean() > 0.99


def _model_deps(family: str, moves: bool):
    rng = np.random.default_rng(0)
    layout = constraint_layout(2, 3, family)
    n_obs, n_goals, k = 5, 4, 3
    q = jnp.asarray(rng.random((layout.n_rows, n_goals, n_obs, 4)), jnp.float32)
    log_trans = jnp.zeros((layout.n_rows, n_obs)) if moves else None
    data = ModelData(
        q, jnp.asarray(rng.integers(0, 4, n_obs)), jnp.asarray(layout.table), log_trans
    )
    hyper = Hyper(alpha=2.0, num_slots=k)
    latent = {"z": jnp.zeros(n_obs, jnp.int32), "g": jnp.zeros(k, jnp.int32)}
    if layout.n_switches:
        latent["c"] = jnp.zeros((k, layout.n_switches), jnp.int32)
        latent["m"] = jnp.zeros(k, jnp.int32)
    return dependencies(lambda lat: site_log_probs(cbnirl_model, (data, hyper), {}, lat)[0], latent)


@pytest.mark.parametrize("family", ["all", "subsets"])
def test_cbnirl_model_site_dependencies(family: str) -> None:
    deps = _model_deps(family, moves=True)
    assert deps == {
        "z": {"z"},
        "g": {"g"},
        "c": {"c"},
        "m": {"m"},
        "a": {"z", "g", "c", "m"},
        "moves": {"z", "c", "m"},  # the observed moves depend on the constraint, not the subgoal
    }


def test_bnirl_model_site_dependencies() -> None:
    assert _model_deps("none", moves=False) == {"z": {"z"}, "g": {"g"}, "a": {"z", "g"}}
