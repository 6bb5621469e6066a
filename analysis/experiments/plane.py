"""The 2D experiments of the paper (Sec. 5, Fig. 3 and 4) as sweep tasks.

Each function here is one task of a sweep (:mod:`cbnirl.analysis.jobs.sweep`): plain JSON-able
arguments in, a JSON-able dict out, everything seeded. The paper_repro scripts only list tasks
and summarise their results. Workers import this module by name, so JAX is loaded in the
workers, not in the parent.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.jobs.predict import run_task
from cbnirl.analysis.metrics import dtw_scores
from cbnirl.analysis.store.run import Run
from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.inference.replay.predict import (
    PredictConfig,
    count_collisions,
    leg_counts,
    legs_to_dicts,
    rollout,
)
from cbnirl.inference.replay.task import task_from_dict, task_to_dict
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.demos import reference_path
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig, build_roadmap
from cbnirl.sim.plane.worlds import World

MODEL_METHODS = ("cbnirl", "bnirl")
BASELINES = ("maxent", "deepmaxent")
PASSAGE_BOX = {"h": (0.5, 3.0), "w": (0.5, 3.0), "theta0": (-np.pi, np.pi)}


def run_roadmap(run: Run) -> Roadmap:
    """The training roadmap of a run, rebuilt from its problem arrays."""
    p = run.problem
    return Roadmap(
        p.states, p.neighbors, p.features, p.feature_names, p.start, p.goal,
        run.world.in_collision(p.states),
    )  # fmt: skip


def _fit(world: World, method: str, eta: float, seed: int, sampler: dict) -> Run:
    problem_cfg = ProblemConfig(roadmap=RoadmapConfig(n_states=sampler["n_states"], seed=seed))
    fit_cfg = FitConfig(
        method=method,
        eta=eta,
        seed=seed,
        chains=sampler["chains"],
        warmup=sampler["warmup"],
        samples=sampler["samples"],
        num_slots=sampler.get("truncation", 10),
    )
    return fit_world(world, None, problem_cfg, fit_cfg, progress=False)


def _model_trial(world, method, eta, seed, sampler) -> dict[str, Any]:
    t0 = time.perf_counter()
    run = _fit(world, method, eta, seed, sampler)
    fitted = time.perf_counter() - t0
    roadmap = run_roadmap(run)
    pred = rollout(run_task(run), world, roadmap, PredictConfig(seed=seed))
    mode = run.result.mode
    return {
        "n_subgoals": len(mode.partitions),
        "truncation_hits": float(np.mean(run.result.derived.n_partitions >= sampler["truncation"])),
        "count_distribution": {str(k): v for k, v in mode.count_distribution.items()},
        "n_subgoals_mean": float(run.result.derived.n_subgoals.mean()),
        "floor_path": roadmap.states[run.visited].tolist(),
        "path": pred.positions.tolist(),
        "reached_goal": pred.reached_goal,
        "collisions": pred.collisions,
        "legs": legs_to_dicts(pred),
        "seconds": {"fit": fitted, **pred.seconds},
    }


def _baseline_trial(world, method, seed, sampler) -> dict[str, Any]:
    from cbnirl.inference import baselines  # JAX/optax: loaded only by baseline tasks

    t0 = time.perf_counter()
    rm_cfg = RoadmapConfig(n_states=sampler["n_states"], seed=seed)
    prep = prepare(world, None, ProblemConfig(roadmap=rm_cfg), progress=False)
    rm = prep.roadmap
    inputs = (rm.neighbors, rm.features, rm.start, rm.goal, prep.demo.visited)
    if method == "maxent":
        res = baselines.fit_maxent(*inputs, baselines.MaxEntConfig(seed=seed))
    else:
        res = baselines.fit_deep_maxent(*inputs, baselines.DeepMaxEntConfig(seed=seed))
    out = baselines.greedy_rollout(rm.neighbors, res.reward, rm.start, rm.goal, max_steps=2000)
    points = rm.states[np.asarray(out.states)]
    return {
        "n_subgoals": None,
        "floor_path": rm.states[prep.demo.visited].tolist(),
        "path": points.tolist(),
        "reached_goal": bool(out.reached_goal),
        "stop": out.stop,
        "collisions": count_collisions(world, points),
        "seconds": {"fit": time.perf_counter() - t0},
    }


def semicircle_trial(
    method: str, eta: float | None, seed: int, n_states: int = 5000,
    chains: int = 4, warmup: int = 500, samples: int = 3000, truncation: int = 10,
) -> dict[str, Any]:  # fmt: skip
    """Fig. 4 left, one point: learn in the semicircle and replay in it (same roadmap).

    Returns the number of subgoals, the trajectory, its DTW to the demonstration, and the
    floor: the DTW of the demonstration's own projection onto the roadmap.
    """
    world = semicircle()
    sampler = {"n_states": n_states, "chains": chains, "warmup": warmup, "samples": samples}
    sampler["truncation"] = truncation
    if method in MODEL_METHODS:
        out = _model_trial(world, method, float(eta), seed, sampler)
    elif method in BASELINES:
        out = _baseline_trial(world, method, seed, sampler)
    else:
        raise ValueError(f"method: expected one of {MODEL_METHODS + BASELINES}, got {method!r}")
    ref = reference_path(world)
    out.update(dtw_scores(np.asarray(out["path"]), ref))
    out.update(dtw_scores(np.asarray(out["floor_path"]), ref, prefix="floor_"))
    return {"method": method, "eta": eta, "seed": seed, **out}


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
    run = _fit(world, method, eta, seed, sampler)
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


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file: ties sweep tasks to the exact learned tasks they replay."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def passage_test(
    index: int, h: float, w: float, theta0: float, tasks_file: str, tasks_sha256: str,
    seed: int = 0, n_states: int = 5000, keep_paths: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Fig. 4 right, testing: replay every learned task in one new passage (one roadmap).

    ``tasks_file`` holds ``{label: task dict}``; its digest must match ``tasks_sha256``.
    ``keep_paths`` adds each trajectory and its subgoal positions (for figures).
    """
    if file_digest(tasks_file) != tasks_sha256:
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
