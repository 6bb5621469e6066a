"""Fig. 4 right: learn in one passage, replay in 1,000 random new ones: the passages, the
training and test sweep tasks, the table rows and the figure.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cbnirl.analysis.experiments.plane import fit_plane_run  # noqa: E402
from cbnirl.analysis.experiments.scripts import stats  # noqa: E402
from cbnirl.analysis.jobs.predict import run_task  # noqa: E402
from cbnirl.analysis.methods import PLANE_METHODS  # noqa: E402
from cbnirl.analysis.metrics import dtw_scores  # noqa: E402
from cbnirl.analysis.store.io import file_sha256  # noqa: E402
from cbnirl.inference.replay.predict import (  # noqa: E402
    PredictConfig,
    leg_counts,
    legs_to_dicts,
    rollout,
)
from cbnirl.inference.replay.task import task_from_dict, task_to_dict  # noqa: E402
from cbnirl.sim.plane.builtins import sinusoid  # noqa: E402
from cbnirl.sim.plane.demos import reference_path  # noqa: E402
from cbnirl.sim.plane.roadmap import RoadmapConfig, build_roadmap  # noqa: E402

PASSAGE_BOX = {"h": (0.5, 3.0), "w": (0.5, 3.0), "theta0": (-np.pi, np.pi)}


def random_passages(n: int, seed: int) -> list[dict[str, float]]:
    """``n`` passage parameters drawn uniformly from the paper's box."""
    rng = np.random.default_rng(seed)
    draws = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in PASSAGE_BOX.items()}
    return [{k: float(v[i]) for k, v in draws.items()} for i in range(n)]


def passage_fit(
    method: str, eta: float, seed: int, h: float, w: float, theta0: float, n_states: int = 5000,
    chains: int = 4, warmup: int = 500, samples: int = 3000, truncation: int = 10,
) -> dict[str, Any]:  # fmt: skip
    """Fig. 4 right, training: learn from the demonstration of one passage."""
    sampler = {"n_states": n_states, "chains": chains, "warmup": warmup, "samples": samples}
    sampler["truncation"] = truncation
    world = sinusoid(h, w, theta0)
    t0 = time.perf_counter()
    run = fit_plane_run(world, method, eta, seed, sampler)
    task = run_task(run)
    return {
        "method": method,
        "eta": eta,
        "n_subgoals": len(run.result.mode.partitions),
        "replayed_partitions": len(task.partitions),
        "truncation_hits": float(np.mean(run.result.derived.n_partitions >= truncation)),
        "count_distribution": {str(k): v for k, v in run.result.mode.count_distribution.items()},
        "task": task_to_dict(task),
        "seconds": time.perf_counter() - t0,
    }


def passage_test(
    index: int, h: float, w: float, theta0: float, tasks_file: str, tasks_sha256: str,
    seed: int = 0, n_states: int = 5000, keep_paths: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Fig. 4 right, testing: replay every learned task in one new passage (one roadmap).

    ``tasks_file`` holds ``{label: task dict}``; its digest must match ``tasks_sha256``.
    ``keep_paths`` adds each trajectory and its subgoal positions (for figures).
    """
    if file_sha256(tasks_file) != tasks_sha256:
        raise ValueError(f"{tasks_file}: changed since the sweep was planned (digest differs)")
    tasks = {k: task_from_dict(v) for k, v in json.loads(Path(tasks_file).read_text()).items()}
    world = sinusoid(h, w, theta0)
    t0 = time.perf_counter()
    roadmap = build_roadmap(world, RoadmapConfig(n_states=n_states, seed=seed), progress=False)
    built = time.perf_counter() - t0
    ref = reference_path(world)
    results = {}
    for label, task in tasks.items():
        pred = rollout(task, world, roadmap, PredictConfig(seed=seed))
        results[label] = {
            **dtw_scores(pred.positions, ref),
            "reached_goal": pred.reached_goal,
            "collisions": pred.collisions,
            "steps": int(len(pred.visited) - 1),
            **leg_counts(pred),
        }
        if keep_paths:
            results[label]["path"] = pred.positions.tolist()
            results[label]["subgoals"] = [leg["subgoal_position"] for leg in legs_to_dicts(pred)]
    return {
        "index": index,
        "params": {"h": h, "w": w, "theta0": theta0},
        "results": results,
        "seconds": {"roadmap": built, "total": time.perf_counter() - t0},
    }


def fig4_right_rows(records: list[dict[str, Any]], fits: dict[str, dict]) -> list[dict[str, Any]]:
    """One row per learned task (method, eta) over all test passages."""
    rows = []
    for label, fit in sorted(fits.items(), key=lambda kv: (kv[1]["method"], kv[1]["eta"])):
        rs = [r["results"][label] for r in records if label in r["results"]]
        d = stats([r["dtw"] for r in rs])
        rows.append(
            {
                "method": fit["method"],
                "eta": fit["eta"],
                "subgoals": fit["n_subgoals"],
                "passages": len(rs),
                "dtw_total_mean": d["mean"],
                "dtw_total_std": d["std"],
                "dtw_total_median": d["median"],
                "dtw_per_point_mean": float(np.mean([r["dtw_per_point"] for r in rs])),
                "dtw_resampled_mean": float(np.mean([r["dtw_resampled"] for r in rs])),
                "reached_goal": float(np.mean([r["reached_goal"] for r in rs])),
                "collisions": int(sum(r["collisions"] for r in rs)),
                "relaxed_legs": int(sum(r["relaxed_legs"] for r in rs)),
                "dropped_constraints": int(sum(r["dropped_constraints"] for r in rs)),
            }
        )
    return rows


def fig4_right_figure(rows: list[dict[str, Any]], records: list[dict], fits: dict) -> plt.Figure:
    """DTW distributions per (method, eta) over the test passages, subgoal counts annotated."""
    fig, ax = plt.subplots(figsize=(9, 4.8))
    labels = [k for k, _ in sorted(fits.items(), key=lambda kv: (kv[1]["eta"], kv[1]["method"]))]
    data = [[r["results"][k]["dtw"] for r in records if k in r["results"]] for k in labels]
    parts = ax.boxplot(data, showfliers=False, patch_artist=True)
    for patch, k in zip(parts["boxes"], labels, strict=True):
        patch.set_facecolor(PLANE_METHODS[fits[k]["method"]].colour)
        patch.set_alpha(0.5)
    ax.set_xticks(range(1, len(labels) + 1))
    ticks = [
        f"{PLANE_METHODS[fits[k]['method']].label}\neta={fits[k]['eta']:g}\n"
        f"{fits[k]['n_subgoals']} subgoals"
        for k in labels
    ]
    ax.set_xticklabels(ticks, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("DTW to the reference path (total)")
    n = max((len(d) for d in data), default=0)
    ax.set_title(f"Fig. 4 right: {n} random sinusoidal passages, trained on one")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig
