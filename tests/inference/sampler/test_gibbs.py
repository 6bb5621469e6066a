"""The blocked Gibbs kernel against the NumPyro model itself, and against exact posteriors;
its split-merge moves alone and within the sweep against the same posteriors."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.infer import MCMC
from numpyro.infer.util import log_density

from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.sampler.blocks import block_theta
from cbnirl.inference.sampler.gibbs import (
    log_joint,
    loglik_table,
    make_config,
    slot_rows,
    sweep_arrays,
    theta_logits,
    z_logits,
)
from cbnirl.inference.sampler.kernel import BlockedGibbs
from cbnirl.inference.sampler.split_merge import (
    block_log_marginal,
    cell_log_prior,
    propose,
    split_merge_moves,
)
from cbnirl.models.layout import constraint_layout
from cbnirl.models.mdp import LOG_VIOLATION
from cbnirl.models.model import Hyper, ModelData, cbnirl_model

FAMILIES = {
    "cbnirl": ("all", 0.0),
    "bnirl": ("none", 0.0),
    "subsets": ("subsets", 0.0),
    "pitman-yor": ("all", 0.3),
}


def _problem(
    seed: int,
    family: str,
    n_obs: int,
    n_goals: int,
    n_grid: int,
    discount: float,
    num_slots: int,
    alpha: float = 2.0,
):
    rng = np.random.default_rng(seed)
    layout = constraint_layout(2, n_grid, family)
    q = rng.random((layout.n_rows, n_goals, n_obs, 4)).astype(np.float32)
    # Observed moves: most allowed (log T = 0 or a stochastic share), some out of their band.
    moves = np.log(rng.uniform(0.5, 1.0, (layout.n_rows, n_obs))).astype(np.float32)
    moves[1:][rng.random((layout.n_rows - 1, n_obs)) < 0.2] = LOG_VIOLATION
    data = ModelData(
        jnp.asarray(q),
        jnp.asarray(rng.integers(0, 4, n_obs)),
        jnp.asarray(layout.table),
        jnp.asarray(moves),
    )
    hyper = Hyper(alpha=alpha, eta=0.8, rho=0.4, num_slots=num_slots, discount=discount)
    return data, hyper, rng


def _random_latent(rng, cfg) -> dict:
    lat = {
        "z": jnp.asarray(rng.integers(0, cfg.num_slots, cfg.num_obs), jnp.int32),
        "g": jnp.asarray(rng.integers(0, cfg.num_goals, cfg.num_slots), jnp.int32),
    }
    if cfg.num_switches:
        lat["c"] = jnp.asarray(rng.integers(0, 2, (cfg.num_slots, cfg.num_switches)), jnp.int32)
        lat["m"] = jnp.asarray(rng.integers(0, cfg.num_grid, cfg.num_slots), jnp.int32)
    return lat


def _model_logp(data, hyper, latent) -> float:
    return float(log_density(cbnirl_model, (data, hyper), {}, latent)[0])


def _normalise(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x - np.logaddexp.reduce(x)


# The enumerated-posterior tests run both kernels: the fast one and the generic one, which reads
# every conditional from the model.
KERNELS = pytest.mark.parametrize("kernel", [BlockedGibbs, GenericGibbs], ids=["fast", "generic"])
# The generic kernel's split-merge runs take about twice the fast kernel's time (over 40 s).
KERNELS_SLOW_GENERIC = pytest.mark.parametrize(
    "kernel",
    [BlockedGibbs, pytest.param(GenericGibbs, marks=pytest.mark.slow)],
    ids=["fast", "generic"],
)


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_joint_is_the_model_density(family: str, seed: int) -> None:
    fam, discount = FAMILIES[family]
    data, hyper, rng = _problem(seed, fam, 6, 4, 3, discount, num_slots=5)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    for _ in range(5):
        lat = _random_latent(rng, cfg)
        mine = float(log_joint(lat, loglik, data.table, cfg))
        assert mine == pytest.approx(_model_logp(data, hyper, lat), abs=2e-4)


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("seed", [3, 4])
def test_z_conditionals_match_log_density(family: str, seed: int) -> None:
    fam, discount = FAMILIES[family]
    data, hyper, rng = _problem(seed, fam, 6, 4, 3, discount, num_slots=5)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    for _ in range(3):
        lat = _random_latent(rng, cfg)
        rows = slot_rows(lat, data.table)
        for i in range(cfg.num_obs):
            kernel = _normalise(z_logits(lat["z"], i, rows, lat["g"], loglik, cfg))
            exact = _normalise(
                [
                    _model_logp(data, hyper, {**lat, "z": lat["z"].at[i].set(k)})
                    for k in range(cfg.num_slots)
                ]
            )
            np.testing.assert_allclose(kernel, exact, atol=2e-4)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_theta_conditionals_match_log_density(family: str) -> None:
    fam, discount = FAMILIES[family]
    data, hyper, rng = _problem(5, fam, 5, 3, 2, discount, num_slots=3)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    lat = _random_latent(rng, cfg)
    lat["z"] = jnp.asarray([0, 0, 1, 0, 1], jnp.int32)  # slot 2 empty: its conditional is the prior
    kernel = np.asarray(theta_logits(lat["z"], loglik, data.table, cfg))  # (K, G, P, M)
    n_pat = 2**cfg.num_switches
    for k in range(cfg.num_slots):
        exact = np.zeros((cfg.num_goals, n_pat, cfg.num_grid))
        for g, p, m in itertools.product(range(cfg.num_goals), range(n_pat), range(cfg.num_grid)):
            trial = {**lat, "g": lat["g"].at[k].set(g)}
            if cfg.num_switches:
                bits = jnp.asarray([(p >> b) & 1 for b in range(cfg.num_switches)], jnp.int32)
                trial["c"] = lat["c"].at[k].set(bits)
                trial["m"] = lat["m"].at[k].set(m)
            exact[g, p, m] = _model_logp(data, hyper, trial)
        if not cfg.num_switches:
            exact = exact[:, :1, :1]
        np.testing.assert_allclose(
            _normalise(kernel[k].ravel()), _normalise(exact.ravel()), atol=2e-4
        )


def _canonical(z: np.ndarray) -> np.ndarray:
    """Relabel rows of z by order of first appearance (labels carry no meaning)."""
    out = np.empty_like(z)
    for r, row in enumerate(z):
        seen: dict[int, int] = {}
        out[r] = [seen.setdefault(int(v), len(seen)) for v in row]
    return out


def _exact_posterior(data, hyper):
    """Enumerate every labelled z and every slot parameter: exact marginals by brute force."""
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    zs = np.array(list(itertools.product(range(cfg.num_slots), repeat=cfg.num_obs)))
    n_pat = 2**cfg.num_switches
    options = np.array(
        list(itertools.product(range(cfg.num_goals), range(n_pat), range(cfg.num_grid)))
    )
    thetas = np.array(list(itertools.product(range(len(options)), repeat=cfg.num_slots)))
    opt = options[thetas]  # (T, K, 3)
    lat = {"g": jnp.asarray(opt[..., 0])}
    if cfg.num_switches:
        lat["c"] = jnp.asarray((opt[..., 1:2] >> np.arange(cfg.num_switches)) & 1)
        lat["m"] = jnp.asarray(opt[..., 2])

    def lj(z, th):
        return log_joint({"z": z, **th}, loglik, data.table, cfg)

    grid = jax.vmap(lambda z: jax.vmap(lambda th: lj(z, th))(lat))(jnp.asarray(zs))  # (Z, T)
    grid = np.asarray(grid, np.float64)
    post = np.exp(grid - np.logaddexp.reduce(grid.ravel()))
    # Label-invariant summaries: the partition, and obs 0's (subgoal, constraint row).
    parts = [tuple(r) for r in _canonical(zs)]
    p_part: dict = {}
    for key, mass in zip(parts, post.sum(axis=1), strict=True):
        p_part[key] = p_part.get(key, 0.0) + mass
    rows = np.asarray(jax.vmap(lambda th: slot_rows(th, data.table))(lat))  # (T, K)
    g0 = opt[:, :, 0][:, zs[:, 0]].T  # (Z, T)
    r0 = rows[:, zs[:, 0]].T
    p_obs0: dict = {}
    for key, mass in zip(zip(g0.ravel(), r0.ravel(), strict=True), post.ravel(), strict=True):
        p_obs0[key] = p_obs0.get(key, 0.0) + mass
    return p_part, p_obs0


def _sampled_marginals(mcmc: MCMC, data) -> tuple[dict, dict]:
    """The draws' frequencies of the same summaries as :func:`_exact_posterior`."""
    s = {k: np.asarray(v) for k, v in mcmc.get_samples().items()}
    z = s["z"]
    q_part: dict = {}
    for key in map(tuple, _canonical(z)):
        q_part[key] = q_part.get(key, 0.0) + 1.0 / len(z)
    rows = np.asarray(
        jax.vmap(lambda th: slot_rows(th, data.table))(
            {k: jnp.asarray(v) for k, v in s.items() if k != "z"}
        )
    )
    idx = np.arange(len(z))
    q_obs0: dict = {}
    for key in zip(s["g"][idx, z[:, 0]], rows[idx, z[:, 0]], strict=True):
        q_obs0[key] = q_obs0.get(key, 0.0) + 1.0 / len(z)
    return q_part, q_obs0


def _tv(p: dict, q: dict) -> float:
    keys = set(p) | set(q)
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in keys)


@KERNELS
@pytest.mark.parametrize("family", ["cbnirl", "bnirl", "pitman-yor", "subsets"])
def test_sampler_matches_exact_posterior(family: str, kernel: type) -> None:
    fam, discount = FAMILIES[family]
    n_grid = 1 if family == "subsets" else 2
    data, hyper, _ = _problem(7, fam, 4, 2, n_grid, discount, num_slots=3, alpha=3.0)
    p_part, p_obs0 = _exact_posterior(data, hyper)
    mcmc = MCMC(
        kernel(cbnirl_model),
        num_warmup=500,
        num_samples=15_000,
        num_chains=2,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(11), data, hyper)
    q_part, q_obs0 = _sampled_marginals(mcmc, data)
    # 0.02 separates the correct kernel (total variation about 0.007) from one whose CRP counts
    # include z_i itself (about 0.04).
    assert _tv(p_part, q_part) < 0.02
    assert _tv(p_obs0, q_obs0) < 0.02


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_block_theta_draws_follow_its_conditional(family: str) -> None:
    """Block 2 draws (pattern, m) from its marginal, then g: the pair is the exact joint."""
    fam, discount = FAMILIES[family]
    data, hyper, rng = _problem(8, fam, 5, 3, 2, discount, num_slots=3)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    arrays = sweep_arrays(loglik, data.table, cfg)
    z = jnp.asarray([0, 0, 1, 0, 1], jnp.int32)
    exact = np.asarray(theta_logits(z, loglik, data.table, cfg))  # (K, G, P, M)
    exact = np.exp(
        exact - np.logaddexp.reduce(exact.reshape(cfg.num_slots, -1), axis=1)[:, None, None, None]
    )
    n = 200_000
    u = jax.random.uniform(jax.random.PRNGKey(3), (n, 2, cfg.num_slots))
    draw = jax.vmap(lambda uu: block_theta(z, arrays, cfg, uu, 1.0)[0])(u)
    pattern = (
        (np.asarray(draw["c"]) * 2 ** np.arange(cfg.num_switches)).sum(-1)
        if (cfg.num_switches)
        else np.zeros((n, cfg.num_slots), int)
    )
    m = np.asarray(draw["m"]) if cfg.num_switches else np.zeros((n, cfg.num_slots), int)
    g = np.asarray(draw["g"])
    for k in range(cfg.num_slots):
        freq = np.zeros_like(exact[k])
        np.add.at(freq, (g[:, k], pattern[:, k], m[:, k]), 1.0 / n)
        if not cfg.num_switches:
            freq, want = freq[:, :1, :1], exact[k][:, :1, :1] / exact[k][:, :1, :1].sum()
        else:
            want = exact[k]
        assert 0.5 * np.abs(freq - want).sum() < 0.01


@KERNELS
@pytest.mark.parametrize("family", ["cbnirl", "subsets"])
def test_tempered_sampler_matches_exact_posterior(family: str, kernel: type) -> None:
    """Parallel tempering (likelihood powers 1, 0.5, 0.2) leaves replica 0 on the posterior."""
    fam, discount = FAMILIES[family]
    n_grid = 1 if family == "subsets" else 2
    data, hyper, _ = _problem(7, fam, 4, 2, n_grid, discount, num_slots=3, alpha=3.0)
    p_part, p_obs0 = _exact_posterior(data, hyper)
    mcmc = MCMC(
        kernel(cbnirl_model, betas=(1.0, 0.5, 0.2)),
        num_warmup=500,
        num_samples=15_000,
        num_chains=2,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(12), data, hyper)
    q_part, q_obs0 = _sampled_marginals(mcmc, data)
    assert _tv(p_part, q_part) < 0.02
    assert _tv(p_obs0, q_obs0) < 0.02
    swaps = np.asarray(mcmc.last_state.swaps)
    assert (swaps > 0).all(), swaps  # the replicas do exchange states


def test_swaps_follow_the_metropolis_rule() -> None:
    from cbnirl.inference.sampler.tempering import swap_permutation

    lik = jnp.asarray([-10.0, -5.0, -20.0, -1.0])
    betas = jnp.asarray([1.0, 0.5, 0.25, 0.1])
    # Even pairs (0,1) and (2,3): (0,1) has log ratio 0.5 * 5 > 0: always; (2,3): 0.15 * 19 > 0.
    perm, acc = swap_permutation(lik, betas, 0, jnp.full(3, 0.999))
    np.testing.assert_array_equal(np.asarray(perm), [1, 0, 3, 2])
    np.testing.assert_array_equal(np.asarray(acc), [True, False, True])
    # Odd pair (1,2): log ratio 0.25 * (-15) = -3.75: accepted only if log u < -3.75.
    perm, acc = swap_permutation(lik, betas, 1, jnp.asarray([0.5, 0.03, 0.5]))
    np.testing.assert_array_equal(np.asarray(perm), [0, 1, 2, 3])
    perm, acc = swap_permutation(lik, betas, 1, jnp.asarray([0.5, 0.02, 0.5]))
    np.testing.assert_array_equal(np.asarray(perm), [0, 2, 1, 3])


# --- split-merge moves (cbnirl.inference.sampler.split_merge)
# ------------------------------------------


def _tiny(family: str, seed: int = 7):
    fam, discount = FAMILIES[family]
    n_grid = 1 if family == "subsets" else 2
    return _problem(seed, fam, 4, 2, n_grid, discount, num_slots=3, alpha=3.0)


def test_block_marginal_sums_the_parameters_out() -> None:
    data, hyper, _ = _tiny("cbnirl")
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    arrays = sweep_arrays(loglik, data.table, cfg)
    members = np.array([0, 2, 3])
    score = np.asarray(arrays.by_obs)[members].sum(0)
    # Brute force over (g, pattern, m) with the model's priors.
    n_pat, n_grid = np.asarray(data.table).shape
    terms = []
    for pattern in range(n_pat):
        on = bin(pattern).count("1")
        log_c = on * np.log(hyper.rho) + (cfg.num_switches - on) * np.log1p(-hyper.rho)
        for m in range(n_grid):
            row = int(np.asarray(data.table)[pattern, m])
            for g in range(cfg.num_goals):
                cell = row * cfg.num_goals + g
                terms.append(log_c - np.log(n_grid) - np.log(cfg.num_goals) + score[cell])
    want = np.logaddexp.reduce(np.array(terms, np.float64))
    got = float(block_log_marginal(jnp.asarray(score), cell_log_prior(arrays, cfg), 1.0, 1.0))
    assert got == pytest.approx(want, abs=1e-4)


def _moves_only(data, hyper, n_draws: int, seed: int, lik_beta: float = 1.0):
    """A chain of split-merge moves and Block 2 alone: exact only if the move is."""
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    arrays = sweep_arrays(loglik, data.table, cfg)

    def sweep(z, key):
        k_sm, k_th = jax.random.split(key)
        z, n_acc = split_merge_moves(z, k_sm, arrays, cfg, 1, lik_beta)
        latent, _, _ = block_theta(z, arrays, cfg, jax.random.uniform(k_th, (2, cfg.num_slots)),
                                   1.0, lik_beta)  # fmt: skip
        return z, (latent, n_acc)

    z0 = jnp.zeros(cfg.num_obs, jnp.int32)
    keys = jax.random.split(jax.random.PRNGKey(seed), n_draws)
    _, (latent, accepted) = jax.lax.scan(sweep, z0, keys)
    return {k: np.asarray(v) for k, v in latent.items()}, np.asarray(accepted)


class _Draws:
    """What :func:`_sampled_marginals` reads of an MCMC."""

    def __init__(self, samples: dict) -> None:
        self.samples = samples

    def get_samples(self) -> dict:
        return self.samples


@pytest.mark.parametrize("family", ["cbnirl", "bnirl", "pitman-yor", "subsets"])
def test_split_merge_alone_samples_the_exact_posterior(family: str) -> None:
    data, hyper, _ = _tiny(family)
    p_part, p_obs0 = _exact_posterior(data, hyper)
    samples, accepted = _moves_only(data, hyper, 60_000, seed=3)
    samples = {k: v[2000:] for k, v in samples.items()}
    q_part, q_obs0 = _sampled_marginals(_Draws(samples), data)
    # Single-site moves never run here: the partitions' frequencies are the move's alone.
    assert 0.05 < accepted.mean() < 0.95
    assert _tv(p_part, q_part) < 0.02
    assert _tv(p_obs0, q_obs0) < 0.02


@KERNELS_SLOW_GENERIC
@pytest.mark.parametrize("family", ["cbnirl", "subsets"])
def test_gibbs_with_split_merge_samples_the_exact_posterior(family: str, kernel: type) -> None:
    data, hyper, _ = _tiny(family)
    p_part, p_obs0 = _exact_posterior(data, hyper)
    # Tempered: the moves on every replica (the default), and on the posterior's only.
    for betas, on in ((None, None), ((1.0, 0.5, 0.2), None), ((1.0, 0.5, 0.2), 1)):
        sampler = kernel(cbnirl_model, betas=betas, split_merge=2, split_merge_replicas=on)
        mcmc = MCMC(sampler, num_warmup=500, num_samples=15_000, num_chains=2,
                    chain_method="vectorized", progress_bar=False)  # fmt: skip
        mcmc.run(jax.random.PRNGKey(13), data, hyper)
        q_part, q_obs0 = _sampled_marginals(mcmc, data)
        assert _tv(p_part, q_part) < 0.02, (betas, on)
        assert _tv(p_obs0, q_obs0) < 0.02, (betas, on)


def test_split_merge_runs_on_the_coldest_replicas_only() -> None:
    """A tempered sweep is each replica's own sweep (Block 1, moves, Block 2) at its power:
    with the moves on the coldest n replicas, those are ``step(split_merge=...)`` and the rest
    ``step(split_merge=0)``, then the swaps."""
    from cbnirl.inference.sampler.gibbs import init_state, step
    from cbnirl.inference.sampler.tempering import tempered_state, tempered_step

    data, hyper, _ = _problem(5, "all", 9, 3, 2, 0.0, num_slots=5, alpha=3.0)
    cfg = make_config(data, hyper)
    loglik = loglik_table(data, hyper.alpha)
    arrays = sweep_arrays(loglik, data.table, cfg)
    betas = jnp.asarray([1.0, 0.5, 0.25, 0.1], jnp.float32)
    rng = np.random.default_rng(0)
    reps = []
    for r in range(4):
        latent = {
            "z": rng.integers(0, 5, cfg.num_obs),
            "g": rng.integers(0, 3, 5),
            "c": rng.integers(0, 2, (5, cfg.num_switches)),
            "m": rng.integers(0, 2, 5),
        }
        reps.append(init_state(latent, loglik, data.table, cfg, jax.random.PRNGKey(r)))
    state = tempered_state(jax.tree.map(lambda *x: jnp.stack(x), *reps), jax.random.PRNGKey(9))
    # The swaps then permute the replicas' states: undo that with the pairs they accepted.
    one = jax.jit(step, static_argnames=("cfg", "anneal", "split_merge"))
    tempered = jax.jit(
        tempered_step, static_argnames=("cfg", "split_merge", "split_merge_replicas")
    )
    for on in (1, 2, None):  # None: all four
        n = 4 if on is None else on
        want = [one(rep, arrays, cfg, None, betas[r], 3 if r < n else 0)
                for r, rep in enumerate(reps)]  # fmt: skip
        got = tempered(state, arrays, cfg, betas, split_merge=3, split_merge_replicas=on)
        got_z = np.asarray(got.replicas.latent["z"])
        want_z = [np.asarray(w.latent["z"]) for w in want]
        want_lj = np.array([float(w.log_joint) for w in want])
        moved = np.asarray(got.swaps - state.swaps)  # pairs swapped this sweep
        perm = np.arange(4)
        for pair in np.flatnonzero(moved):
            perm[[pair, pair + 1]] = perm[[pair + 1, pair]]
        for r in range(4):
            np.testing.assert_array_equal(got_z[r], want_z[perm[r]], err_msg=f"{on} {r}")
        np.testing.assert_allclose(np.asarray(got.replicas.log_joint), want_lj[perm], rtol=1e-5)
    # The moves do change the hot replicas' sweeps here, so the test tells n apart.
    differ = [
        not np.array_equal(
            np.asarray(one(rep, arrays, cfg, None, betas[r], 3).latent["z"]),
            np.asarray(one(rep, arrays, cfg, None, betas[r], 0).latent["z"]),
        )
        for r, rep in enumerate(reps)
    ]
    assert all(differ[1:]), differ


def test_a_split_is_refused_when_no_slot_is_free() -> None:
    data, hyper, _ = _tiny("cbnirl")
    cfg = make_config(data, hyper)
    arrays = sweep_arrays(loglik_table(data, hyper.alpha), data.table, cfg)
    z = jnp.asarray([0, 1, 2, 2], jnp.int32)  # three slots, all occupied
    for seed in range(40):
        prop = propose(z, jax.random.PRNGKey(seed), arrays, cfg)
        if bool(prop.split):
            assert float(prop.log_accept) == -np.inf
        else:
            assert np.isfinite(float(prop.log_accept))
            assert len(set(np.asarray(prop.z).tolist())) == 2


def test_split_merge_frees_a_chain_stuck_in_a_merged_mode() -> None:
    # Two subtasks of 6 observations each: goal 0 explains the first half, goal 1 the second
    # (log-likelihood 0 each), goal 2 both halves at -3 each. The split is worth e^11 more
    # than the merge at goal 2, but one observation alone gains 3 and pays the CRP's
    # eta = 1e-6 for a new block: single-site moves stay merged.
    n_half = 6
    q = np.zeros((1, 3, 2 * n_half, 2), np.float32)
    q[0, 0, :n_half] = q[0, 1, n_half:] = (10.0, 0.0)  # its own goal: action 0, surely
    q[0, 0, n_half:] = q[0, 1, :n_half] = (0.0, 10.0)
    q[0, 2] = (-2.95, 0.0)  # the compromise: log p(action 0) = -3
    data = ModelData(jnp.asarray(q), jnp.zeros(2 * n_half, jnp.int32),
                     jnp.zeros((1, 1), jnp.int32), None)  # fmt: skip
    hyper = Hyper(alpha=1.0, eta=1e-6, rho=0.5, num_slots=4, discount=0.0)
    merged = {"z": jnp.zeros(2 * n_half, jnp.int32), "g": jnp.full(4, 2, jnp.int32)}
    blocks = {}
    for moves in (0, 1):
        mcmc = MCMC(BlockedGibbs(cbnirl_model, split_merge=moves), num_warmup=0, num_samples=300,
                    num_chains=1, progress_bar=False)  # fmt: skip
        mcmc.run(jax.random.PRNGKey(0), data, hyper, init_params=merged)
        z = np.asarray(mcmc.get_samples()["z"])
        blocks[moves] = np.array([len(set(row)) for row in _canonical(z).tolist()])
    assert (blocks[0] == 1).all()  # single-site Gibbs never leaves the merged state
    assert (blocks[1][100:] == 2).mean() > 0.9  # the split is found and kept
