"""A learned task in coordinate-free terms: what prediction needs from a fit, and nothing else.

A task is the sequence of the posterior mode's partitions, each its subgoal's feature vector and
its constraint (active feature columns, mean and tolerance). Because the features are
coordinate-free, the same task can be replayed in any world with the same kind of features.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from cbnirl.inference.posterior import Mode
from cbnirl.models.layout import ConstraintLayout
from cbnirl.models.problem import Problem


class LearnedPartition(NamedTuple):
    """One subtask: reach a state that looks like ``subgoal_features`` while staying in the band."""

    subgoal_features: np.ndarray  # (K,) the subgoal's features in the training world
    columns: np.ndarray  # (Kc,) int feature columns of the constraint (empty: unconstrained)
    mean: np.ndarray  # (Kc,) constraint mean
    zeta: np.ndarray  # (Kc,) constraint half-width


class LearnedTask(NamedTuple):
    """The ordered partitions of a fitted demonstration, plus the MDP settings they assume."""

    feature_names: tuple[str, ...]
    partitions: tuple[LearnedPartition, ...]
    gamma: float
    p_success: float


def replay_order(mode: Mode) -> list[int]:
    """Partitions in the order the demonstration passes through them: by the median index of
    the observations each holds (ties and empty partitions by subgoal position).

    Not by subgoal position alone: a partition whose subgoal lies early on the demonstration may
    hold only a few observations near its end (the sampler lets partitions interleave), and
    replaying it first would send the agent off the demonstrated route.
    """
    idx = np.arange(len(mode.assignment))
    keys = []
    for j, (g, _) in enumerate(mode.partitions):
        members = idx[mode.assignment == j]
        keys.append((float(np.median(members)) if members.size else float("inf"), g, j))
    return [j for *_, j in sorted(keys)]


def task_from_mode(problem: Problem, layout: ConstraintLayout, mode: Mode) -> LearnedTask:
    """The posterior mode as a :class:`LearnedTask` (partitions ordered along the demonstration).

    Parameters
    ----------
    problem : Problem
        The training problem (features, subgoals, constraint grid, zeta).
    layout : ConstraintLayout
        Maps Q-table rows to active features and grid points.
    mode : Mode
        The posterior mode; ``mode.partitions`` holds (subgoal index, constraint row) pairs.

    Returns
    -------
    LearnedTask
        Partitions in :func:`replay_order`.
    """
    cand = np.asarray(problem.candidate_features, dtype=np.int64)
    parts = []
    for j in replay_order(mode):
        g, row = mode.partitions[j]
        active = np.flatnonzero(layout.features[row]) if cand.size else np.zeros(0, np.int64)
        grid = int(layout.grid_index[row])
        mean = np.asarray(problem.feature_grid[grid], float)[active] if active.size else None
        parts.append(
            LearnedPartition(
                subgoal_features=np.asarray(problem.features[problem.subgoals[g]], float),
                columns=cand[active],
                mean=np.zeros(0) if mean is None else mean,
                zeta=np.asarray(problem.zeta, float)[active],
            )
        )
    return LearnedTask(
        tuple(problem.feature_names), tuple(parts), float(problem.gamma), float(problem.p_success)
    )


def task_to_dict(task: LearnedTask) -> dict[str, Any]:
    """Plain-JSON form of a task (feature columns by name)."""
    names = task.feature_names
    return {
        "feature_names": list(names),
        "gamma": task.gamma,
        "p_success": task.p_success,
        "partitions": [
            {
                "subgoal_features": dict(zip(names, p.subgoal_features.tolist(), strict=True)),
                "constraint": {
                    names[c]: {"mean": float(m), "zeta": float(z)}
                    for c, m, z in zip(p.columns, p.mean, p.zeta, strict=True)
                }
                or None,
            }
            for p in task.partitions
        ],
    }


def task_from_dict(data: dict[str, Any]) -> LearnedTask:
    """Inverse of :func:`task_to_dict`."""
    names = tuple(data["feature_names"])
    parts = []
    for p in data["partitions"]:
        cons = p["constraint"] or {}
        parts.append(
            LearnedPartition(
                subgoal_features=np.asarray([p["subgoal_features"][n] for n in names], float),
                columns=np.asarray([names.index(n) for n in cons], dtype=np.int64),
                mean=np.asarray([c["mean"] for c in cons.values()], float),
                zeta=np.asarray([c["zeta"] for c in cons.values()], float),
            )
        )
    return LearnedTask(names, tuple(parts), float(data["gamma"]), float(data["p_success"]))
