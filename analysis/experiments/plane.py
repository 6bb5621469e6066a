"""The 2D trials that Fig. 3 and Fig. 4 share: fit a method on a world and replay the result.

A method's trial is its entry's in :data:`cbnirl.analysis.methods.PLANE_METHODS`
(:func:`model_trial`, :func:`maxent_trial`, :func:`deep_maxent_trial`); the artefact modules
(:mod:`~cbnirl.analysis.experiments.fig4_left`, :mod:`~cbnirl.analysis.experiments.fig4_right`)
call them from their sweep tasks. Workers import these modules by name, so JAX is loaded in the
workers, not in the parent.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.jobs.predict import run_task
from cbnirl.analysis.methods import PlaneMethod
from cbnirl.analysis.store.run import Run
from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.inference.replay.predict import (
    PredictConfig,
    count_collisions,
    legs_to_dicts,
    rollout,
)
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig
from cbnirl.sim.plane.worlds import World


def run_roadmap(run: Run) -> Roadmap:
    """The training roadmap of a run, rebuilt from its problem arrays."""
    p = run.problem
    return Roadmap(
        p.states, p.neighbors, p.features, p.feature_names, p.start, p.goal,
        run.world.in_collision(p.states),
    )  # fmt: skip


def fit_plane_run(world: World, method: str, eta: float, seed: int, sampler: dict) -> Run:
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
    run = fit_plane_run(world, method.model, float(eta), seed, sampler)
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
