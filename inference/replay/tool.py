"""Replaying a learned task on a pipe's tool-pose roadmap (the 5D counterpart of
:func:`cbnirl.inference.replay.predict.predict`).

The learned subgoals are mapped by their (coordinate-free) pipe features and each leg runs in
its partition's band exactly as in 2D; moves are checked for contact on a dense interpolation,
lazily (only the moves a path uses): one that sweeps the ring through the pipe is removed and
the replay redone.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cbnirl.inference.replay.predict import (
    PredictConfig,
    Prediction,
    band_mask,
    check_features,
    rollout,
)
from cbnirl.inference.replay.task import LearnedTask
from cbnirl.sim.pipe.world import TOOL_FEATURES, PipeWorld
from cbnirl.sim.tool.roadmap import RoadmapBuilder, build_tool_roadmap


def predict_pipe(
    task: LearnedTask,
    world: PipeWorld,
    cfg: PredictConfig,
    progress: bool = False,
    build: RoadmapBuilder = build_tool_roadmap,
) -> Prediction:
    """Build the pipe world's tool-pose roadmap (seeded by ``cfg.seed``) and replay ``task``.

    ``build`` is called as :func:`~cbnirl.sim.tool.roadmap.build_tool_roadmap` is (a cache of
    roadmaps shared between plans passes its own).
    """
    cfg.validate()
    check_features(task, TOOL_FEATURES, world.source)
    t0 = time.perf_counter()
    rm_cfg = dataclasses.replace(cfg.roadmap, seed=cfg.seed)
    roadmap = build(world, rm_cfg, progress=progress)
    built = time.perf_counter() - t0
    pred, repaired = lazy_rollout(task, world, roadmap, cfg)
    return pred._replace(seconds={"roadmap": built, **pred.seconds, "repaired_edges": repaired})


MAX_REPAIRS = 50


def lazy_rollout(task: LearnedTask, world: PipeWorld, roadmap, cfg: PredictConfig):
    """Roll out, and while a move of the path sweeps the clamp through the pipe, remove that
    action and roll out again (lazy PRM): the swept check costs ~10 collision queries per edge,
    so checking only the edges a path uses is far cheaper than checking all 60k.

    Returns the prediction and the number of actions removed.
    """
    nb = roadmap.neighbors.copy()
    removed = 0
    for _ in range(MAX_REPAIRS):
        pred = rollout(task, world, roadmap._replace(neighbors=nb), cfg)
        a, b = pred.visited[:-1], pred.visited[1:]
        hit = np.flatnonzero(world.blocked(roadmap.states[a], roadmap.states[b]))
        if len(hit) == 0:
            break
        for i in hit:  # the move a -> b is not an action any more (its slot stays put)
            nb[a[i]][nb[a[i]] == b[i]] = a[i]
        removed += len(hit)
    return pred, removed


def leg_of_step(pred: Prediction) -> np.ndarray:
    """``(T - 1,)`` index of the leg that made each move."""
    return np.repeat(np.arange(len(pred.legs)), [leg.steps for leg in pred.legs])


def constraint_violations(task: LearnedTask, pred: Prediction) -> int:
    """Moves that end outside their leg's learned band (at the learned zeta)."""
    feats = pred.roadmap.features[pred.visited[1:]]
    legs = leg_of_step(pred)[: len(feats)]
    count = 0
    for j, leg in enumerate(pred.legs):
        part = task.finish if leg.finish else task.partitions[j]
        if part.columns.size == 0:
            continue
        sel = legs == j
        count += int((~band_mask(feats[sel], part, 1.0)).sum())
    return count
