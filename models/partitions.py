"""Partition priors over labelled assignments, padded to a truncation level.

A CRP (or Pitman-Yor process) over partitions has no finite enumerable support, so the model
works with labels ``z`` in ``{0, ..., K - 1}``: a partition with ``J <= K`` blocks gets the
process's EPPF, spread evenly over its ``K! / (K - J)!`` labellings. Empty slots are the
"new partition" options of the sampler. The log density is unnormalised by the (constant) mass
of partitions with more than ``K`` blocks, which MCMC never needs.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln
from numpyro.distributions import Distribution, constraints

from cbnirl.models.errors import ModelInputError


def block_counts(z: jnp.ndarray, num_slots: int) -> jnp.ndarray:
    """Items per slot, ``(..., K)``."""
    return jax.nn.one_hot(z, num_slots, dtype=jnp.int32).sum(axis=-2)


def log_eppf(counts: jnp.ndarray, eta: float, discount: float = 0.0) -> jnp.ndarray:
    """Log EPPF of the Pitman-Yor process (``discount = 0``: the CRP) from slot counts."""
    n = counts.sum(axis=-1)
    occupied = counts > 0
    n_blocks = occupied.sum(axis=-1)
    j = jnp.arange(1, counts.shape[-1])
    # prod_{j=1}^{J-1} (eta + j d) / ((eta + 1)_{N-1}) * prod_k (1 - d)_{n_k - 1}
    new_blocks = jnp.sum(jnp.where(j < n_blocks[..., None], jnp.log(eta + j * discount), 0.0), -1)
    rising = gammaln(eta + n) - gammaln(eta + 1.0)
    within = jnp.where(occupied, gammaln(counts - discount) - gammaln(1.0 - discount), 0.0)
    return new_blocks - rising + within.sum(axis=-1)


def log_labelling(counts: jnp.ndarray) -> jnp.ndarray:
    """``log((K - J)! / K!)``: one labelling of a J-block partition among K slots."""
    k = counts.shape[-1]
    n_blocks = (counts > 0).sum(axis=-1)
    return gammaln(k - n_blocks + 1.0) - gammaln(k + 1.0)


class TruncatedPartition(Distribution):
    """Labelled partitions of ``num_items`` items into at most ``num_slots`` blocks.

    Parameters
    ----------
    eta : float
        Concentration (> 0; > -discount for Pitman-Yor).
    num_items : int
        N, the number of observations.
    num_slots : int
        K, the truncation level (>= 1).
    discount : float
        Pitman-Yor discount in [0, 1); 0 is the Chinese restaurant process.
    """

    arg_constraints = {}
    pytree_data_fields = ("eta", "discount")
    pytree_aux_fields = ("num_items", "num_slots")

    def __init__(
        self, eta: float, num_items: int, num_slots: int, discount: float = 0.0, validate_args=None
    ):
        if num_slots < 1:
            raise ModelInputError(f"num_slots (truncation level) must be >= 1, got {num_slots}")
        if num_items < 1:
            raise ModelInputError(f"num_items must be >= 1, got {num_items}")
        self.eta, self.discount = eta, discount
        self.num_items, self.num_slots = int(num_items), int(num_slots)
        super().__init__(batch_shape=(), event_shape=(self.num_items,), validate_args=validate_args)

    @constraints.dependent_property(is_discrete=True, event_dim=1)
    def support(self):
        return constraints.independent(constraints.integer_interval(0, self.num_slots - 1), 1)

    def log_prob(self, value: jnp.ndarray) -> jnp.ndarray:
        counts = block_counts(value, self.num_slots)
        return log_eppf(counts, self.eta, self.discount) + log_labelling(counts)

    def element_log_probs(self, value: jnp.ndarray, index) -> jnp.ndarray:
        """``log_prob`` of ``value`` with element ``index`` set to each label ``0 .. K - 1``,
        ``(K,)``: one element's labels given the others (what the generic Gibbs kernel asks of
        a site that offers it), in O(N + K) rather than K evaluations of :meth:`log_prob`.

        From the counts c without the element: joining an occupied block k multiplies the EPPF
        by ``c_k - d``, opening one by ``eta + J d`` and one labelling by ``1 / (K - J)``; either
        way the rising factorial gains ``eta + N - 1``.
        """
        k, d = self.num_slots, self.discount
        options = jnp.arange(k)
        if self.num_items == 1:  # no other element: every label opens the first block
            return jnp.full((k,), -jnp.log(k))
        counts = block_counts(value, k) - (options == value[index])
        occupied = counts > 0
        n_blocks = occupied.sum()
        base = log_eppf(counts, self.eta, d) + log_labelling(counts)
        join = jnp.log(jnp.maximum(counts - d, 1e-30))
        open_ = jnp.log(self.eta + n_blocks * d) - jnp.log(jnp.maximum(k - n_blocks, 1))
        return base + jnp.where(occupied, join, open_) - jnp.log(self.eta + self.num_items - 1.0)

    def sample(self, key: jax.Array, sample_shape: tuple = ()) -> jnp.ndarray:
        """Sequential seating; a new block takes a uniformly chosen empty slot.

        Where all K slots are taken, new blocks are refused (the truncation), so draws with
        more than K blocks in the untruncated process are folded into existing blocks.
        """
        keys = jax.random.split(key, max(1, math.prod(sample_shape)))
        draws = jax.vmap(self._sample_one)(keys)
        return draws.reshape(tuple(sample_shape) + (self.num_items,))

    def _sample_one(self, key: jax.Array) -> jnp.ndarray:
        k = self.num_slots

        def seat(counts, key):
            n_blocks = (counts > 0).sum()
            empty = counts == 0
            w_old = jnp.where(empty, 0.0, counts - self.discount)
            w_new = jnp.where(
                empty, (self.eta + n_blocks * self.discount) / jnp.maximum(k - n_blocks, 1), 0.0
            )
            label = jax.random.categorical(key, jnp.log(w_old + w_new))
            return counts.at[label].add(1), label

        _, z = jax.lax.scan(seat, jnp.zeros(k), jax.random.split(key, self.num_items))
        return z.astype(jnp.int32)
