"""Prediction as a job: a saved run and a new world in, a trajectory and its metrics out."""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.metrics import dtw_scores
from cbnirl.analysis.store.io import atomic_write_json, atomic_write_text
from cbnirl.analysis.store.provenance import provenance
from cbnirl.analysis.store.run import Run
from cbnirl.inference.replay.predict import (
    PredictConfig,
    Prediction,
    leg_counts,
    legs_to_dicts,
    predict,
)
from cbnirl.inference.replay.task import LearnedTask, task_from_mode, task_to_dict
from cbnirl.sim.plane.demos import reference_path
from cbnirl.sim.plane.roadmap import RoadmapConfig
from cbnirl.sim.plane.worlds import World


def run_task(run: Run) -> LearnedTask:
    """The learned task of a run: its posterior mode, partitions ordered along the demo."""
    return task_from_mode(run.problem, run.layout, run.result.mode)


def predict_config(run: Run, seed: int = 0, **overrides: Any) -> PredictConfig:
    """Prediction settings of a run: its roadmap settings, with the per-world ones re-derived
    for the new world (``sigma``, ``uniform_fraction``) and the roadmap seeded by ``seed``."""
    rm = dict(run.config["problem"]["roadmap"])
    rm.update(sigma=None, uniform_fraction=None, seed=seed)
    rm.update(
        {
            k[len("roadmap_") :]: overrides.pop(k)
            for k in list(overrides)
            if k.startswith("roadmap_")
        }
    )
    return PredictConfig(seed=seed, roadmap=RoadmapConfig(**rm), **overrides)


def prediction_metrics(world: World, pred: Prediction, n_subgoals: int) -> dict[str, Any]:
    """Steps, success, collisions and DTW to the world's reference path (where it has one)."""
    ref = reference_path(world)
    out: dict[str, Any] = {
        "steps": int(len(pred.visited) - 1),
        "reached_goal": pred.reached_goal,
        "collisions": pred.collisions,
        "n_subgoals": n_subgoals,
        **leg_counts(pred),
        "dtw": None,
        "dtw_per_point": None,
    }
    if ref is not None:
        out.update(dtw_scores(pred.positions, ref), dtw_reference_points=len(ref))
    return out


def predict_run(
    run: Run, world: World, cfg: PredictConfig, progress: bool = False
) -> tuple[Prediction, dict[str, Any]]:
    """Replay a run's task in ``world``; the prediction and its metrics."""
    task = run_task(run)
    pred = predict(task, world, cfg, progress=progress)
    return pred, prediction_metrics(world, pred, len(task.partitions))


def trajectory_csv(points: np.ndarray) -> str:
    """CSV text with the header ``x,y``, one row per visited state."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["x", "y"])
    writer.writerows([[repr(float(x)), repr(float(y))] for x, y in points])
    return buf.getvalue()


def write_prediction(
    out: str | Path,
    run_dir: str | Path,
    world,
    pred: Prediction,
    metrics: dict,
    cfg,
    csv_text: str | None = None,
) -> tuple[Path, Path]:
    """Write the trajectory CSV (``csv_text``, default :func:`trajectory_csv` of the positions)
    and, beside it, a JSON record (metrics, legs, config, seed, versions, commit); both
    atomically."""
    out = Path(out)
    record_path = out.with_suffix(".json")
    config = {
        "run": str(run_dir),
        "world": world.to_dict(),
        "predict": dataclasses.asdict(cfg),
    }
    text = trajectory_csv(pred.positions) if csv_text is None else csv_text
    atomic_write_text(out, text)
    atomic_write_json(
        record_path,
        {
            "metrics": metrics,
            "legs": legs_to_dicts(pred),
            "seconds": pred.seconds,
            "config": config,
            "provenance": provenance(config, cfg.seed),
        },
    )
    return out, record_path


def task_record(run: Run) -> dict[str, Any]:
    """The run's learned task as JSON."""
    return task_to_dict(run_task(run))
