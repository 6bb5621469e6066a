"""What the generic kernel reads off a model's trace: latent discrete sites with their supports
and plates, likelihood sites, the slot-mixture declaration, and refusals of what it cannot
sample."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from numpyro.infer.gibbs import GIBBS_SITES_KWARG
from numpyro.infer.util import log_density

from cbnirl.inference.generic.sites import (
    Mixture,
    abstract_trace,
    model_spec,
    read_model,
    site_log_probs,
)
from cbnirl.models.annotations import mixture_factor, slot_mixture
from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import constraint_layout
from cbnirl.models.model import Hyper, ModelData, cbnirl_model

N_OBS, N_GOALS, N_GRID, K = 5, 4, 3, 3


def _args(family: str, moves: bool = True, seed: int = 0):
    rng = np.random.default_rng(seed)
    layout = constraint_layout(2, N_GRID, family)
    q = jnp.asarray(rng.random((layout.n_rows, N_GOALS, N_OBS, 4)), jnp.float32)
    log_trans = jnp.asarray(rng.normal(size=(layout.n_rows, N_OBS)), jnp.float32) if moves else None
    data = ModelData(
        q, jnp.asarray(rng.integers(0, 4, N_OBS)), jnp.asarray(layout.table), log_trans
    )
    return data, Hyper(alpha=2.0, num_slots=K)


def _spec(model, args=(), kwargs=None):
    """What the kernel reads: abstract where it can, one prior draw where bounds are traced."""
    return read_model(model, args, kwargs or {}, jax.random.PRNGKey(0))[1]


@pytest.mark.parametrize("family", ["all", "subsets"])
def test_cbnirl_model_spec(family: str) -> None:
    n_sw = constraint_layout(2, N_GRID, family).n_switches
    spec = _spec(cbnirl_model, _args(family))
    assert [s.name for s in spec.latent] == ["z", "g", "c", "m"]
    z, g, c, m = spec.latent
    slots = (("slots", 0),)
    assert (z.shape, z.event_ndim, z.plates, z.lower, z.size) == ((N_OBS,), 1, (), 0, K)
    assert (g.shape, g.event_ndim, g.plates, g.lower, g.size) == ((K,), 0, slots, 0, N_GOALS)
    assert (c.shape, c.event_ndim, c.plates, c.lower, c.size) == ((K, n_sw), 1, slots, 0, 2)
    assert (m.shape, m.plates, m.lower, m.size) == ((K,), slots, 0, N_GRID)
    assert spec.site("m") is m
    assert spec.likelihood == ("a", "moves")
    assert spec.prior == ("z", "g", "c", "m")
    assert spec.mixture == Mixture(("a", "moves"), "z", "slots", ("g", "c", "m"), K)


def test_bnirl_model_spec_without_moves() -> None:
    spec = _spec(cbnirl_model, _args("none", moves=False))
    assert [s.name for s in spec.latent] == ["z", "g"]
    assert spec.likelihood == ("a",)
    assert spec.mixture == Mixture(("a",), "z", "slots", ("g",), K)


def test_site_log_probs_keep_their_plates_and_sum_to_the_density() -> None:
    data, hyper = _args("all")
    rng = np.random.default_rng(1)
    latent = {
        "z": jnp.asarray(rng.integers(0, K, N_OBS), jnp.int32),
        "g": jnp.asarray(rng.integers(0, N_GOALS, K), jnp.int32),
        "c": jnp.asarray(rng.integers(0, 2, (K, 1)), jnp.int32),
        "m": jnp.asarray(rng.integers(0, N_GRID, K), jnp.int32),
    }
    lp, det = site_log_probs(cbnirl_model, (data, hyper), {}, latent)
    assert det == {}
    shapes = {k: jnp.shape(v) for k, v in lp.items()}
    assert shapes == {"z": (), "g": (K,), "c": (K,), "m": (K,), "a": (N_OBS,), "moves": (N_OBS,)}
    total = sum(float(jnp.sum(v)) for v in lp.values())
    want = float(log_density(cbnirl_model, (data, hyper), {}, latent)[0])
    assert total == pytest.approx(want, abs=1e-3)


def test_deterministic_sites_are_listed_and_returned() -> None:
    def model():
        k = numpyro.sample("k", dist.Categorical(logits=jnp.zeros(3)))
        numpyro.deterministic("twice", 2 * k)

    spec = _spec(model)
    assert spec.deterministic == ("twice",)
    _, det = site_log_probs(model, (), {}, {"k": jnp.asarray(2)})
    assert int(det["twice"]) == 4


def test_boolean_and_shifted_supports() -> None:
    def model():
        with numpyro.plate("p", 4):
            numpyro.sample("b", dist.Bernoulli(0.3))
        numpyro.sample("u", dist.DiscreteUniform(2, 6))

    b, u = _spec(model).latent
    assert (b.shape, b.plates, b.lower, b.size) == ((4,), (("p", 0),), 0, 2)
    assert (u.shape, u.lower, u.size) == ((), 2, 5)


def test_a_continuous_site_is_sent_to_nuts() -> None:
    def model():
        numpyro.sample("k", dist.Categorical(logits=jnp.zeros(2)))
        numpyro.sample("x", dist.Normal(0.0, 1.0))

    with pytest.raises(ModelInputError, match="'x' is continuous.*NUTS"):
        _spec(model)


def test_a_continuous_site_given_by_an_enclosing_gibbs_is_conditioned_on() -> None:
    def model():
        numpyro.sample("k", dist.Categorical(logits=jnp.zeros(2)))
        numpyro.sample("x", dist.Normal(0.0, 1.0))

    kwargs = {GIBBS_SITES_KWARG: {"x": jnp.asarray(0.5)}}
    spec = model_spec(abstract_trace(model, (), {}), kwargs)
    assert [s.name for s in spec.latent] == ["k"]
    assert spec.prior == ("k", "x") and spec.likelihood == ()


def test_an_infinite_support_is_refused() -> None:
    def model():
        numpyro.sample("n", dist.Poisson(3.0))

    with pytest.raises(ModelInputError, match="'n'.*finite support"):
        _spec(model)


def test_elements_with_different_supports_are_refused() -> None:
    def model():
        numpyro.sample("u", dist.DiscreteUniform(jnp.zeros(3), jnp.asarray([1, 2, 3])))

    with pytest.raises(ModelInputError, match="'u'.*one support"):
        _spec(model)


@pytest.mark.parametrize("case", ["vector bounds", "bound computed from an argument"])
def test_supports_computed_in_the_model_are_read(case: str) -> None:
    """Bounds the model computes with jax operations (tracers while the trace is abstract)."""

    def vector():
        numpyro.sample("u", dist.DiscreteUniform(jnp.zeros(3), jnp.full(3, 2.0)).to_event(1))

    def from_argument(n):
        numpyro.sample("u", dist.DiscreteUniform(0, n - 1))

    model, args = (vector, ()) if case == "vector bounds" else (from_argument, (jnp.asarray(3),))
    (u,) = _spec(model, args).latent
    assert (u.lower, u.size) == (0, 3)


def _mixture_model(selector: str = "z", plate: str = "slots", second: str = "z"):
    def model():
        z = numpyro.sample("z", dist.Categorical(logits=jnp.zeros(3)).expand([4]).to_event(1))
        with numpyro.plate("slots", 3):
            g = numpyro.sample("g", dist.Categorical(logits=jnp.zeros(2)))
        with numpyro.plate("empty", 3):
            numpyro.deterministic("nothing", jnp.zeros(3))
        with numpyro.plate("obs", 4):
            numpyro.sample(
                "a",
                dist.Bernoulli(logits=g[z] * 1.0),
                obs=jnp.ones(4),
                infer=slot_mixture(selector, plate),
            )
            mixture_factor("f", jnp.zeros(4), second, "slots")

    return model


def test_a_mixture_factor_is_a_declared_likelihood_site() -> None:
    spec = _spec(_mixture_model())
    assert spec.likelihood == ("a", "f")
    assert spec.mixture == Mixture(("a", "f"), "z", "slots", ("g",), 3)


@pytest.mark.parametrize(
    ("selector", "plate", "second", "message"),
    [
        ("z", "slots", "g", "one selector and plate"),
        ("w", "slots", "w", "selector site 'w' is not in the model"),
        ("z", "empty", "z", "one selector and plate"),  # the two sites' plates differ
    ],
)
def test_inconsistent_mixture_declarations_are_refused(selector, plate, second, message) -> None:
    with pytest.raises(ModelInputError, match=message):
        _spec(_mixture_model(selector, plate, second))


def test_a_mixture_over_a_plate_without_latent_sites_is_refused() -> None:
    def model():
        z = numpyro.sample("z", dist.Categorical(logits=jnp.zeros(3)).expand([4]).to_event(1))
        with numpyro.plate("obs", 4):
            numpyro.sample(
                "a", dist.Bernoulli(logits=z * 1.0), obs=jnp.ones(4), infer=slot_mixture("z", "p")
            )

    with pytest.raises(ModelInputError, match="plate 'p' has no latent discrete sites"):
        _spec(model)


def test_abstract_trace_computes_nothing() -> None:
    """The model is traced for its sites' shapes and distributions; no value is computed."""
    computed = []

    def model():
        k = numpyro.sample("k", dist.Categorical(logits=jnp.zeros(2)))
        jax.debug.callback(lambda _: computed.append(1), k)

    trace = abstract_trace(model, (), {})
    assert trace["k"]["fn"].support.is_discrete and not computed
