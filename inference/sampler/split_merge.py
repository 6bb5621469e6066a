"""Split-merge moves for the partition of the blocked Gibbs sampler
(:mod:`cbnirl.inference.sampler.gibbs`).

Single-site Gibbs moves one observation at a time, so two subtasks merged into one partition
separate only by passing through states where part of the demonstration sits in the wrong
partition: with the arm's sharp likelihood (alpha = 1000) that can take thousands of sweeps, and
chains stuck at different subgoal counts do not mix. A split-merge move proposes the whole
separation, or the whole merge, at once.

The move is the sequentially allocated merge-split sampler (Dahl 2003, "An improved merge-split
sampler for conjugate Dirichlet process mixture models"), a Metropolis-Hastings move on the
partition with every slot's parameters (subgoal, constraint) summed out. Their prior is
discrete, so a block's marginal likelihood is exact: ``log sum_cells w_cell exp(score_cell)``
with ``score`` the block's summed log-likelihood in each cell (``row * G + g``) and ``w`` the
cells' prior. Pick two observations i != j at random. If they share a block, propose to split
it: i and j each start a block and the others of the block join one of the two in a random
order, each with probability proportional to the block's size times its predictive; i's part
keeps the label, j's takes an empty slot chosen at random. Otherwise propose to merge their
blocks under i's label; the reverse move's probability is that of the split that would undo
it, with the allocations forced. The acceptance ratio is the partition's posterior ratio (the
labelled prior of :func:`~cbnirl.models.partitions.log_eppf` and
:func:`~cbnirl.models.partitions.log_labelling`, times the blocks' marginal likelihoods) over
the proposal ratio. The sampler then redraws every slot's parameters from their conditional
(Block 2), which together with this move leaves the joint posterior invariant.

Tempered replicas (``lik_beta``) and annealing (``inv_t``) move on their own targets: the
likelihood to the power ``lik_beta``, everything to ``inv_t``. Written by hand: no library
offers split-merge moves for a custom NumPyro model.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cbnirl.inference.sampler.state import GibbsConfig, SweepArrays, log_switch_prior
from cbnirl.models.partitions import log_eppf, log_labelling


def cell_log_prior(arrays: SweepArrays, cfg: GibbsConfig, inv_t=1.0) -> jnp.ndarray:
    """``log p(cell)`` of every cell ``row * G + g`` of a slot's parameters, ``(C * G,)``: the
    rows' prior (:func:`~cbnirl.inference.sampler.state.row_prior_cdf`) times a uniform subgoal.

    Under annealing (``inv_t != 1``) a cell stands for ``(1 / inv_t) log sum_v w_v ** inv_t``
    over the slot values v = (g, pattern, m) it gathers, so that :func:`block_log_marginal`
    sums the annealed joint over every slot value, as the Gibbs blocks' target does.
    """
    cdf = arrays.row_cdf
    p_row = jnp.diff(cdf, prepend=0.0) / cdf[-1]
    log_row = jnp.log(jnp.maximum(p_row, 0.0))  # rows no (pattern, m) reaches: -inf
    if not (isinstance(inv_t, int | float) and inv_t == 1.0):
        option = log_switch_prior(cfg)[:, None] - jnp.log(cfg.num_grid)
        option = jnp.broadcast_to(option, arrays.table.shape).ravel()
        powered = jax.ops.segment_sum(
            jnp.exp(inv_t * option), arrays.table.ravel(), num_segments=cdf.shape[0]
        )
        annealed = jnp.log(powered) / inv_t
        log_row = jnp.where(inv_t == 1.0, log_row, annealed)
    return jnp.repeat(log_row, cfg.num_goals) - jnp.log(cfg.num_goals)


def block_log_marginal(score: jnp.ndarray, log_w: jnp.ndarray, lik_beta, inv_t) -> jnp.ndarray:
    """``log sum_cells (w exp(lik_beta * score)) ** inv_t``: a block's likelihood with its
    parameters summed out, under the replica's target."""
    return jax.nn.logsumexp(inv_t * (log_w + lik_beta * score))


class _Alloc(NamedTuple):
    """Carry of the sequential allocation: both parts' scores, sizes and marginals."""

    score: jnp.ndarray  # (2, C * G)
    size: jnp.ndarray  # (2,)
    marginal: jnp.ndarray  # (2,)
    log_q: jnp.ndarray  # () log probability of the allocations made


class Proposal(NamedTuple):
    """One split-merge proposal and its log acceptance ratio."""

    z: jnp.ndarray  # (N,) the proposed assignments
    log_accept: jnp.ndarray  # () log of the Metropolis-Hastings ratio (before min(1, .))
    split: jnp.ndarray  # () bool: a split was proposed (else a merge)


def _allocate(z, i, j, same, key, by_obs: jnp.ndarray, log_w, lik_beta, inv_t):
    """The sequential allocation of the union of i's and j's blocks (i's part 0, j's part 1):
    drawn where ``same`` (a split), forced to the current blocks otherwise (the reverse of a
    merge). Returns each observation's part (-1 outside the union) and the carry."""
    n = z.shape[0]
    a, b = z[i], z[j]
    k_perm, k_u = jax.random.split(key)
    order = jax.random.permutation(k_perm, n)
    u = jax.random.uniform(k_u, (n,), minval=1e-12)
    start_score = jnp.stack([by_obs[i], by_obs[j]])
    start = _Alloc(
        start_score,
        jnp.ones(2),
        jax.vmap(lambda s: block_log_marginal(s, log_w, lik_beta, inv_t))(start_score),
        jnp.zeros(()),
    )

    def visit(carry: _Alloc, x):
        k, uk = x
        member = ((z[k] == a) | (z[k] == b)) & (k != i) & (k != j)
        grown = carry.score + by_obs[k][None]
        grown_m = jax.vmap(lambda s: block_log_marginal(s, log_w, lik_beta, inv_t))(grown)
        logit = jnp.log(carry.size) + grown_m - carry.marginal  # (2,)
        # log-sigmoids, not log(p): a sure allocation must not round its other side to -inf
        log_p0, log_p1 = (
            jax.nn.log_sigmoid(logit[0] - logit[1]),
            jax.nn.log_sigmoid(logit[1] - logit[0]),
        )
        drawn = (jnp.log(uk) >= log_p0).astype(jnp.int32)
        part = jnp.where(same, drawn, (z[k] == b).astype(jnp.int32))
        log_p = jnp.where(part == 0, log_p0, log_p1)
        take = (jnp.arange(2) == part) & member
        new = _Alloc(
            jnp.where(take[:, None], grown, carry.score),
            carry.size + take,
            jnp.where(take, grown_m, carry.marginal),
            carry.log_q + jnp.where(member, log_p, 0.0),
        )
        return new, jnp.where(member, part, -1)

    final, parts = jax.lax.scan(visit, start, (order, u))
    parts = jnp.zeros(n, jnp.int32).at[order].set(parts)
    parts = parts.at[i].set(0).at[j].set(1)
    return parts, final


def _log_prior(z: jnp.ndarray, cfg: GibbsConfig) -> jnp.ndarray:
    counts = jnp.sum(z[:, None] == jnp.arange(cfg.num_slots), axis=0)
    return log_eppf(counts, cfg.eta, cfg.discount) + log_labelling(counts)


def propose(z, key, arrays: SweepArrays, cfg: GibbsConfig, lik_beta=1.0, inv_t=1.0) -> Proposal:
    """One split-merge proposal from assignments ``z (N,)`` (module docstring)."""
    log_w = cell_log_prior(arrays, cfg, inv_t)
    return propose_from(
        z, key, arrays.by_obs, log_w, lambda x: _log_prior(x, cfg), cfg.num_slots, lik_beta, inv_t
    )


def propose_from(
    z, key, by_obs, log_w, log_prior, num_slots: int, lik_beta=1.0, inv_t=1.0
) -> Proposal:
    """:func:`propose` from its ingredients: each observation's log-likelihood in every cell of
    a slot's parameters ``by_obs (N, cells)``, the cells' normalised log prior ``log_w``, and the
    partition's log prior ``log_prior(z)`` (the generic kernel passes the model's own)."""
    n = z.shape[0]
    k_pair, k_alloc, k_slot = jax.random.split(key, 3)
    i = jax.random.randint(k_pair, (), 0, n)
    j = jax.random.randint(jax.random.fold_in(k_pair, 1), (), 0, n - 1)
    j = j + (j >= i)
    same = z[i] == z[j]
    parts, alloc = _allocate(z, i, j, same, k_alloc, by_obs, log_w, lik_beta, inv_t)
    counts = jnp.sum(z[:, None] == jnp.arange(num_slots), axis=0)
    n_empty = jnp.sum(counts == 0)
    # Split: j's part takes an empty slot drawn uniformly (none free: the move is refused).
    empty = counts == 0
    pick = jnp.argmax(
        jnp.cumsum(empty) > jax.random.randint(k_slot, (), 0, jnp.maximum(n_empty, 1))
    )
    split_z = jnp.where(parts == 1, pick, z)
    merge_z = jnp.where(z == z[j], z[i], z)
    new_z = jnp.where(same, split_z, merge_z)
    # The union's score is the sum of the parts' whatever the allocation (scores add).
    union = block_log_marginal(alloc.score.sum(0), log_w, lik_beta, inv_t)
    # log pi(split) - log pi(merged) on the replica's target (the prior to the power inv_t);
    # the state that is not proposed is z itself.
    prior_split = jnp.where(same, log_prior(split_z), log_prior(z))
    prior_merge = jnp.where(same, log_prior(z), log_prior(merge_z))
    ratio = inv_t * (prior_split - prior_merge) + alloc.marginal.sum() - union
    split_q = alloc.log_q - jnp.log(jnp.maximum(jnp.where(same, n_empty, n_empty + 1), 1))
    log_accept = jnp.where(same, ratio - split_q, -ratio + split_q)
    log_accept = jnp.where(same & (n_empty == 0), -jnp.inf, log_accept)
    return Proposal(new_z, log_accept, same)


def metropolis_moves(z, key, propose_fn, n_moves: int):
    """``n_moves`` Metropolis-Hastings moves in turn, each from ``propose_fn(z, key) ->
    Proposal``: the new z and the number accepted."""

    def move(carry, k):
        z, n = carry
        k_prop, k_acc = jax.random.split(k)
        prop = propose_fn(z, k_prop)
        accept = jnp.log(jax.random.uniform(k_acc, minval=1e-38)) < prop.log_accept
        return (jnp.where(accept, prop.z, z), n + accept), None

    (z, n), _ = jax.lax.scan(move, (z, jnp.zeros((), jnp.int32)), jax.random.split(key, n_moves))
    return z, n


def split_merge(z, key, arrays: SweepArrays, cfg: GibbsConfig, lik_beta=1.0, inv_t=1.0):
    """One Metropolis-Hastings split-merge move on ``z (N,)``: the new z and whether the
    proposal was accepted."""
    k_prop, k_acc = jax.random.split(key)
    prop = propose(z, k_prop, arrays, cfg, lik_beta, inv_t)
    accept = jnp.log(jax.random.uniform(k_acc, minval=1e-38)) < prop.log_accept
    return jnp.where(accept, prop.z, z), accept


def split_merge_moves(z, key, arrays, cfg, n_moves: int, lik_beta=1.0, inv_t=1.0):
    """``n_moves`` split-merge moves in turn (none with fewer than two observations): the new z
    and the number accepted."""
    if n_moves == 0 or cfg.num_obs < 2:
        return z, jnp.zeros((), jnp.int32)
    return metropolis_moves(
        z, key, lambda x, k: propose(x, k, arrays, cfg, lik_beta, inv_t), n_moves
    )
