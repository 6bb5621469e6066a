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
    """
    cand = np.asarray(problem.candidate_features, dtype=np.int64)
    parts = []
    for g, row in mode.partitions:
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
