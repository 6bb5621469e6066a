"""Blocks of the generic kernel: the default blocks, the candidates' product order, and the
refusal of blocks that do not cover the latent sites exactly once."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest

from cbnirl.inference.generic.blocks import (
    MAX_CANDIDATES,
    Block,
    candidates,
    check_blocks,
    default_blocks,
)
from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.generic.sites import ModelSpec, SiteSpec, abstract_trace, model_spec
from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import constraint_layout
from cbnirl.models.model import Hyper, ModelData, cbnirl_model

N_OBS, N_GOALS, N_GRID, K = 4, 3, 2, 3


def _args(family: str):
    rng = np.random.default_rng(0)
    layout = constraint_layout(2, N_GRID, family)
    q = jnp.asarray(rng.random((layout.n_rows, N_GOALS, N_OBS, 4)), jnp.float32)
    data = ModelData(q, jnp.asarray(rng.integers(0, 4, N_OBS)), jnp.asarray(layout.table))
    return data, Hyper(alpha=2.0, num_slots=K)


def _spec(family: str) -> ModelSpec:
    return model_spec(abstract_trace(cbnirl_model, _args(family), {}), {})


def test_default_blocks_of_cbnirl() -> None:
    assert default_blocks(_spec("all")) == (Block(("z",)), Block(("g", "c", "m"), "slots"))
    assert default_blocks(_spec("none")) == (Block(("z",)), Block(("g",), "slots"))


def test_default_blocks_follow_the_plates() -> None:
    def model():
        with numpyro.plate("a", 2):
            numpyro.sample("x", dist.Bernoulli(0.5))
        numpyro.sample("k", dist.Categorical(logits=jnp.zeros(3)))
        with numpyro.plate("a", 2):
            numpyro.sample("y", dist.Bernoulli(0.5))
        with numpyro.plate("b", 2), numpyro.plate("c", 3):  # two plates: element by element
            numpyro.sample("w", dist.Bernoulli(0.5))

    spec = model_spec(abstract_trace(model, (), {}), {})
    assert default_blocks(spec) == (Block(("x", "y"), "a"), Block(("k",)), Block(("w",)))


@pytest.mark.parametrize("family", ["all", "subsets"])
def test_slot_candidates_in_row_major_product_order(family: str) -> None:
    """g varies slowest, then the switches (c[0] the most significant), then m."""
    spec = _spec(family)
    n_sw = spec.site("c").shape[1]
    n_slices, cands = candidates(spec, Block(("g", "c", "m"), "slots"))
    assert n_slices == K
    want = list(itertools.product(range(N_GOALS), *[range(2)] * n_sw, range(N_GRID)))
    got = [
        (int(g), *map(int, c), int(m))
        for g, c, m in zip(cands["g"], cands["c"], cands["m"], strict=True)
    ]
    assert got == want
    assert cands["c"].shape == (len(want), n_sw)


def test_selector_candidates() -> None:
    n_slices, cands = candidates(_spec("all"), Block(("z",)))
    assert n_slices == N_OBS
    np.testing.assert_array_equal(cands["z"], np.arange(K))


def test_blocks_need_sites_and_a_shared_plate() -> None:
    with pytest.raises(ModelInputError, match="at least one site"):
        Block(())
    with pytest.raises(ModelInputError, match="need the plate they share"):
        Block(("g", "c"))


@pytest.mark.parametrize(
    ("blocks", "message"),
    [
        ([Block(("z",)), Block(("g", "c"), "slots")], r"\['m'\] are in no block"),
        (
            [Block(("z",)), Block(("g", "c", "m"), "slots"), Block(("g",), "slots")],
            r"\['g'\] appear in more than one block",
        ),
        (
            [Block(("z",)), Block(("g", "c", "m", "a"), "slots")],
            r"\['a'\] are not latent discrete sites",
        ),
    ],
)
def test_blocks_must_cover_every_latent_site_once(blocks, message: str) -> None:
    with pytest.raises(ModelInputError, match=message):
        check_blocks(_spec("all"), tuple(blocks))
    # and the kernel refuses them when it starts
    with pytest.raises(ModelInputError, match=message):
        GenericGibbs(cbnirl_model, blocks=blocks).init(
            jax.random.PRNGKey(0), 0, None, _args("all"), {}
        )


def test_a_site_outside_the_blocks_plate_is_refused() -> None:
    with pytest.raises(ModelInputError, match="'z' must lie in plate 'slots'"):
        candidates(_spec("all"), Block(("z", "g"), "slots"))


def test_too_many_joint_values_are_refused() -> None:
    sites = tuple(SiteSpec(n, (2,), 0, (("p", 0),), 0, 200, "int32") for n in "xyz")
    spec = ModelSpec(sites, (), tuple("xyz"), (), None)
    assert 200**3 > MAX_CANDIDATES
    with pytest.raises(ModelInputError, match="too many to enumerate"):
        candidates(spec, Block(tuple("xyz"), "p"))
    n_slices, cands = candidates(spec, Block(("x", "y"), "p"))
    assert n_slices == 2 and cands["x"].shape == (200**2,)
