"""The fast kernel is a specialisation of the generic one: on the same states both give the same
conditionals for every block (plain and tempered), the same prior for fresh slot parameters,
the same split-merge proposals and acceptance ratios, and the same densities; and the registry
picks between them."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest

from cbnirl.inference.generic.blocks import Block
from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.generic.program import Program
from cbnirl.inference.generic.split_merge import partition_log_prior, slot_log_prior
from cbnirl.inference.generic.step import GenericKernelState
from cbnirl.inference.generic.sweep import block_context, evaluate, slice_logits
from cbnirl.inference.kernels import FAST_KERNELS, make_kernel, resolve_kernel
from cbnirl.inference.sampler.blocks import theta_logits, z_logits
from cbnirl.inference.sampler.draws import _COMPARE_ALL_ROWS, prior_cells
from cbnirl.inference.sampler.kernel import BlockedGibbs
from cbnirl.inference.sampler.split_merge import _log_prior as fast_partition_log_prior
from cbnirl.inference.sampler.split_merge import (
    block_log_marginal,
    cell_log_prior,
    propose,
    propose_from,
)
from cbnirl.inference.sampler.state import (
    GibbsConfig,
    SweepArrays,
    log_joint,
    loglik_table,
    make_config,
    slot_rows,
    sweep_arrays,
)
from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import constraint_layout
from cbnirl.models.mdp import LOG_VIOLATION
from cbnirl.models.model import Hyper, ModelData, cbnirl_model, switch_pattern


class Case(NamedTuple):
    family: str
    n_features: int
    n_grid: int
    n_goals: int
    n_obs: int
    num_slots: int
    discount: float = 0.0


CASES = {
    "all": Case("all", 2, 3, 4, 6, 4),
    "none": Case("none", 2, 3, 4, 6, 4),
    "subsets": Case("subsets", 2, 3, 3, 6, 4),
    "pitman-yor": Case("all", 2, 3, 4, 6, 4, 0.3),
    # 1 + 7 * 10 = 71 Q-table rows: the fast kernel's fresh rows come from its bisection branch
    "subsets-71-rows": Case("subsets", 3, 10, 2, 5, 3),
}


def _problem(case: Case, seed: int = 0) -> tuple[ModelData, Hyper]:
    rng = np.random.default_rng(seed)
    family = "all" if case.family == "none" else case.family
    layout = constraint_layout(case.n_features, case.n_grid, family)
    q = rng.random((layout.n_rows, case.n_goals, case.n_obs, 4)).astype(np.float32)
    # Observed moves: most allowed, some out of their band (the floor).
    moves = np.log(rng.uniform(0.5, 1.0, (layout.n_rows, case.n_obs))).astype(np.float32)
    moves[1:][rng.random((layout.n_rows - 1, case.n_obs)) < 0.2] = LOG_VIOLATION
    table = layout.table
    if case.family == "none":  # BN-IRL reads row 0 of any tables (cbnirl.inference.sampler.fit)
        q, moves, table = q[:1], moves[:1], np.zeros((1, 1), np.int32)
    data = ModelData(
        jnp.asarray(q),
        jnp.asarray(rng.integers(0, 4, case.n_obs)),
        jnp.asarray(table),
        jnp.asarray(moves),
    )
    hyper = Hyper(alpha=3.0, eta=0.8, rho=0.4, num_slots=case.num_slots, discount=case.discount)
    return data, hyper


class Setup(NamedTuple):
    data: ModelData
    hyper: Hyper
    prog: Program
    state: GenericKernelState
    cfg: GibbsConfig
    loglik: jnp.ndarray  # (C, G, N)
    arrays: SweepArrays


@functools.cache
def _setup(name: str) -> Setup:
    data, hyper = _problem(CASES[name])
    # The slot prior the kernel's split-merge moves use (GenericGibbs(..., split_merge=1) holds
    # it in its state, test_the_kernel_state_holds_the_slot_prior), computed once.
    kernel = GenericGibbs(cbnirl_model)
    state = kernel.init(jax.random.PRNGKey(0), 0, None, (data, hyper), {})
    slot_prior = jax.jit(functools.partial(slot_log_prior, kernel.program))(state.latent)
    state = state._replace(slot_prior=slot_prior)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    return Setup(
        data, hyper, kernel.program, state, cfg, loglik, sweep_arrays(loglik, data.table, cfg)
    )


def test_the_kernel_state_holds_the_slot_prior() -> None:
    setup = _setup("subsets")
    kernel = GenericGibbs(cbnirl_model, split_merge=1)
    state = kernel.init(jax.random.PRNGKey(1), 0, None, (setup.data, setup.hyper), {})
    np.testing.assert_allclose(
        np.asarray(state.slot_prior), np.asarray(setup.state.slot_prior), atol=1e-6
    )
    # normalised, and the model's: uniform subgoal and mean index, switches Bernoulli(rho)
    c = np.asarray(kernel.program.space.joint["c"])
    on = c.sum(axis=1)
    rho, n_sw = setup.hyper.rho, c.shape[1]
    want = on * np.log(rho) + (n_sw - on) * np.log1p(-rho)
    want = want - np.log(setup.cfg.num_goals * setup.cfg.num_grid)
    np.testing.assert_allclose(np.asarray(state.slot_prior), want, atol=1e-5)


def _random_latent(rng: np.random.Generator, setup: Setup, empty: int = 0) -> dict:
    """Fresh latent values of every site; ``empty`` slots left without members."""
    lat = {}
    for site in setup.prog.spec.latent:
        value = rng.integers(site.lower, site.lower + site.size, site.shape)
        if site.name == "z":
            value = rng.integers(0, setup.cfg.num_slots - empty, site.shape)
        lat[site.name] = jnp.asarray(value, site.dtype)
    return lat


def _plan(setup: Setup, role: str) -> int:
    return next(b for b, p in enumerate(setup.prog.plans) if p.role == role)


@functools.cache
def _generic_logits_fn(name: str, role: str):
    """Every slice's generic conditional of the block with ``role``, ``(slices, C)``."""
    setup = _setup(name)
    b = _plan(setup, role)
    prog, plan, state = setup.prog, setup.prog.plans[b], setup.state

    @jax.jit
    def fn(latent, beta):
        shared = block_context(prog, plan, latent, state.table)
        return jax.vmap(
            lambda j: slice_logits(
                prog, plan, latent, j, state.table, state.statics[b], shared, beta, 1.0
            )
        )(jnp.arange(plan.n_slices))

    return fn


def _normalised(logits) -> np.ndarray:
    x = np.asarray(logits, np.float64)
    return x - np.logaddexp.reduce(x, axis=-1, keepdims=True)


def _assert_same_distribution(got, want, err_msg: str = "") -> None:
    """Same normalised log-probabilities: to 1e-5 where the probability is not negligible, and
    the same (negligible) probabilities elsewhere."""
    got, want = _normalised(got), _normalised(want)
    np.testing.assert_allclose(np.exp(got), np.exp(want), rtol=0, atol=1e-6, err_msg=err_msg)
    visible = want > -30.0
    np.testing.assert_allclose(got[visible], want[visible], atol=1e-5, err_msg=err_msg)


BETAS = [1.0, 0.4]  # 0.4: a tempered replica (likelihood to that power)


@pytest.mark.parametrize("beta", BETAS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_z_conditionals_agree(name: str, beta: float) -> None:
    setup = _setup(name)
    generic = _generic_logits_fn(name, "selector")
    fast = jax.jit(
        lambda z, rows, g, beta: jax.vmap(
            lambda i: z_logits(z, i, rows, g, setup.loglik, setup.cfg, beta)
        )(jnp.arange(setup.cfg.num_obs))
    )
    rng = np.random.default_rng(1)
    for trial in range(4):
        lat = _random_latent(rng, setup, empty=trial % 2)
        rows = slot_rows(lat, setup.data.table)
        got = generic(lat, beta)  # (N, K)
        want = fast(lat["z"], rows, lat["g"], beta)
        _assert_same_distribution(got, want, f"{name} trial {trial}")


def _fast_slot_index(setup: Setup) -> tuple[np.ndarray, ...]:
    """Each generic slot candidate's entry ``(g, pattern, m)`` of ``theta_logits``."""
    cands = setup.prog.plans[_plan(setup, "slots")].candidates
    g = np.asarray(cands["g"])
    if "c" not in cands:
        return g, np.zeros_like(g), np.zeros_like(g)
    return g, np.asarray(switch_pattern(jnp.asarray(cands["c"]))), np.asarray(cands["m"])


@pytest.mark.parametrize("beta", BETAS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_slot_conditionals_agree(name: str, beta: float) -> None:
    setup = _setup(name)
    generic = _generic_logits_fn(name, "slots")
    fast = jax.jit(lambda z, beta: theta_logits(z, setup.loglik, setup.data.table, setup.cfg, beta))
    g, pattern, m = _fast_slot_index(setup)
    rng = np.random.default_rng(2)
    for trial in range(3):
        lat = _random_latent(rng, setup, empty=trial % 2)  # an empty slot: the prior
        got = np.asarray(generic(lat, beta))  # (K, C)
        want = np.asarray(fast(lat["z"], beta))[:, g, pattern, m]  # (K, C)
        _assert_same_distribution(got, want, f"{name} trial {trial}")


@pytest.mark.parametrize("name", sorted(CASES))
def test_densities_agree(name: str) -> None:
    """The log joint and log likelihood each kernel carries (what tempering's swaps read)."""
    setup = _setup(name)
    rng = np.random.default_rng(3)
    ev = jax.jit(lambda lat: evaluate(setup.prog, lat))
    for _ in range(3):
        lat = _random_latent(rng, setup)
        joint, lik, occupied = ev(lat)
        want = log_joint(lat, setup.loglik, setup.data.table, setup.cfg)
        assert float(joint) == pytest.approx(float(want), abs=1e-3)
        rows = slot_rows(lat, setup.data.table)
        want_lik = setup.loglik[rows[lat["z"]], lat["g"][lat["z"]], jnp.arange(setup.cfg.num_obs)]
        assert float(lik) == pytest.approx(float(want_lik.sum()), abs=1e-3)
        assert int(occupied) == len(set(np.asarray(lat["z"]).tolist()))


def _cells(setup: Setup) -> np.ndarray:
    """The fast kernel's cell ``row * G + g`` of every generic slot value."""
    space = setup.prog.space
    joint = {k: jnp.asarray(v) for k, v in space.joint.items()}
    rows = slot_rows(joint, setup.data.table) if "c" in joint else jnp.zeros_like(joint["g"])
    return np.asarray(rows * setup.cfg.num_goals + joint["g"])


def _slot_prior_by_cell(setup: Setup) -> np.ndarray:
    n_cells = setup.arrays.by_obs.shape[1]
    p = np.exp(np.asarray(setup.state.slot_prior, np.float64))
    return np.bincount(_cells(setup), weights=p, minlength=n_cells)


@pytest.mark.parametrize("name", ["all", "subsets", "subsets-71-rows"])
def test_fresh_slot_parameters_follow_the_generic_slot_prior(name: str) -> None:
    """The fast kernel offers z_i empty slots with parameters drawn by :func:`prior_cells`
    (compare-all below 65 rows, bisection above): their law is the model's slot prior."""
    setup = _setup(name)
    n_rows = setup.loglik.shape[0]
    assert (n_rows > _COMPARE_ALL_ROWS) == (name == "subsets-71-rows")
    want = _slot_prior_by_cell(setup)
    np.testing.assert_allclose(
        np.exp(np.asarray(cell_log_prior(setup.arrays, setup.cfg), np.float64)), want, atol=1e-6
    )
    n = 400_000
    bits = jax.random.bits(jax.random.PRNGKey(4), (n,), jnp.uint32)
    cells = np.asarray(jax.jit(lambda b: prior_cells(b, setup.arrays, setup.cfg))(bits))
    freq = np.bincount(cells, minlength=len(want)) / n
    # 400k draws over at most 142 cells: sampling noise in total variation is about 0.007
    assert 0.5 * np.abs(freq - want).sum() < 0.015


@functools.cache
def _propose_fns(name: str):
    """Both kernels' proposals from one state and key (the powers traced: one compile each)."""
    setup = _setup(name)
    state, prog, k = setup.state, setup.prog, setup.cfg.num_slots

    @jax.jit
    def fast(z, key, beta, inv_t=1.0):
        return propose(z, key, setup.arrays, setup.cfg, beta, inv_t)

    @jax.jit
    def generic(latent, key, beta, inv_t=1.0):
        return propose_from(
            latent["z"],
            key,
            state.table.T,
            state.slot_prior,
            lambda x: partition_log_prior(prog, latent, x),
            k,
            beta,
            inv_t,
        )

    return fast, generic


@pytest.mark.parametrize("beta", BETAS)
@pytest.mark.parametrize("name", ["all", "subsets-71-rows", "pitman-yor"])
def test_split_merge_proposals_agree(name: str, beta: float) -> None:
    setup = _setup(name)
    fast, generic = _propose_fns(name)
    rng = np.random.default_rng(5)
    keys = jax.random.split(jax.random.PRNGKey(6), 40)
    n_split = n_merge = 0
    for trial in range(4):
        # every slot occupied (splits refused), and with free slots
        lat = _random_latent(rng, setup, empty=trial % 3)
        for key in keys:
            want, got = fast(lat["z"], key, beta), generic(lat, key, beta)
            msg = f"{name} trial {trial} key {np.asarray(key)}"
            assert bool(got.split) == bool(want.split), msg
            np.testing.assert_array_equal(np.asarray(got.z), np.asarray(want.z), err_msg=msg)
            np.testing.assert_allclose(
                float(got.log_accept), float(want.log_accept), rtol=1e-5, atol=1e-3, err_msg=msg
            )
            finite = np.isfinite(float(want.log_accept))
            n_split += bool(want.split) and finite
            n_merge += not bool(want.split)
    assert n_split > 10 and n_merge > 10, (n_split, n_merge)


@pytest.mark.parametrize("beta", BETAS)
@pytest.mark.parametrize("name", ["all", "none", "subsets", "subsets-71-rows"])
def test_block_marginals_agree(name: str, beta: float) -> None:
    setup = _setup(name)
    rng = np.random.default_rng(7)
    fast_obs, generic_obs = np.asarray(setup.arrays.by_obs), np.asarray(setup.state.table).T
    log_w = cell_log_prior(setup.arrays, setup.cfg)
    for _ in range(5):
        members = rng.choice(setup.cfg.num_obs, rng.integers(1, setup.cfg.num_obs + 1), False)
        want = block_log_marginal(jnp.asarray(fast_obs[members].sum(0)), log_w, beta, 1.0)
        got = block_log_marginal(
            jnp.asarray(generic_obs[members].sum(0)), setup.state.slot_prior, beta, 1.0
        )
        assert float(got) == pytest.approx(float(want), rel=1e-5, abs=1e-4), members


def test_annealed_split_merge_proposals_agree() -> None:
    """Annealing (inv_t = 0.5): a block's marginal is ``sum_theta (w_theta e^score)^inv_t``
    over every slot value theta = (g, c, m), the target whose conditionals both kernels' Gibbs
    blocks draw from; the fast kernel's cells, which gather the values that share a Q-table row,
    carry that sum's weights."""
    setup = _setup("all")
    fast, generic = _propose_fns("all")
    lat = _random_latent(np.random.default_rng(9), setup, empty=1)
    members = np.arange(3)
    want = block_log_marginal(
        jnp.asarray(setup.state.table).T[members].sum(0), setup.state.slot_prior, 1.0, 0.5
    )
    got = block_log_marginal(
        setup.arrays.by_obs[members].sum(0), cell_log_prior(setup.arrays, setup.cfg, 0.5), 1.0, 0.5
    )
    assert float(got) == pytest.approx(float(want), rel=1e-5, abs=1e-4)
    for seed in range(5):
        key = jax.random.PRNGKey(seed)
        want, got = generic(lat, key, 1.0, 0.5), fast(lat["z"], key, 1.0, 0.5)
        assert float(got.log_accept) == pytest.approx(float(want.log_accept), rel=1e-5, abs=1e-3)


@pytest.mark.parametrize("name", ["all", "pitman-yor"])
def test_partition_priors_agree(name: str) -> None:
    setup = _setup(name)
    rng = np.random.default_rng(8)
    lat = _random_latent(rng, setup)
    for _ in range(5):
        z = jnp.asarray(rng.integers(0, setup.cfg.num_slots, setup.cfg.num_obs), jnp.int32)
        want = float(fast_partition_log_prior(z, setup.cfg))
        assert float(partition_log_prior(setup.prog, lat, z)) == pytest.approx(want, abs=1e-5)


# --- the registry (cbnirl.inference.kernels)


def _other_model(data: ModelData, hyper: Hyper) -> None:
    numpyro.sample("k", dist.Categorical(logits=jnp.zeros(2)))


def test_auto_picks_the_fast_kernel_for_its_model_only() -> None:
    assert FAST_KERNELS[cbnirl_model] is BlockedGibbs
    assert resolve_kernel("auto", cbnirl_model) == "fast"
    assert resolve_kernel("auto", _other_model) == "generic"
    # blocks of its own: only the generic kernel reads them
    blocks = (Block(("z",)), Block(("g",), "slots"), Block(("c", "m"), "slots"))
    assert resolve_kernel("auto", cbnirl_model, blocks) == "generic"
    assert resolve_kernel("generic", cbnirl_model) == "generic"
    assert resolve_kernel("fast", cbnirl_model) == "fast"


def test_fast_on_an_unregistered_model_says_why() -> None:
    with pytest.raises(ModelInputError, match="'_other_model' has no fast kernel.*generic"):
        resolve_kernel("fast", _other_model)
    blocks = (Block(("z",)), Block(("g", "c", "m"), "slots"))
    with pytest.raises(ModelInputError, match="'cbnirl_model' declares its own blocks"):
        resolve_kernel("fast", cbnirl_model, blocks)
    with pytest.raises(ModelInputError, match=r"kernel: expected one of .*'quick'"):
        resolve_kernel("quick", cbnirl_model)


def test_make_kernel_builds_the_named_kernel() -> None:
    fast = make_kernel("fast", cbnirl_model, split_merge=2)
    assert isinstance(fast, BlockedGibbs) and fast.split_merge == 2
    blocks = (Block(("z",)), Block(("g", "c", "m"), "slots"))
    generic = make_kernel("generic", cbnirl_model, blocks, betas=(1.0, 0.5))
    assert isinstance(generic, GenericGibbs)
    assert generic.blocks == blocks and generic.betas == (1.0, 0.5)
