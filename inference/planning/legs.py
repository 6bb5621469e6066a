"""The SQP legs of a replayed task, before they are planned (docs/architecture.md, "SQP planner
(arm)").

Each replayed leg becomes one SQP leg from where the previous one ended to the mapped subgoal's
pose, with the partition's constraint (band centre +- zeta, widened as the replay widened it) at
every waypoint. A constrained leg whose replay starts outside its band is planned in two: an
entry leg to the replay's first state in the band, then the banded leg; an SQP leg cannot hold
a constraint its fixed first waypoint violates.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.inference.planning.config import PlanConfig
from cbnirl.inference.replay.predict import Prediction, band_mask
from cbnirl.inference.replay.task import LearnedPartition, LearnedTask
from cbnirl.inference.replay.tool import leg_of_step
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE
from cbnirl.sim.pipe.world import TOOL_FEATURES
from cbnirl.sim.sqp.solver import FeatureConstraint, FeatureCost

RING_HOLE = CLAMP_RADIUS - CLAMP_TUBE  # m: the ring's inner radius


class LegSpec(NamedTuple):
    """What one SQP leg is asked to do, before it is planned."""

    kind: str
    goal: np.ndarray  # (6,)
    constraints: tuple[FeatureConstraint, ...]
    path: np.ndarray  # (n, 6) the replay's poses for this leg (the initial guess)
    learned: bool = False  # the replay held a learned constraint here (collision alone counts)
    cost: FeatureCost | None = None  # a cost linear in pipe features (TO+MaxEnt's reward)
    outside: int = 0  # leading replay states with the pipe not through the ring (:func:`in_pipe`)


def leg_constraints(part: LearnedPartition, scale: float | None) -> tuple[FeatureConstraint, ...]:
    """The partition's band as SQP constraints (``scale``: the replay's widening; None: dropped)."""
    if part.columns.size == 0 or scale is None:
        return ()
    centre = part.band_centre
    return tuple(
        FeatureConstraint(TOOL_FEATURES[c], float(centre[k]), float(part.zeta[k] * scale))
        for k, c in enumerate(part.columns)
        if TOOL_FEATURES[c] != "collision"  # contact is the SQP's own clearance constraint
    )


def _partition(task: LearnedTask, j: int, finish: bool) -> LearnedPartition:
    return task.finish if finish else task.partitions[j]


def in_pipe(features: np.ndarray) -> np.ndarray:
    """Which poses of raw tool features ``(n, >= 3)`` have the pipe through the ring: along the
    pipe (progress in (0, 1)) with the clamp's centre inside the ring's hole."""
    f = np.atleast_2d(features)
    return (f[:, 0] > 0.0) & (f[:, 0] < 1.0) & (f[:, 2] < RING_HOLE)


def _outside(features: np.ndarray) -> int:
    """How many leading poses have the pipe not through the ring."""
    inside = np.flatnonzero(in_pipe(features))
    return int(inside[0]) if len(inside) else len(features)


def leg_specs(task: LearnedTask, pred: Prediction, max_states: int = 0) -> list[LegSpec]:
    """The SQP legs of a replay: one per replayed leg, two where it enters its band late, and
    banded legs longer than ``max_states`` replay states split (:func:`split_leg`; 0: never)."""
    states = pred.roadmap.states[pred.visited]
    feats = pred.roadmap.features[pred.visited]
    owner = leg_of_step(pred)
    specs = []
    for j, leg in enumerate(pred.legs):
        steps = np.flatnonzero(owner == j) + 1  # visited indices this leg moved to
        if len(steps) == 0:
            continue
        first = steps[0] - 1
        part = _partition(task, j, leg.finish)
        cons = leg_constraints(part, leg.band_scale)
        path = states[first : steps[-1] + 1]
        if cons and not band_mask(feats[first : first + 1], part, leg.band_scale)[0]:
            inside = np.flatnonzero(band_mask(feats[steps], part, leg.band_scale))
            if len(inside) == 0:
                cons = ()  # the replay never entered the band: plan it unconstrained
            else:
                cut = int(inside[0]) + 1
                outside = _outside(feats[first : first + cut + 1])
                specs.append(LegSpec("entry", path[cut], (), path[: cut + 1], outside=outside))
                path, first = path[cut:], first + cut
        learned = part.columns.size > 0 and leg.band_scale is not None
        kind = "band" if cons else "goal"
        outside = _outside(feats[first : first + len(path)])
        spec = LegSpec(kind, path[-1], cons, path, learned, outside=outside)
        specs.extend(split_leg(spec, max_states))
    return specs


def split_leg(spec: LegSpec, max_states: int) -> list[LegSpec]:
    """A banded leg whose replay has more than ``max_states`` states, cut into equal pieces
    that end on replay states (inside the band), each held to the same band.

    One SQP leg along a whole bent pipe from a straight-line or resampled guess has to bend
    every waypoint at once, and stalls on its feature rows; pieces of a few centimetres
    converge in a few iterations each.
    """
    n = len(spec.path)
    if spec.kind != "band" or max_states < 2 or n <= max_states:
        return [spec]
    pieces = int(np.ceil((n - 1) / (max_states - 1)))
    cuts = np.linspace(0, n - 1, pieces + 1).round().astype(int)
    return [
        spec._replace(goal=spec.path[b], path=spec.path[a : b + 1])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
    ]


def waypoints(spec: LegSpec, cfg: PlanConfig) -> int:
    """L of a leg: fixed, or one per replay state within bounds."""
    if cfg.n_waypoints:
        return cfg.n_waypoints
    return int(np.clip(len(spec.path), cfg.min_waypoints, cfg.max_waypoints))
