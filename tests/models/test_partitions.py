"""The truncated partition prior: its one-element conditionals against its own density, its total
mass against the process's law of the number of blocks, and its sampler's support."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cbnirl.models.errors import ModelInputError
from cbnirl.models.partitions import TruncatedPartition


def _block_count_law(n_items: int, eta: float, discount: float) -> np.ndarray:
    """``P(J = j)``, j = 0 .. N, of the Pitman-Yor (CRP at discount 0) process after N items.

    The seating recursion, independent of the EPPF: item n + 1 joins the J occupied tables with
    probability ``(n - J d) / (eta + n)`` and opens a new one with ``(eta + J d) / (eta + n)``.
    """
    law = np.zeros(n_items + 1)
    law[1] = 1.0
    for n in range(1, n_items):
        j = np.arange(n_items + 1)
        stay = law * (n - j * discount) / (eta + n)
        opened = np.zeros_like(law)
        opened[1:] = law[:-1] * (eta + j[:-1] * discount) / (eta + n)
        law = stay + opened
    return law


CASES = [
    (1, 1, 0.0),
    (1, 4, 0.3),
    (2, 2, 0.0),
    (5, 3, 0.0),
    (5, 6, 0.5),
    (9, 4, 0.25),
    (7, 1, 0.0),
]


@pytest.mark.parametrize(("n_items", "num_slots", "discount"), CASES)
def test_element_log_probs_match_log_prob(n_items: int, num_slots: int, discount: float) -> None:
    rng = np.random.default_rng(n_items * 100 + num_slots)
    eta = float(rng.uniform(0.1, 3.0))
    dist = TruncatedPartition(eta, n_items, num_slots, discount)
    element = jax.jit(dist.element_log_probs)  # the index traced, as the kernel's scan has it
    log_prob = jax.jit(dist.log_prob)
    labels = jnp.arange(num_slots)
    for _ in range(4):
        # Fresh values, often with empty slots and singleton blocks.
        value = jnp.asarray(rng.integers(0, num_slots, n_items), jnp.int32)
        for i in range(n_items):
            trials = jnp.tile(value, (num_slots, 1)).at[:, i].set(labels)
            want = np.asarray(log_prob(trials))  # (K,): the density with z_i = k, k = 0 .. K-1
            got = np.asarray(element(value, i))
            assert got.shape == (num_slots,)
            np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)


def test_log_prob_sums_to_the_mass_of_at_most_k_blocks() -> None:
    """Every labelled assignment of N <= 4 items to K <= 3 slots: the masses sum to one where K
    >= N, and otherwise to the process's probability of at most K blocks (the truncation)."""
    for n_items, num_slots in itertools.product(range(1, 5), range(1, 4)):
        zs = jnp.asarray(list(itertools.product(range(num_slots), repeat=n_items)), jnp.int32)

        @jax.jit
        def log_p(eta, discount, n_items=n_items, num_slots=num_slots, zs=zs):
            return TruncatedPartition(eta, n_items, num_slots, discount).log_prob(zs)

        for eta, discount in itertools.product([0.3, 2.0], [0.0, 0.4]):
            want = _block_count_law(n_items, eta, discount)[: num_slots + 1].sum()
            if num_slots >= n_items:
                assert want == pytest.approx(1.0)
            got = np.exp(np.asarray(log_p(eta, discount), np.float64)).sum()
            assert got == pytest.approx(want, abs=1e-5), (n_items, num_slots, eta, discount)


def test_block_count_law_is_the_known_crp_one() -> None:
    # CRP: P(J = N) = eta^(N-1) / ((eta + 1) ... (eta + N - 1)); P(J = 1) = (N-1)! / (same).
    eta, n = 0.7, 4
    rising = np.prod(eta + np.arange(1, n))
    law = _block_count_law(n, eta, 0.0)
    assert law[n] == pytest.approx(eta ** (n - 1) / rising)
    assert law[1] == pytest.approx(6.0 / rising)
    assert law.sum() == pytest.approx(1.0)


def test_samples_lie_in_the_support_and_follow_the_prior() -> None:
    n_items, num_slots, eta, discount = 3, 4, 1.5, 0.2
    dist = TruncatedPartition(eta, n_items, num_slots, discount)
    n = 40_000
    draws = np.asarray(jax.jit(lambda key: dist.sample(key, (n,)))(jax.random.PRNGKey(0)))
    assert draws.shape == (n, n_items)
    assert draws.min() >= 0 and draws.max() < num_slots
    zs = list(itertools.product(range(num_slots), repeat=n_items))
    p = np.exp(np.asarray(jax.jit(dist.log_prob)(jnp.asarray(zs, jnp.int32)), np.float64))
    index = {z: k for k, z in enumerate(zs)}
    freq = np.bincount([index[tuple(r)] for r in draws.tolist()], minlength=len(zs)) / n
    assert 0.5 * np.abs(freq - p).sum() < 0.02  # K >= N: no truncation, the exact prior


@pytest.mark.parametrize(("n_items", "num_slots"), [(0, 2), (3, 0)])
def test_bad_sizes_are_named(n_items: int, num_slots: int) -> None:
    with pytest.raises(ModelInputError, match="num_items" if n_items < 1 else "num_slots"):
        TruncatedPartition(1.0, n_items, num_slots)
