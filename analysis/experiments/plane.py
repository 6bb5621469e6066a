"""The 2D experiments of the paper (Sec. 5, Fig. 3 and 4) as sweep tasks.

Each function here is one task of a sweep (:mod:`cbnirl.analysis.jobs.sweep`): plain JSON-able
arguments in, a JSON-able dict out, everything seeded. The paper_repro scripts only list tasks
and summarise their results. A method's trial is its entry's in
:data:`cbnirl.analysis.methods.PLANE_METHODS` (:func:`model_trial`, :func:`maxent_trial`,
:func:`deep_maxent_trial`). Workers import this module by name, so JAX is loaded in the
workers, not in the parent.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.jobs.predict import run_task
from cbnirl.analysis.methods import PlaneMethod, plane_method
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


def model_trial(
    world: World, method: PlaneMethod, eta: float | None, seed: int, sampler: dict[str, Any]
) -> dict[str, Any]:
    """A model's trial: fit ``method.model`` at ``eta`` on ``world`` and replay the learned task
    on the training roadmap."""
    t0 = time.perf_counter()
    run = _fit(world, method.model, float(eta), seed, sampler)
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


def _baseline_trial(world: World, seed: int, sampler: dict[str, Any], fit: Callable) -> dict:
    # ``fit(neighbors, features, start, goal, visited)``: the baseline's result, with a reward.
    from cbnirl.inference.baselines import greedy_rollout  # JAX/optax: baseline tasks only

    t0 = time.perf_counter()
    rm_cfg = RoadmapConfig(n_states=sampler["n_states"], seed=seed)
    prep = prepare(world, None, ProblemConfig(roadmap=rm_cfg), progress=False)
    rm = prep.roadmap
    res = fit(rm.neighbors, rm.features, rm.start, rm.goal, prep.demo.visited)
    out = greedy_rollout(rm.neighbors, res.reward, rm.start, rm.goal, max_steps=2000)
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


def maxent_trial(
    world: World, method: PlaneMethod, eta: float | None, seed: int, sampler: dict[str, Any]
) -> dict[str, Any]:
    """MaxEnt's trial (no eta): fit the reward on the roadmap, follow its greedy policy."""
    from cbnirl.inference.baselines import MaxEntConfig, fit_maxent

    return _baseline_trial(
        world, seed, sampler, lambda *inputs: fit_maxent(*inputs, MaxEntConfig(seed=seed))
    )


def deep_maxent_trial(
    world: World, method: PlaneMethod, eta: float | None, seed: int, sampler: dict[str, Any]
) -> dict[str, Any]:
    """Deep MaxEnt's trial (no eta): as :func:`maxent_trial` with an MLP reward."""
    from cbnirl.inference.baselines import DeepMaxEntConfig, fit_deep_maxent

    return _baseline_trial(
        world, seed, sampler, lambda *inputs: fit_deep_maxent(*inputs, DeepMaxEntConfig(seed=seed))
    )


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
    entry = plane_method(method)  # the registry's (cbnirl.analysis.methods.PLANE_METHODS)
    out = entry.resolve()(world, entry, eta, seed, sampler)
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
