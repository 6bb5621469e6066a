"""Replaying a learned task in a new world (docs/architecture.md, "Prediction in a new world").

For each partition in turn: map its subgoal to the reachable roadmap state whose features are
nearest the learned subgoal's, inside the partition's constraint band; solve Q* for that
(subgoal, band) on the new roadmap; follow the greedy action until the subgoal is reached; then
switch to the next partition, until the world's goal or the last subgoal is reached (or a step
limit). The legs are the subgoals in the order the demonstration reaches them, each under the
constraint active on that stretch of the demonstration
(:func:`~cbnirl.inference.replay.task.replay_legs`); if they end short of the goal, a closing leg
reaches it under the constraint of the demonstration's last observation (recorded as such).
Moves only follow roadmap edges, which never cross a wall, and states inside walls are excluded,
so the path never passes through an obstacle.

Two departures from a bare greedy rollout, both recorded per leg in the result:

- *Band relaxation.* If no in-band state is reachable from where the leg starts (a band broken
  up by a sparse roadmap or a differently shaped world), zeta is widened step by step
  (``relax``); if even the widest band fails, the constraint is dropped for that leg.
- *Centred planning.* A hop-optimal path in a band hugs its inner edge, as far from where the
  demonstration was as the constraint allows. Every path inside a sub-band also satisfies the
  constraint, so the leg is planned in the narrowest sub-band (``tighten`` times zeta) about
  where the demonstration was in the band (the mean features of the partition's observations)
  that still links its start to the subgoal, and ties between optimal actions go to the
  successor nearest that centre (unconstrained legs: nearest the subgoal).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.sparse import csgraph

from cbnirl.inference.replay.task import LearnedPartition, LearnedTask
from cbnirl.models.errors import ModelInputError
from cbnirl.models.value_iteration import bfs_values, q_values, truncated_graph, value_iteration
from cbnirl.sim.errors import InputError
from cbnirl.sim.plane.features import feature_names
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig, build_roadmap
from cbnirl.sim.plane.worlds import World


@dataclass(frozen=True)
class PredictConfig:
    """Settings of a prediction; the roadmap's seed is ``seed``."""

    seed: int = 0
    roadmap: RoadmapConfig = field(default_factory=RoadmapConfig)
    tighten: tuple[float, ...] = (0.25, 0.5, 0.75)
    relax: tuple[float, ...] = (1.25, 1.5, 2.0, 3.0, 4.0)
    max_steps: int = 2000
    avoid_collision_states: bool = True
    # How much worse (in feature distance) the reachable best subgoal may be than the best
    # in-band state anywhere before the band counts as broken and is widened.
    feature_tolerance: float = 0.05
    # A subgoal whose best reachable match is farther than this in feature distance has no
    # counterpart in the new world: its leg is skipped (steps 0) instead of driven to a state
    # that only resembles it. None: never (the 2D default).
    skip_distance: float | None = None

    def validate(self) -> None:
        """Raise :class:`~cbnirl.models.errors.ModelInputError` naming a bad field."""
        if any(not 0 < s < 1 for s in self.tighten):
            raise ModelInputError(f"tighten: scales must lie in (0, 1), got {self.tighten}")
        if any(s <= 1 for s in self.relax):
            raise ModelInputError(f"relax: scales must exceed 1, got {self.relax}")
        if self.skip_distance is not None and not self.skip_distance > 0:
            raise ModelInputError(f"skip_distance must be > 0, got {self.skip_distance}")
        if self.max_steps < 1:
            raise ModelInputError(f"max_steps must be >= 1, got {self.max_steps}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form for result files."""
        return dataclasses.asdict(self)


class Leg(NamedTuple):
    """How one partition was replayed."""

    subgoal: int  # roadmap state the subgoal was mapped to
    feature_distance: float  # |features(subgoal) - learned subgoal features|
    constrained: bool  # the learned partition has a constraint
    band_scale: float | None  # zeta scale the subgoal was mapped in (None: dropped/none)
    plan_scale: float | None  # zeta scale the leg was planned in
    steps: int
    reached: bool
    finish: bool = False  # the closing leg to the goal (LearnedTask.finish)
    skipped: bool = False  # no counterpart (PredictConfig.skip_distance): not replayed


class Prediction(NamedTuple):
    """A rolled-out trajectory in a new world."""

    roadmap: Roadmap
    visited: np.ndarray  # (T,) roadmap states, start first
    legs: tuple[Leg, ...]
    reached_goal: bool
    collisions: int  # visited states inside a wall plus moves across one (0 by construction)
    seconds: dict[str, float]

    @property
    def positions(self) -> np.ndarray:
        """(T, 2) coordinates of the visited states."""
        return self.roadmap.states[self.visited]


def check_features(task: LearnedTask, names: tuple[str, ...], source: str) -> None:
    """A task only transfers to worlds with the same kind of features.

    Raises
    ------
    InputError
        Naming both feature sets.
    """
    if tuple(names) != tuple(task.feature_names):
        raise InputError(
            source,
            "type",
            f"the world's features {list(names)} differ from the training "
            f"world's {list(task.feature_names)}; a task learned in one kind of world (passage or "
            "walls, same number of walls) only replays in the same kind",
        )


def _within(features: np.ndarray, part: LearnedPartition, about: np.ndarray, scale: float):
    return np.all(np.abs(features[:, part.columns] - about) <= scale * part.zeta, axis=1)


def band_mask(features: np.ndarray, part: LearnedPartition, scale: float) -> np.ndarray:
    """States inside the partition's band with zeta scaled by ``scale`` (all for no constraint)."""
    if part.columns.size == 0:
        return np.ones(len(features), dtype=bool)
    return _within(features, part, part.mean, scale)


def _leg_mask(roadmap: Roadmap, part: LearnedPartition, allowed, scale: float | None):
    """Allowed states in the band at ``scale`` (``None``: the constraint dropped)."""
    return allowed & band_mask(roadmap.features, part, scale) if scale else allowed.copy()


def reachable(neighbors: np.ndarray, mask: np.ndarray, source: int) -> np.ndarray:
    """States reachable from ``source`` by edges into ``mask`` states, ``source`` included."""
    order = csgraph.breadth_first_order(
        truncated_graph(neighbors, mask), source, directed=True, return_predecessors=False
    )
    out = np.zeros(len(neighbors), dtype=bool)
    out[order] = True
    return out


def _best(roadmap: Roadmap, part: LearnedPartition, candidates: np.ndarray):
    dist = np.linalg.norm(roadmap.features[candidates] - part.subgoal_features, axis=1)
    best = int(np.argmin(dist))
    return int(candidates[best]), float(dist[best])


def _map_subgoal(
    roadmap: Roadmap,
    part: LearnedPartition,
    allowed: np.ndarray,
    source: int,
    scales: list,
    tolerance: float,
) -> tuple[int, float, float | None] | None:
    """(state, feature distance, scale) of the mapped subgoal.

    At each scale in turn: the reachable in-band state with the nearest features, accepted if
    it is within ``tolerance`` of the nearest in-band state reachable or not. Otherwise the band
    is broken between here and where the subgoal belongs (a sparse roadmap, a narrower world),
    and the next, wider scale is tried. If none is accepted, the scale whose reachable best is
    nearest wins.
    """
    fallback = None
    for scale in scales:
        mask = _leg_mask(roadmap, part, allowed, scale)
        if not mask.any():
            continue
        reach = np.flatnonzero(reachable(roadmap.neighbors, mask, source) & mask)
        reach = reach[reach != source] if len(reach) > 1 else reach
        if len(reach) == 0:
            continue
        state, dist = _best(roadmap, part, reach)
        _, anywhere = _best(roadmap, part, np.flatnonzero(mask))
        if dist <= anywhere + tolerance:
            return state, dist, scale
        if fallback is None or dist < fallback[1]:
            fallback = (state, dist, scale)
    return fallback


def _leg_values(roadmap: Roadmap, mask: np.ndarray, goal: int, task: LearnedTask) -> np.ndarray:
    """Q* over all states, (S, A), for reaching ``goal`` through ``mask`` states."""
    goals = np.array([goal])
    if task.p_success == 1.0:
        values, _ = bfs_values(roadmap.neighbors, mask, goals, task.gamma)
    else:
        values, _ = value_iteration(roadmap.neighbors, mask, goals, task.gamma, task.p_success)
    return q_values(roadmap.neighbors, mask, goals, values, task.gamma, task.p_success)[0]


def centred_mask(features: np.ndarray, part: LearnedPartition, scale: float) -> np.ndarray:
    """States within ``scale x zeta`` of where the demonstration was in the band."""
    return _within(features, part, part.band_centre, scale)


def _plan_mask(
    roadmap: Roadmap, part: LearnedPartition, allowed, source, goal, band_scale, scales
) -> tuple[np.ndarray, float | None]:
    """The narrowest centred sub-band of the band (``scales`` ascending, the band itself last)
    that links ``source`` to ``goal``."""
    band = _leg_mask(roadmap, part, allowed, band_scale)
    for scale in scales:
        mask = (
            band.copy()
            if scale >= band_scale
            else band & centred_mask(roadmap.features, part, scale)
        )
        mask[goal] = True
        if reachable(roadmap.neighbors, mask, source)[goal]:
            return mask, scale
    mask = allowed.copy()
    mask[goal] = True
    return mask, None


def _tie_scores(roadmap: Roadmap, part: LearnedPartition, goal: int, constrained: bool):
    if constrained:
        dev = (roadmap.features[:, part.columns] - part.band_centre) / part.zeta
        return np.sum(dev**2, axis=1)
    return np.linalg.norm(roadmap.states - roadmap.states[goal], axis=1)


def _walk(neighbors, q, scores, source, goal, max_steps) -> list[int]:
    """Greedy actions from ``source``; ties to the lowest score; stops at ``goal`` or stuck."""
    path, s = [source], source
    while s != goal and len(path) <= max_steps:
        nb = neighbors[s]
        qs = np.where(nb != s, q[s], -np.inf)
        best = np.flatnonzero(qs >= qs.max() - 1e-9 * max(1.0, abs(qs.max())))
        if not np.isfinite(qs.max()) or qs.max() <= 0:
            break  # no successor leads to the goal: stuck, reported by the caller
        s = int(nb[best[np.argmin(scores[nb[best]])]])
        path.append(s)
    return path


def _map_leg(roadmap, part, allowed, source, cfg, target):
    """Mapped (state, feature distance, scale): the subgoal, or the given ``target`` state."""
    constrained = part.columns.size > 0
    scales = [1.0, *cfg.relax] if constrained else [None]
    if target is not None:
        for scale in scales:
            mask = _leg_mask(roadmap, part, allowed, scale)
            mask[target] = True
            if reachable(roadmap.neighbors, mask, source)[target]:
                return target, float("nan"), scale
        return target, float("nan"), None  # constraint dropped
    mapped = _map_subgoal(roadmap, part, allowed, source, scales, cfg.feature_tolerance)
    if constrained and (mapped is None or mapped[2] != 1.0):
        # No scale linked the subgoal: without the constraint it may still be reachable.
        free = _map_subgoal(roadmap, part, allowed, source, [None], cfg.feature_tolerance)
        if mapped is None or (free is not None and free[1] + cfg.feature_tolerance < mapped[1]):
            mapped = free
    return mapped


def _replay_leg(roadmap, task, part, allowed, source, cfg, steps_left, target=None):
    constrained = part.columns.size > 0
    mapped = _map_leg(roadmap, part, allowed, source, cfg, target)
    if mapped is None:
        return [source], Leg(source, float("inf"), constrained, None, None, 0, False)
    goal, dist, scale = mapped
    if target is None and cfg.skip_distance is not None and dist > cfg.skip_distance:
        return [source], Leg(goal, dist, constrained, None, None, 0, True, skipped=True)
    if scale is None:
        mask, plan_scale = allowed.copy(), None
        mask[goal] = True
    else:
        tight = [s * scale for s in cfg.tighten if s * scale < scale] + [scale]
        mask, plan_scale = _plan_mask(roadmap, part, allowed, source, goal, scale, tight)
    q = _leg_values(roadmap, mask, goal, task)
    scores = _tie_scores(roadmap, part, goal, constrained and plan_scale is not None)
    path = _walk(roadmap.neighbors, q, scores, source, goal, steps_left)
    leg = Leg(goal, dist, constrained, scale, plan_scale, len(path) - 1, path[-1] == goal)
    return path, leg


def count_collisions(world: World, points: np.ndarray) -> int:
    """Visited points inside a wall plus moves between consecutive points that cross one."""
    inside = int(np.sum(world.in_collision(points)))
    if len(points) < 2:
        return inside
    return inside + int(np.sum(world.blocked(points[:-1], points[1:])))


def rollout(task: LearnedTask, world: World, roadmap: Roadmap, cfg: PredictConfig) -> Prediction:
    """Replay ``task`` on a given roadmap of ``world`` from its start state.

    Parameters
    ----------
    task : LearnedTask
        The learned partitions, in order.
    world : World
        The world the roadmap covers (for the collision check).
    roadmap : Roadmap
        Its roadmap; ``roadmap.features`` must be of the task's kind.
    cfg : PredictConfig
        Band schedules, step limit.

    Returns
    -------
    Prediction
    """
    cfg.validate()
    check_features(task, roadmap.feature_names, world.source)
    t0 = time.perf_counter()
    allowed = (
        ~roadmap.collision if cfg.avoid_collision_states else np.ones(len(roadmap.states), bool)
    )
    visited, legs, s = [roadmap.start], [], roadmap.start
    for part in task.partitions:
        path, leg = _replay_leg(roadmap, task, part, allowed, s, cfg, cfg.max_steps - len(visited))
        visited += path[1:]
        legs.append(leg)
        s = path[-1]
        if not leg.reached or s == roadmap.goal:
            break  # stuck, or the task is done: the goal ends a replay whatever legs remain
    if task.finish is not None and legs and legs[-1].reached and s != roadmap.goal:
        # The closing leg goes to the world's goal itself, in the band where it links.
        steps_left = cfg.max_steps - len(visited)
        path, leg = _replay_leg(
            roadmap, task, task.finish, allowed, s, cfg, steps_left, roadmap.goal
        )
        visited += path[1:]
        legs.append(leg._replace(finish=True))
    visited = np.asarray(visited, dtype=np.int64)
    points = roadmap.states[visited]
    near_goal = np.linalg.norm(points[-1] - world.goal) <= _goal_tolerance(roadmap)
    return Prediction(
        roadmap=roadmap,
        visited=visited,
        legs=tuple(legs),
        reached_goal=bool(all(leg.reached for leg in legs) and near_goal),
        collisions=count_collisions(world, points),
        seconds={"rollout": time.perf_counter() - t0},
    )


def _goal_tolerance(roadmap: Roadmap) -> float:
    """One edge: the goal counts as reached from any state adjacent to it."""
    goal_nb = roadmap.neighbors[roadmap.goal]
    return float(
        np.max(np.linalg.norm(roadmap.states[goal_nb] - roadmap.states[roadmap.goal], axis=1))
    )


def predict(task: LearnedTask, world: World, cfg: PredictConfig | None = None, progress=False):
    """Build ``world``'s roadmap (seeded by ``cfg.seed``) and replay ``task`` on it.

    Returns
    -------
    Prediction
    """
    cfg = cfg or PredictConfig()
    cfg.validate()
    check_features(task, feature_names(world), world.source)
    t0 = time.perf_counter()
    rm_cfg = dataclasses.replace(cfg.roadmap, seed=cfg.seed)
    roadmap = build_roadmap(world, rm_cfg, progress=progress)
    built = time.perf_counter() - t0
    pred = rollout(task, world, roadmap, cfg)
    return pred._replace(seconds={"roadmap": built, **pred.seconds})


def legs_to_dicts(pred: Prediction) -> list[dict[str, Any]]:
    """Per-leg facts as plain dicts (for JSON output)."""
    out = []
    for leg in pred.legs:
        d = leg._asdict()
        d["subgoal_position"] = pred.roadmap.states[leg.subgoal].tolist()
        d["feature_distance"] = (
            None if not np.isfinite(leg.feature_distance) else d["feature_distance"]
        )
        d["relaxed"] = leg.band_scale is not None and leg.band_scale > 1
        d["dropped_constraint"] = leg.constrained and leg.band_scale is None
        out.append(d)
    return out


def leg_counts(pred: Prediction) -> dict[str, int]:
    """How many legs needed a widened band, and how many lost their constraint."""
    legs = legs_to_dicts(pred)
    return {
        "relaxed_legs": sum(leg["relaxed"] for leg in legs),
        "dropped_constraints": sum(leg["dropped_constraint"] for leg in legs),
    }
