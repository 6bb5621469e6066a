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
    # (Kc,) where in the band the demonstration was: the mean feature value of the partition's
    # observations (clipped into the band); replays keep near it. None: the band's mean.
    centre: np.ndarray | None = None


class LearnedTask(NamedTuple):
    """The ordered partitions of a fitted demonstration, plus the MDP settings they assume.

    ``finish`` reaches the training goal under the constraint of the partition that holds the
    demonstration's last observation; a replay uses it only if the partitions leave the agent
    short of the goal.
    """

    feature_names: tuple[str, ...]
    partitions: tuple[LearnedPartition, ...]
    gamma: float
    p_success: float
    finish: LearnedPartition | None = None


MIN_RUN = 3


def _runs(assignment: np.ndarray) -> list[tuple[int, int]]:
    """(partition, length) of each run of equal labels along the demonstration."""
    runs: list[list[int]] = []
    for j in assignment.tolist():
        if runs and runs[-1][0] == j:
            runs[-1][1] += 1
        else:
            runs.append([j, 1])
    return [(j, n) for j, n in runs]


def replay_order(mode: Mode, min_run: int = MIN_RUN) -> list[int]:
    """Partitions in the order the demonstration passes through them, never stepping back.

    The mode's assignment is read along the demonstration as runs of one partition; runs
    shorter than ``min_run`` observations are ignored (unless every run is that short; the last
    run always counts), and a
    partition is kept only if its subgoal lies further along the demonstration than every
    subgoal kept before it (subgoal indices are in first-visit order).

    Why: the sampler lets partitions interleave, and a partition may own a few observations far
    from its subgoal (near the start, every subgoal ahead explains an action about equally).
    Replaying every run would send the agent back and forth, to a subgoal at the start, say;
    sorting by subgoal alone would replay a late, unconstrained partition that owns a stray
    first observation before the constrained one that carried the demonstration up to it.
    """
    runs = _runs(mode.assignment)
    if any(n >= min_run for _, n in runs):
        # The last run is kept whatever its length: it is where the demonstration ends.
        runs = [(j, n) for i, (j, n) in enumerate(runs) if n >= min_run or i == len(runs) - 1]
    order, furthest = [], -1
    for j, _ in runs:
        g = mode.partitions[j][0]
        if g > furthest:
            order.append(j)
            furthest = g
    return order


def _partition(
    problem: Problem, layout: ConstraintLayout, g: int, row: int, members: np.ndarray
) -> LearnedPartition:
    cand = np.asarray(problem.candidate_features, dtype=np.int64)
    active = np.flatnonzero(layout.features[row]) if cand.size else np.zeros(0, np.int64)
    grid = int(layout.grid_index[row])
    mean = np.asarray(problem.feature_grid[grid], float)[active] if active.size else np.zeros(0)
    zeta = np.asarray(problem.zeta, float)[active]
    columns = cand[active]
    centre = mean
    if members.size and columns.size:
        observed = problem.features[np.asarray(problem.obs_states)[members]][:, columns]
        centre = np.clip(observed.mean(axis=0), mean - zeta, mean + zeta)
    return LearnedPartition(
        subgoal_features=np.asarray(problem.features[problem.subgoals[g]], float),
        columns=columns,
        mean=mean,
        zeta=zeta,
        centre=centre,
    )


def task_from_mode(problem: Problem, layout: ConstraintLayout, mode: Mode) -> LearnedTask:
    """The posterior mode as a :class:`LearnedTask`, partitions in :func:`replay_order`.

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

    def members(j: int) -> np.ndarray:
        return np.flatnonzero(mode.assignment == j)

    parts = tuple(
        _partition(problem, layout, *mode.partitions[j], members(j)) for j in replay_order(mode)
    )
    last = int(mode.assignment[-1])
    finish = _partition(
        problem, layout, len(problem.subgoals) - 1, mode.partitions[last][1], members(last)
    )
    return LearnedTask(
        tuple(problem.feature_names), parts, float(problem.gamma), float(problem.p_success), finish
    )


def _centre(p: LearnedPartition) -> np.ndarray:
    return p.mean if p.centre is None else p.centre


def _part_dict(names: tuple[str, ...], p: LearnedPartition) -> dict[str, Any]:
    return {
        "subgoal_features": dict(zip(names, p.subgoal_features.tolist(), strict=True)),
        "constraint": {
            names[c]: {"mean": float(m), "zeta": float(z), "centre": float(e)}
            for c, m, z, e in zip(p.columns, p.mean, p.zeta, _centre(p), strict=True)
        }
        or None,
    }


def _part_from(names: tuple[str, ...], p: dict[str, Any]) -> LearnedPartition:
    cons = p["constraint"] or {}
    return LearnedPartition(
        subgoal_features=np.asarray([p["subgoal_features"][n] for n in names], float),
        columns=np.asarray([names.index(n) for n in cons], dtype=np.int64),
        mean=np.asarray([c["mean"] for c in cons.values()], float),
        zeta=np.asarray([c["zeta"] for c in cons.values()], float),
        centre=np.asarray([c.get("centre", c["mean"]) for c in cons.values()], float),
    )


def task_to_dict(task: LearnedTask) -> dict[str, Any]:
    """Plain-JSON form of a task (feature columns by name)."""
    names = task.feature_names
    return {
        "feature_names": list(names),
        "gamma": task.gamma,
        "p_success": task.p_success,
        "partitions": [_part_dict(names, p) for p in task.partitions],
        "finish": None if task.finish is None else _part_dict(names, task.finish),
    }


def task_from_dict(data: dict[str, Any]) -> LearnedTask:
    """Inverse of :func:`task_to_dict`."""
    names = tuple(data["feature_names"])
    parts = tuple(_part_from(names, p) for p in data["partitions"])
    finish = data.get("finish")
    return LearnedTask(
        names,
        parts,
        float(data["gamma"]),
        float(data["p_success"]),
        None if finish is None else _part_from(names, finish),
    )
