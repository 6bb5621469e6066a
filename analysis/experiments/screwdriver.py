"""The screwdriver-insertion experiment (paper Sec. 4-5, Fig. 5 left) as sweep tasks.

Training (:func:`peg_fit`): CBN-IRL or BN-IRL on the expert demonstration of a pegboard, with the
clamp task's sampler settings (eta 0.001, K = 10, parallel tempering 1, 0.5, 0.25, 0.1) but
alpha 100, at which the screwdriver's results are reported (the clamp's alpha is
``cbnirl.analysis.jobs.arm_fit.ARM_ALPHA``), and the insertion task's tool roadmap
(:func:`~cbnirl.sim.peg.world.peg_roadmap_config`).
Testing (:func:`peg_test`): from initial tool poses on a (new) pegboard, every learned task is
replayed as :func:`~cbnirl.inference.replay.tool.predict_pipe` replays it, and scored by
:func:`peg_metrics`. Plain JSON-able arguments in, a JSON-able dict out, everything seeded; the
paper_repro script only lists tasks and summarises their results.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.experiments.plane import file_digest
from cbnirl.analysis.jobs.arm_fit import ARM_BETAS, ARM_ETA, ARM_TRUNCATION
from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.store.run import Run, mode_dict
from cbnirl.inference.problem import ProblemConfig
from cbnirl.inference.replay.predict import PredictConfig, Prediction, leg_counts, legs_to_dicts
from cbnirl.inference.replay.task import LearnedTask, task_from_dict, task_from_mode, task_to_dict
from cbnirl.inference.replay.tool import constraint_violations, lazy_rollout
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.inference.tool_problem import arm_problem_config
from cbnirl.sim.peg.board import load_pegboard
from cbnirl.sim.peg.demo import expert_peg_demo
from cbnirl.sim.peg.world import EDGE_STEP, INSERT_DEPTH, PegWorld, peg_roadmap_config, peg_world
from cbnirl.sim.tool.roadmap import build_tool_roadmap
from cbnirl.sim.tool.space import interpolate, split

# Success asks the tool to stay co-axial once its tip is in the hole: the axis within this
# angle of the hole's (about 8.6 degrees; at the insertion depth the walls alone allow up to 36,
# tilting across a side) and the tip within the hole's half-side of its axis.
COAXIAL_ANGLE = 0.15
DEPTH_TOLERANCE = 0.003  # metres short of the insertion depth that still count as inserted
# The replayed task: each partition's subgoal under its own constraint, entered freely where the
# demonstration entered the band late (cbnirl.inference.replay.task.task_from_mode; the paper's
# "we hold z_i until reaching g_zi"). The default rule, "majority", gives a leg the constraint
# most of its stretch of demonstration had: the co-axial partition owns the insertion, but the
# approach before it is the larger part of that stretch, so no leg would keep the constraint.
LEG_RULE = "own+entry"


def peg_problem_config(n_states: int = 5000, seed: int = 0) -> ProblemConfig:
    """The problem settings of the insertion task: the clamp task's, on the peg roadmap."""
    return arm_problem_config(roadmap=peg_roadmap_config(n_states=n_states, seed=seed))


def fit_peg(board: str, fit_cfg: FitConfig, n_states: int = 5000, progress: bool = False) -> Run:
    """Fit ``fit_cfg.method`` on the expert demonstration of ``board`` (default start)."""
    world = peg_world(load_pegboard(board))
    cfg = peg_problem_config(n_states, fit_cfg.seed)
    return fit_world(world, expert_peg_demo(world), cfg, fit_cfg, progress=progress)


def peg_fit(
    method: str, board: str = "train", seed: int = 0, n_states: int = 5000, chains: int = 4,
    warmup: int = 500, samples: int = 3000, truncation: int = ARM_TRUNCATION, eta: float = ARM_ETA,
    alpha: float = 100.0, tempering: list[float] | None = None, leg_rule: str = LEG_RULE,
) -> dict[str, Any]:  # fmt: skip
    """Training task: fit one method; the learned task (legs by ``leg_rule``, see
    :func:`~cbnirl.inference.replay.task.task_from_mode`), the posterior mode, the demonstration.
    ``tempering`` None: the clamp's (:data:`~cbnirl.analysis.jobs.arm_fit.ARM_BETAS`)."""
    betas = ARM_BETAS if tempering is None else tuple(tempering)
    fit_cfg = FitConfig(
        method=method, alpha=alpha, eta=eta, num_slots=truncation, chains=chains,
        warmup=warmup, samples=samples, seed=seed, tempering=betas or None,
    )  # fmt: skip
    t0 = time.perf_counter()
    run = fit_peg(board, fit_cfg, n_states)
    mode = mode_dict(run)
    for part in mode["partitions"]:
        part.pop("observations")  # the assignment below says the same
    p = run.problem
    return {
        "method": method,
        "n_subgoals": mode["n_subgoals"],
        "count_distribution": mode["count_distribution"],
        "mode": mode,
        "candidate_features": [p.feature_names[i] for i in p.candidate_features],
        "zeta": np.asarray(p.zeta).tolist(),
        "leg_rule": leg_rule,
        "task": task_to_dict(task_from_mode(p, run.layout, run.result.mode, leg_rule)),
        "demo": run.demo_path.tolist(),
        "projection": p.states[run.visited].tolist(),
        "seconds": {**run.seconds, "total": time.perf_counter() - t0},
    }


def densify(states: np.ndarray, weight: float, step: float = EDGE_STEP) -> np.ndarray:
    """A path of poses ``(T, 6)`` with every move interpolated every ``step`` (pose metric)."""
    out = [states[:1]]
    for a, b in zip(states[:-1], states[1:], strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        if n > 1:
            out.append(interpolate(a[None], b[None], n - 1, weight)[0])
        out.append(b[None])
    return np.vstack(out)


def peg_metrics(world: PegWorld, task: LearnedTask, pred: Prediction) -> dict[str, Any]:
    """Success and its parts: inserted to depth, no contact, co-axial inside the hole.

    Co-axiality is measured on the densely interpolated path, from the first pose whose tip is
    below the hole's mouth (the board's top surface) to the end; a path that never gets there
    is not inserted.
    """
    states = pred.roadmap.states[pred.visited]
    dense = densify(states, world.weight)
    tips = split(dense, world.weight)[0]
    depth = world.tip_depth(tips)
    geo = world.features(dense, collision=np.zeros(len(dense), bool))
    below = np.flatnonzero(depth > 0.0)
    inside = slice(int(below[0]) if below.size else len(dense), None)
    max_align = float(geo[inside, 2].max(initial=0.0))
    max_orient = float(geo[inside, 3].max(initial=0.0))
    half = 0.5 * world.board.hole_size
    coaxial = bool(max_align < half and max_orient < COAXIAL_ANGLE)
    inserted = bool(depth[-1] >= INSERT_DEPTH - DEPTH_TOLERANCE and geo[-1, 2] < half)
    return {
        "steps": int(len(pred.visited) - 1),
        "reached_goal": bool(pred.reached_goal),
        "inserted": inserted,
        "final_depth": float(depth[-1]),
        "collisions": int(pred.collisions),
        "entered_hole": bool(below.size),
        "coaxial": coaxial,
        "max_centre_alignment_in_hole": max_align,
        "max_relative_orientation_in_hole": max_orient,
        "constraint_violations": constraint_violations(task, pred),
        "success": bool(inserted and coaxial and pred.collisions == 0),
        "n_subgoals": len(task.partitions),
        **leg_counts(pred),
    }


def replay_on_roadmap(
    tasks: dict[str, LearnedTask], world: PegWorld, cfg: PredictConfig
) -> dict[str, tuple[Prediction, dict[str, Any]]]:
    """Each task replayed on one roadmap of ``world``: what
    :func:`~cbnirl.inference.replay.tool.predict_pipe` does (a roadmap seeded by ``cfg.seed``,
    then the lazy rollout), with the roadmap built once for all tasks."""
    cfg.validate()
    t0 = time.perf_counter()
    roadmap = build_tool_roadmap(
        world, dataclasses.replace(cfg.roadmap, seed=cfg.seed), progress=False
    )
    built = time.perf_counter() - t0
    out = {}
    for label, task in tasks.items():
        pred, repaired = lazy_rollout(task, world, roadmap, cfg)
        seconds = {"roadmap": built, **pred.seconds, "repaired_edges": repaired}
        pred = pred._replace(seconds=seconds)
        out[label] = (pred, peg_metrics(world, task, pred))
    return out


def peg_test(
    board: str, poses: list[list[float]], first_index: int, tasks_file: str, tasks_sha256: str,
    seed: int = 0, n_states: int = 5000, keep_paths: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Testing task: replay every learned task from each initial pose on ``board``.

    ``poses`` are ``[x, y, z, ux, uy, uz]`` (tip, axis); pose ``i`` of the list is pose
    ``first_index + i`` of the experiment, and its roadmap is seeded ``seed + first_index + i``.
    ``tasks_file`` holds ``{label: task dict}``; its digest must match ``tasks_sha256``.
    ``keep_paths`` adds each trajectory (visited poses) for figures.
    """
    if file_digest(tasks_file) != tasks_sha256:
        raise ValueError(f"{tasks_file}: changed since the sweep was planned (digest differs)")
    tasks = {k: task_from_dict(v) for k, v in json.loads(Path(tasks_file).read_text()).items()}
    pegboard = load_pegboard(board)
    rows = []
    for i, pose in enumerate(poses):
        index = first_index + i
        world = peg_world(pegboard, np.asarray(pose, float))
        rm_cfg = peg_roadmap_config(n_states=n_states)
        cfg = PredictConfig(seed=seed + index, roadmap=rm_cfg)
        for label, (pred, metrics) in replay_on_roadmap(tasks, world, cfg).items():
            row = {"pose": index, "method": label, **metrics, "seconds": pred.seconds}
            if keep_paths:
                row["path"] = pred.positions.tolist()
                row["legs"] = legs_to_dicts(pred)
            rows.append(row)
    return {"board": board, "rows": rows}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per method: successes and why the others failed, and the co-axiality reached."""
    out = {}
    for method in sorted({r["method"] for r in rows}):
        mine = [r for r in rows if r["method"] == method]
        orient = np.asarray([r["max_relative_orientation_in_hole"] for r in mine])
        out[method] = {
            "poses": len(mine),
            "successes": sum(r["success"] for r in mine),
            "inserted": sum(r["inserted"] for r in mine),
            "collision_free": sum(r["collisions"] == 0 for r in mine),
            "coaxial": sum(r["coaxial"] and r["entered_hole"] for r in mine),
            "median_max_relative_orientation_in_hole": float(np.median(orient)),
            "median_max_centre_alignment_in_hole": float(
                np.median([r["max_centre_alignment_in_hole"] for r in mine])
            ),
            "relaxed_legs": sum(r["relaxed_legs"] for r in mine),
            "dropped_constraints": sum(r["dropped_constraints"] for r in mine),
        }
    return out
