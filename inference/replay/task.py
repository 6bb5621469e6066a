"""A learned task in coordinate-free terms: what prediction needs from a fit, and nothing else.

A task is the sequence of the posterior mode's partitions, each its subgoal's feature vector and
its constraint (active feature columns, mean and tolerance). Because the features are
coordinate-free, the same task can be replayed in any world with the same kind of features.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from cbnirl.inference.sampler.posterior import Mode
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

    @property
    def band_centre(self) -> np.ndarray:
        """Where replays keep to inside the band: ``centre``, or the band's mean."""
        return self.mean if self.centre is None else self.centre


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


class ReplayLeg(NamedTuple):
    """One leg of a replay: a subgoal, the constraint row active on the way to it, and the
    observations that row comes from."""

    subgoal: int  # index into problem.subgoals
    row: int  # Q-table row of the constraint
    members: np.ndarray  # observations of the stretch that carry this row
    # the demonstration's way to the subgoal: observations from the previous leg's subgoal on
    # (empty where the subgoal comes no later than the previous one)
    stretch: np.ndarray = np.zeros(0, dtype=np.int64)


def subgoal_positions(problem: Problem) -> np.ndarray:
    """Index along the demonstration's observations at which each candidate subgoal is first
    reached (the last visited state, which has no observation, at N)."""
    obs = np.asarray(problem.obs_states)
    first = {}
    for i, s in enumerate(obs.tolist()):
        first.setdefault(s, i)
    return np.asarray([first.get(int(s), len(obs)) for s in problem.subgoals], dtype=np.int64)


LEG_RULES = ("majority", "own", "own+entry", "own+stretch", "own+held")


def own_legs(problem: Problem, mode: Mode, stretch: bool = False) -> list[ReplayLeg]:
    """The mode's subgoals in demonstration order, each with its own partition's constraint and
    members (rule ``"own"``); with ``stretch``, a subgoal whose partition is unconstrained takes
    the constraint most of its stretch held instead (rule ``"own+stretch"``).

    For the arm's trajectory optimisation: a partition's band (the co-axial one of the clamp
    task, say) holds on the observations it owns, even where they are a minority of a stretch,
    and the planner enters a band before holding it (:mod:`cbnirl.inference.planning.legs`).

    Why ``stretch``: partitions interleave, and an unconstrained partition may own a subgoal far
    along the demonstration while a banded one (the co-axial one, say) owns most of the way
    there. Rule ``"own"`` replays that stretch as a free leg, which leaves the band's work
    (following a bend) to the trajectory optimiser alone.
    """
    pos = subgoal_positions(problem)
    rows = np.asarray([row for _, row in mode.partitions])
    legs, seen, start = [], set(), 0
    for j in sorted(range(len(mode.partitions)), key=lambda j: (pos[mode.partitions[j][0]], j)):
        g, row = mode.partitions[j]
        if int(g) in seen:
            continue
        seen.add(int(g))
        way = np.arange(start, max(start, int(pos[g])))
        start = max(start, int(pos[g]))
        if stretch and row == 0 and way.size:
            counts = np.bincount(rows[mode.assignment[way]], minlength=int(rows.max()) + 1)
            row = int(np.argmax(counts))
            if row != 0:
                legs.append(ReplayLeg(int(g), row, way[rows[mode.assignment[way]] == row], way))
                continue
        members = np.flatnonzero(rows[mode.assignment] == row)
        legs.append(ReplayLeg(int(g), int(row), members, way))
    return legs


def replay_legs(problem: Problem, mode: Mode) -> list[ReplayLeg]:
    """The mode's subgoals in the order the demonstration reaches them, each with the
    constraint that was active on the stretch of demonstration leading to it.

    The stretch before a subgoal runs from the previous subgoal's position to its own; its
    constraint is the most common constraint row among the partitions that own its
    observations (ties, and an empty stretch: the subgoal's own partition's row).

    Why not each partition's own constraint on the way to its own subgoal: the sampler lets
    partitions interleave, and a partition may own a few observations far from its subgoal (an
    unconstrained partition near the goal that owns a stray early observation, say). Its own
    subgoal is still a state the demonstration passed, so it is kept; but the constraint of the
    way there is what the observations of that stretch followed.
    """
    pos = subgoal_positions(problem)
    rows = np.asarray([row for _, row in mode.partitions])
    by_subgoal: dict[int, int] = {}
    for g, row in mode.partitions:
        by_subgoal.setdefault(int(g), int(row))
    legs, start = [], 0
    for g in sorted(by_subgoal, key=lambda g: (pos[g], g)):
        stretch = np.arange(start, pos[g])
        own = by_subgoal[g]
        if stretch.size:
            counts = np.bincount(rows[mode.assignment[stretch]], minlength=int(rows.max()) + 1)
            best = np.flatnonzero(counts == counts.max())
            row = own if own in best else int(best[0])
            members = stretch[rows[mode.assignment[stretch]] == row]
        else:
            row, members = own, np.zeros(0, dtype=np.int64)
        legs.append(ReplayLeg(int(g), row, members, stretch))
        start = max(start, int(pos[g]))
    return legs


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


def _in_band(features: np.ndarray, part: LearnedPartition) -> bool:
    return bool(np.all(np.abs(features[part.columns] - part.mean) <= part.zeta))


def _entry(problem: Problem, part: LearnedPartition, stretch: np.ndarray, members: np.ndarray):
    """An unconstrained partition to where the demonstration entered ``part``'s band (rule
    ``"own+entry"``): the first observation of ``stretch`` (the demonstration from the previous
    leg's subgoal to this one's) inside the band; failing that, the first of the partition's own
    ``members`` inside it; None if neither is.

    Why the stretch first: a partition may own observations scattered over the demonstration
    (at large eta especially); its first member in the band can then lie far past where the
    demonstration entered the band, and the unconstrained entry leg would have to do the band's
    work.
    """
    obs = np.asarray(problem.obs_states)
    for picks in (np.sort(stretch), np.sort(members)):
        states = obs[picks]
        inside = np.all(
            np.abs(problem.features[states][:, part.columns] - part.mean) <= part.zeta, axis=1
        )
        if inside.any():
            features = np.asarray(problem.features[states[int(np.argmax(inside))]], float)
            empty = np.zeros(0)
            return LearnedPartition(features, np.zeros(0, np.int64), empty, empty, empty)
    return None


def mode_bands(problem: Problem, layout: ConstraintLayout, mode: Mode) -> list[LearnedPartition]:
    """The bands of the mode's constrained partitions, once per constraint row, in partition
    order (their subgoal and centre are not used: :func:`held_bands`)."""
    rows = dict.fromkeys(int(row) for _, row in mode.partitions if row != 0)
    none = np.zeros(0, dtype=np.int64)
    return [_partition(problem, layout, 0, row, none) for row in rows]


def held_bands(
    problem: Problem,
    part: LearnedPartition,
    bands: list[LearnedPartition],
    stretch: np.ndarray,
    exclude: tuple[str, ...] = (),
) -> LearnedPartition:
    """``part`` with every feature of ``bands`` that it does not constrain and that the
    demonstration held all along ``stretch`` (the observations of its way), added with that
    band's mean and zeta, centred where the stretch was (rule ``"own+held"``).

    Why: at large eta the mode can split one co-axial band into partitions that each keep one of
    its features (``centre_alignment`` alone, then ``relative_orientation`` alone), although the
    demonstration held both all along. Replayed one at a time, the centred ring tilts in a bend
    and the next leg starts outside its orientation band. The bands added are the model's own,
    and the demonstration shows that the subgoal can be reached inside them.

    ``exclude``: feature names never added (the arm's ``collision``, which the planner holds
    as its clearance anyway).
    """
    if stretch.size == 0:
        return part
    values = problem.features[np.asarray(problem.obs_states)[stretch]]
    names = tuple(problem.feature_names)
    cols, mean, zeta, centre = (list(a) for a in (part.columns, part.mean, part.zeta,
                                                  part.band_centre))  # fmt: skip
    held = [(int(c), m, z) for band in bands
            for c, m, z in zip(band.columns, band.mean, band.zeta, strict=True)
            if c not in cols and names[c] not in exclude
            and np.all(np.abs(values[:, c] - m) <= z)]  # fmt: skip
    for c in dict.fromkeys(c for c, _, _ in held):
        # Of the bands held on one feature, the one whose mean is nearest where the stretch was.
        at = float(values[:, c].mean())
        _, m, z = min((h for h in held if h[0] == c), key=lambda h: abs(h[1] - at))
        cols.append(c)
        mean.append(m)
        zeta.append(z)
        centre.append(float(np.clip(at, m - z, m + z)))
    if len(cols) == part.columns.size:
        return part
    return part._replace(
        columns=np.asarray(cols, np.int64), mean=np.asarray(mean, float),
        zeta=np.asarray(zeta, float), centre=np.asarray(centre, float),
    )  # fmt: skip


def task_from_mode(
    problem: Problem,
    layout: ConstraintLayout,
    mode: Mode,
    rule: str = "majority",
    exclude: tuple[str, ...] = (),
) -> LearnedTask:
    """The posterior mode as a :class:`LearnedTask`, one partition per leg.

    Parameters
    ----------
    problem : Problem
        The training problem (features, subgoals, constraint grid, zeta).
    layout : ConstraintLayout
        Maps Q-table rows to active features and grid points.
    mode : Mode
        The posterior mode; ``mode.partitions`` holds (subgoal index, constraint row) pairs.
    rule : str
        One of :data:`LEG_RULES`: ``"majority"`` (legs of :func:`replay_legs`), ``"own"`` (legs
        of :func:`own_legs`), ``"own+stretch"`` (its stretch variant), ``"own+held"`` (that with
        :func:`held_bands` added to every leg). ``"own+entry"``, ``"own+stretch"`` and
        ``"own+held"`` put an unconstrained entry leg before a band the previous leg ends
        outside of (:func:`_entry`).
    exclude : tuple of str
        Feature names :func:`held_bands` never adds.

    Returns
    -------
    LearnedTask
    """
    if rule not in LEG_RULES:
        raise ValueError(f"rule: expected one of {LEG_RULES}, got {rule!r}")
    legs = (
        replay_legs(problem, mode)
        if rule == "majority"
        else own_legs(problem, mode, stretch=rule in ("own+stretch", "own+held"))
    )
    bands = mode_bands(problem, layout, mode) if rule == "own+held" else []
    parts = []
    before = np.asarray(problem.features[np.asarray(problem.obs_states)[0]], float)
    for leg in legs:
        part = _partition(problem, layout, leg.subgoal, leg.row, leg.members)
        part = held_bands(problem, part, bands, leg.stretch, exclude)
        # The band is entered first where the leg starts outside it in the demonstration.
        outside = part.columns.size and not _in_band(before, part)
        if rule not in ("majority", "own") and outside:
            entry = _entry(problem, part, leg.stretch, leg.members)
            if entry is not None:
                parts.append(entry)
        parts.append(part)
        before = part.subgoal_features
    parts = tuple(parts)
    # The closing leg (used only if the replay ends short of the goal): the training goal under
    # the constraint of the demonstration's last observation.
    last_row = mode.partitions[int(mode.assignment[-1])][1]
    members = np.flatnonzero(
        np.asarray([row for _, row in mode.partitions])[mode.assignment] == last_row
    )
    finish = _partition(problem, layout, len(problem.subgoals) - 1, last_row, members)
    return LearnedTask(
        tuple(problem.feature_names), parts, float(problem.gamma), float(problem.p_success), finish
    )


def _part_dict(names: tuple[str, ...], p: LearnedPartition) -> dict[str, Any]:
    return {
        "subgoal_features": dict(zip(names, p.subgoal_features.tolist(), strict=True)),
        "constraint": {
            names[c]: {"mean": float(m), "zeta": float(z), "centre": float(e)}
            for c, m, z, e in zip(p.columns, p.mean, p.zeta, p.band_centre, strict=True)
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
