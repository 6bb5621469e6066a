"""Plans of the clamp task from sampled initial poses (paper Table 1), one method on one pipe.

:func:`plan_initial_poses` draws ``n_poses`` initial clamp poses about the pipe's opening
(:func:`~cbnirl.sim.arm.initial_poses.sample_initial_poses`, seeded), each with its arm
configuration, and plans the chosen ones with one method of
:func:`cbnirl.analysis.methods.arm_plan_methods` (its planner in
:mod:`cbnirl.analysis.jobs.arm_planners`):

- ``learned``: TO + the run's learned task (:func:`~cbnirl.inference.planning.plan_task`):
  TO+CBN-IRL for a CBN-IRL run, TO+BN-IRL for a BN-IRL run (the same code; BN-IRL's task has no
  constraints). The task is the posterior mode with rule ``"own+held"``
  (:func:`~cbnirl.analysis.jobs.arm_planners.arm_task`: each partition's own constraint, or, for
  an unconstrained one, the constraint most of the way to its subgoal held; plus every other band
  of the mode the demonstration held all the way; and an entry leg where the demonstration
  enters a band late).
- ``human``: TO + the hand-written far-end goal
  (:func:`~cbnirl.inference.planning.plan_far_end`).
- ``maxent``: TO + a MaxEnt reward on the tool features
  (:mod:`cbnirl.inference.baselines.arm_maxent`), fitted on the run's demonstration or read from
  a file.
- ``dijkstra``: the roadmap baseline
  (:func:`~cbnirl.inference.baselines.arm_dijkstra.plan_dijkstra`).

Pose ``k``'s replay and Dijkstra roadmaps are seeded ``seed + k``. Sampling the same
``(n_poses, seed)`` gives the same poses, so a sweep can plan a sample in chunks
(``pose_indices``). The result is JSON-able: one record per pose and a summary; the function is
also a sweep task (``"cbnirl.analysis.jobs.arm_plan:plan_initial_poses"``).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from cbnirl.analysis.jobs.arm_planners import Planner, PlannerInputs
from cbnirl.analysis.methods import LEARNED, arm_label, arm_plan_methods, arm_planner
from cbnirl.analysis.store.io import file_sha256
from cbnirl.inference.planning import TaskPlan
from cbnirl.sim.arm.initial_poses import InitialPoses, sample_initial_poses
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld, load_pipe_world, pipe_world
from cbnirl.sim.tool.space import split

TASK_FN = "cbnirl.analysis.jobs.arm_plan:plan_initial_poses"


def run_digest(run_dir: str | Path) -> str:
    """The digest that identifies a run's learned task: that of its ``mode.json`` (config.json
    holds a creation time; the posterior mode and the problem it indexes fix the task)."""
    return file_sha256(Path(run_dir) / "mode.json")


def _pipe_key(spec: str) -> tuple[str, int]:
    # A pipe file may change between calls of a long-lived worker: its mtime is in the key.
    path = Path(spec)
    return spec, path.stat().st_mtime_ns if path.is_file() else 0


@lru_cache(maxsize=4)
def _pipe_setup(spec: str, _mtime: int) -> tuple[PipeWorld, ArmScene, ArmKinematics]:
    # A sweep worker plans many chunks of the same pipe: build its scene once.
    base = load_pipe_world(spec)
    return base, ArmScene(base.pipe), ArmKinematics()


@lru_cache(maxsize=8)
def _sampled(spec: str, _mtime: int, n: int, seed: int) -> InitialPoses:
    # Drawing 100 poses takes seconds; chunks of one sample in one worker draw it once.
    base, scene, kin = _pipe_setup(spec, _mtime)
    return sample_initial_poses(base, n, seed=seed, kin=kin, scene=scene)


def initial_poses(pipe: str, n_poses: int, seed: int) -> tuple[PipeWorld, InitialPoses]:
    """The pipe's world (default start) and its ``n_poses`` initial poses drawn with ``seed``."""
    key = _pipe_key(pipe)
    return _pipe_setup(*key)[0], _sampled(*key, n_poses, seed)


def pose_world(base: PipeWorld, state: np.ndarray) -> PipeWorld:
    """``base``'s pipe with the clamp starting at pose vector ``state (6,)``."""
    p, u = split(np.asarray(state, float)[None], base.weight)
    return pipe_world(base.pipe, np.concatenate([p[0], u[0]]), base.weight)


def pose_record(index: int, plan: TaskPlan, seconds: float, extra: dict) -> dict[str, Any]:
    """What a plan says about one initial pose (JSON-able)."""
    return {
        "index": int(index),
        "success": bool(plan.success),
        "reason": plan.reason,
        "seconds": float(seconds),
        "plan_seconds": float(plan.seconds),
        "reached_far_end": bool(plan.reached_far_end),
        "threaded": bool(plan.threaded),
        "legs": len(plan.legs),
        "leg_kinds": [leg.kind for leg in plan.legs],
        "leg_success": [bool(leg.result.success) for leg in plan.legs],
        "leg_sqp_seconds": [float(leg.result.seconds) for leg in plan.legs],
        "leg_qp_solves": [int(leg.result.qp_solves) for leg in plan.legs],
        "leg_zeta_scale": [float(leg.zeta_scale) for leg in plan.legs],
        **extra,
    }


def _error_record(index: int, exc: Exception, seconds: float) -> dict[str, Any]:
    # A planner that raises on one pose (e.g. an IK branch outside the joint limits) is that
    # pose's failure, not the chunk's: the other poses still count.
    return {
        "index": int(index),
        "success": False,
        "reason": f"error: {type(exc).__name__}: {exc}",
        "error": True,
        "seconds": float(seconds),
        "plan_seconds": 0.0,
        "reached_far_end": False,
        "threaded": False,
        "legs": 0,
        "leg_kinds": [],
        "leg_success": [],
        "leg_sqp_seconds": [],
        "leg_qp_solves": [],
        "leg_zeta_scale": [],
    }


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def failure_kind(reason: str) -> str:
    """A failure reason without its numbers: ``"leg 3 (goal): not converged (penalty limit)"``
    for counting like with like."""
    parts = reason.split(": ")
    return ": ".join(parts[:2]) if parts and parts[0].startswith(("leg", "error")) else reason


def summarise(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Successes of pose records (of one chunk or many merged), timings and failure kinds."""
    legs = [s for r in records for s in r["leg_sqp_seconds"]]
    fails = Counter(failure_kind(r["reason"]) for r in records if not r["success"])
    return {
        "successes": int(sum(r["success"] for r in records)),
        # successes with a band the planner widened (PlanConfig.widen); a record without
        # leg_zeta_scale counts as not widened
        "widened": int(
            sum(r["success"] and max(r.get("leg_zeta_scale") or [1.0]) > 1.0 for r in records)
        ),
        "n": len(records),
        "errors": int(sum(bool(r.get("error")) for r in records)),
        "reached_far_end": int(sum(r["reached_far_end"] for r in records)),
        "threaded": int(sum(r["threaded"] for r in records)),
        "median_seconds": _median([r["seconds"] for r in records]),
        "max_seconds": max((r["seconds"] for r in records), default=None),
        "median_leg_sqp_seconds": _median(legs),
        "legs": len(legs),
        "failures": dict(fails.most_common()),
    }


def fit_info(run: Any) -> dict[str, Any]:
    """The fit a learned plan came from: method, eta, seed and the mode's subgoals."""
    fit = run.config["fit"]
    return {
        "method": fit["method"],
        "eta": fit["eta"],
        "seed": fit["seed"],
        "n_subgoals": len(run.result.mode.partitions),
        "n_states": run.config["problem"]["roadmap"]["n_states"],
    }


def _check(
    method: str, n_poses: int, pose_indices: Sequence[int] | None, run_dir, reward_file
) -> list[int]:
    if method not in arm_plan_methods():
        raise ValueError(f"method: expected one of {arm_plan_methods()}, got {method!r}")
    if not isinstance(n_poses, int) or n_poses < 1:
        raise ValueError(f"n_poses: expected an integer >= 1, got {n_poses!r}")
    if method == LEARNED and run_dir is None:
        raise ValueError("run_dir: method 'learned' needs a run directory of `cbnirl arm fit`")
    if method == "maxent" and run_dir is None and reward_file is None:
        raise ValueError("run_dir: method 'maxent' needs a run to fit on, or a reward_file")
    indices = list(range(n_poses)) if pose_indices is None else [int(i) for i in pose_indices]
    bad = [i for i in indices if not 0 <= i < n_poses]
    if bad or not indices:
        raise ValueError(f"pose_indices: expected indices in [0, {n_poses}), got {bad or indices}")
    return indices


def _planner(
    method: str,
    run: Any,
    n_states: int | None,
    seed: int,
    reward_file: str | None,
    out: dict[str, Any],
    roadmap_cache: str | None = None,
) -> Planner:
    # The method's planner factory, from the registry (cbnirl.analysis.methods.ARM_METHODS).
    from cbnirl.sim.tool.roadmap import build_tool_roadmap

    build = build_tool_roadmap
    if roadmap_cache is not None:
        from cbnirl.analysis.store.roadmap_cache import cached_builder

        build = cached_builder(roadmap_cache)
    factory = arm_planner(method).resolve()
    return factory(PlannerInputs(run, n_states, seed, build, reward_file, out))


def plan_initial_poses(
    run_dir: str | None,
    pipe: str,
    n_poses: int,
    seed: int,
    method: str = "learned",
    pose_indices: Sequence[int] | None = None,
    n_states: int | None = None,
    reward_file: str | None = None,
    digest: str | None = None,
    keep_paths: bool = False,
    progress: bool = False,
    roadmap_cache: str | None = None,
) -> dict[str, Any]:
    """Plan initial poses of ``pipe`` with one method (module docstring).

    Parameters
    ----------
    run_dir : str or None
        Run directory of ``cbnirl arm fit``: ``learned`` plans its task, ``maxent`` fits its
        reward on it (unless ``reward_file``), ``dijkstra`` takes its roadmap settings.
    pipe : str
        Built-in pipe name or pipe JSON file.
    n_poses : int
        Size of the sample of initial poses.
    seed : int
        Seed of the sample; pose ``k``'s roadmaps are seeded ``seed + k``.
    method : str
        ``learned``, ``human``, ``maxent`` or ``dijkstra``.
    pose_indices : sequence of int, optional
        Which poses of the sample to plan (default: all).
    n_states : int, optional
        Roadmap states of the replays and of Dijkstra (default: the run's; 5000 without one).
    reward_file : str, optional
        ``maxent``: a reward JSON (:func:`load_reward`) instead of fitting one on the run.
    digest : str, optional
        SHA-256 that the input must still have: the run's ``mode.json`` (:func:`run_digest`)
        for ``learned``, the reward file for ``maxent`` with one; a sweep's guard against
        results of an older fit.
    keep_paths : bool
        Add each plan's joint path ``q`` (T, 6) to its record.
    progress : bool
        A tqdm bar over the poses (stderr).
    roadmap_cache : str, optional
        A folder of roadmaps shared with other plans of the same poses
        (:mod:`cbnirl.analysis.store.roadmap_cache`): the replay's and Dijkstra's roadmaps are read
        from it where there, written to it where not. The plans are the same without it.

    Returns
    -------
    dict
        ``method``, ``label`` (the Table 1 row), ``pipe``, ``n_poses``, ``seed``,
        ``pose_indices``, ``fit`` (the run's method, eta and subgoals, or None), ``poses``
        (:func:`pose_record` each), ``summary`` (:func:`summarise`), ``seconds``; and
        ``reward`` where a MaxEnt reward was fitted.

    Raises
    ------
    ValueError
        For a bad method, ``n_poses``, pose index, a missing ``run_dir`` or a changed digest.
    RunError
        If ``run_dir`` is not a readable run.
    """
    from cbnirl.analysis.store.run import load_run

    t_start = time.perf_counter()
    indices = _check(method, n_poses, pose_indices, run_dir, reward_file)
    guarded = reward_file if method == "maxent" and reward_file else None
    if method == LEARNED:
        guarded = str(Path(run_dir) / "mode.json")
    if digest is not None and guarded is not None and file_sha256(guarded) != digest:
        raise ValueError(f"{guarded}: changed since the plans were set up (digest differs)")
    run = load_run(run_dir)[0] if run_dir is not None else None
    out: dict[str, Any] = {"seconds": {}}
    planner = _planner(method, run, n_states, seed, reward_file, out, roadmap_cache)
    t0 = time.perf_counter()
    base, poses = initial_poses(pipe, n_poses, seed)
    _, scene, kin = _pipe_setup(*_pipe_key(pipe))
    out["seconds"]["initial_poses"] = time.perf_counter() - t0
    records = []
    for k in tqdm(indices, desc=f"{method} on {base.name}", unit="pose", disable=not progress):
        t0 = time.perf_counter()
        try:
            plan, extra = planner(pose_world(base, poses.states[k]), poses.q[k], k, scene, kin)
            record = pose_record(k, plan, time.perf_counter() - t0, extra)
            if keep_paths:
                record["q"] = plan.q.tolist()
        except Exception as exc:  # recorded as this pose's failure
            record = _error_record(k, exc, time.perf_counter() - t0)
        # To replay one pose alone: its pose vector (centre, weighted axis) and arm start.
        record["start"] = poses.states[k].tolist()
        record["q0"] = poses.q[k].tolist()
        records.append(record)
    out["seconds"]["total"] = time.perf_counter() - t_start
    fit = fit_info(run) if run is not None and method == LEARNED else None
    return {
        "method": method,
        "label": arm_label(method, fit["method"] if fit else None),
        "pipe": base.name,
        "n_poses": n_poses,
        "seed": seed,
        "pose_indices": indices,
        "fit": fit,
        "poses": records,
        "summary": summarise(records),
        **out,
    }
