"""Label-invariant posterior summaries and the posterior mode (docs/architecture.md, "Posterior
summaries")."""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

import numpy as np


class Derived(NamedTuple):
    """Per-draw quantities free of the arbitrary slot labels; shaped ``(chain, draw, ...)``."""

    n_partitions: np.ndarray  # occupied slots
    n_subgoals: np.ndarray  # distinct (subgoal, constraint) pairs among occupied slots
    obs_subgoal: np.ndarray  # (.., N) subgoal index (into problem.subgoals) of obs i's partition
    obs_constraint: np.ndarray  # (.., N) Q-table row of obs i's partition's constraint


def slot_rows_np(samples: dict, table: np.ndarray) -> np.ndarray:
    """Constraint row of every slot of every draw, ``(chain, draw, K)``."""
    g = samples["g"]
    if "c" not in samples:
        return np.zeros_like(g)
    pattern = np.sum(samples["c"] * (2 ** np.arange(samples["c"].shape[-1])), axis=-1)
    return table[pattern, samples["m"]]


def derived(samples: dict, table: np.ndarray) -> Derived:
    """Label-invariant quantities of raw samples ``{"z", "g", "c", "m"}``, (chain, draw, ...)."""
    z, g = samples["z"], samples["g"]
    rows = slot_rows_np(samples, table)
    obs_g = np.take_along_axis(g, z, axis=-1)
    obs_r = np.take_along_axis(rows, z, axis=-1)
    k = g.shape[-1]
    occupied = (z[..., :, None] == np.arange(k)).any(axis=-2)
    n_sub = np.zeros(z.shape[:-1], dtype=np.int32)
    pair = obs_g.astype(np.int64) * (int(rows.max()) + 1) + obs_r
    for idx in np.ndindex(*z.shape[:-1]):
        n_sub[idx] = len(np.unique(pair[idx]))
    return Derived(occupied.sum(-1).astype(np.int32), n_sub, obs_g, obs_r)


def coassignment(samples: dict) -> np.ndarray:
    """``P(z_i == z_j)`` over all draws, ``(N, N)``."""
    z = samples["z"].reshape(-1, samples["z"].shape[-1])
    same = np.zeros((z.shape[1], z.shape[1]))
    for row in z:
        same += row[:, None] == row[None, :]
    return same / len(z)


def _sequence(obs_g: np.ndarray, obs_r: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Distinct (subgoal, row) pairs of one draw, ordered along the demonstration."""
    return tuple(sorted(set(zip(obs_g.tolist(), obs_r.tolist(), strict=True))))


class Mode(NamedTuple):
    """The posterior mode: the most frequent subgoal count, then its most frequent sequence."""

    partitions: tuple[tuple[int, int], ...]  # (subgoal index, constraint row), along the demo
    assignment: np.ndarray  # (N,) position in ``partitions`` of each observation
    count_probability: float  # P(n_subgoals == len(partitions))
    sequence_probability: float  # P(sequence | that count)
    count_distribution: dict[int, float]


def posterior_mode(d: Derived) -> Mode:
    """Mode of the posterior (no duplicated subgoals; ordered along the demonstration)."""
    obs_g = d.obs_subgoal.reshape(-1, d.obs_subgoal.shape[-1])
    obs_r = d.obs_constraint.reshape(-1, d.obs_constraint.shape[-1])
    seqs = [_sequence(a, b) for a, b in zip(obs_g, obs_r, strict=True)]
    counts = Counter(len(s) for s in seqs)
    total = len(seqs)
    best_n = max(counts, key=lambda n: (counts[n], -n))
    among = [i for i, s in enumerate(seqs) if len(s) == best_n]
    seq_counts = Counter(seqs[i] for i in among)
    best = max(seq_counts, key=lambda s: (seq_counts[s], [-x for pair in s for x in pair]))
    matching = [i for i in among if seqs[i] == best]
    index = {pair: j for j, pair in enumerate(best)}
    votes = np.zeros((obs_g.shape[1], len(best)))
    for i in matching:
        for n, pair in enumerate(zip(obs_g[i].tolist(), obs_r[i].tolist(), strict=True)):
            votes[n, index[pair]] += 1
    return Mode(
        partitions=best,
        assignment=votes.argmax(axis=1).astype(np.int32),
        count_probability=counts[best_n] / total,
        sequence_probability=seq_counts[best] / len(among),
        count_distribution={int(n): c / total for n, c in sorted(counts.items())},
    )
