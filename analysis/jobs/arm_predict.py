"""Prediction on a pipe: a saved run's task replayed on a new pipe's tool-pose roadmap.

The learned subgoals are mapped by their (coordinate-free) pipe features, each leg runs in its
partition's band, exactly as in 2D (:mod:`cbnirl.inference.replay.predict`); what differs is the
roadmap (5D tool poses) and what counts as success: the clamp ends at the far end, touched the
pipe nowhere (visited poses and densely interpolated moves, MuJoCo contacts) and stayed
threaded on it (the centre line through the ring) from the opening on. The replay itself is
:mod:`cbnirl.inference.replay.tool`; this module adds the run settings, metrics and files.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.predict import run_task, write_prediction
from cbnirl.analysis.store.run import Run
from cbnirl.inference.replay.predict import PredictConfig, Prediction, leg_counts
from cbnirl.inference.replay.task import LearnedTask
from cbnirl.inference.replay.tool import constraint_violations, predict_pipe
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig
from cbnirl.sim.tool.space import split

POSE_HEADER = ("x", "y", "z", "ux", "uy", "uz")


# Feature distance beyond which a subgoal has no counterpart in a new pipe (PredictConfig.
# skip_distance). On Table 1's fits the legs' feature distances fall well below 0.5, except for
# a subgoal that lies outside its own partition's band and has no match in any pipe.
ARM_SKIP_DISTANCE = 0.5


def pipe_predict_config(run: Run, seed: int = 0, **overrides: Any) -> PredictConfig:
    """Prediction settings of a pipe run: its tool-roadmap settings, seeded by ``seed``."""
    rm = dict(run.config["problem"]["roadmap"])
    rm["seed"] = seed
    rm.update({k[8:]: overrides.pop(k) for k in list(overrides) if k.startswith("roadmap_")})
    overrides.setdefault("skip_distance", ARM_SKIP_DISTANCE)
    return PredictConfig(seed=seed, roadmap=ToolRoadmapConfig(**rm), **overrides)


def pipe_metrics(world: PipeWorld, task: LearnedTask, pred: Prediction) -> dict[str, Any]:
    """Success and its parts: far end reached, collisions, threading, constraint violations."""
    f = pred.roadmap.features[pred.visited]
    # Threaded: from the last pose before the opening (progress 0) on, the clamp's centre stays
    # within the ring's inner radius of the centre line; a path that never passes the opening is
    # measured from its start.
    before = np.flatnonzero(f[:, 0] <= 0.0)
    along = np.zeros(len(f), bool)
    along[(before[-1] if len(before) else 0) :] = True
    along &= f[:, 0] < 1.0
    inner = CLAMP_RADIUS - CLAMP_TUBE  # the pipe passes through the ring: centre within it
    max_align = float(f[along, 2].max()) if along.any() else 0.0
    max_orient = float(f[along, 3].max()) if along.any() else 0.0
    threaded = bool(max_align < inner)
    reached = bool(pred.reached_goal)
    return {
        "steps": int(len(pred.visited) - 1),
        "reached_far_end": reached,
        "final_progress": float(f[-1, 0]),
        "collisions": int(pred.collisions),
        "constraint_violations": constraint_violations(task, pred),
        "threaded": threaded,
        "max_centre_alignment": max_align,
        "max_relative_orientation": max_orient,
        "success": bool(reached and pred.collisions == 0 and threaded),
        "n_subgoals": len(task.partitions),
        **leg_counts(pred),
    }


def predict_pipe_run(
    run: Run, world: PipeWorld, cfg: PredictConfig, progress: bool = False
) -> tuple[LearnedTask, Prediction, dict[str, Any]]:
    """Replay a pipe run's task on ``world``: the task, the prediction and its metrics."""
    task = run_task(run)
    pred = predict_pipe(task, world, cfg, progress=progress)
    return task, pred, pipe_metrics(world, task, pred)


def poses_csv(states: np.ndarray, weight: float) -> str:
    """CSV text with the header ``x,y,z,ux,uy,uz``, one row per pose (unit axes)."""
    p, u = split(states, weight)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(POSE_HEADER)
    writer.writerows([[repr(float(v)) for v in row] for row in np.hstack([p, u])])
    return buf.getvalue()


def write_pipe_prediction(
    out: str | Path, run_dir: str | Path, world: PipeWorld, pred: Prediction, metrics, cfg
) -> tuple[Path, Path]:
    """The pose CSV and, beside it, the record :func:`write_prediction` writes."""
    text = poses_csv(pred.positions, world.weight)
    return write_prediction(out, run_dir, world, pred, metrics, cfg, csv_text=text)
