"""Table 1: generalisation of the 5D clamp-passing task. Every method learns from one expert
demonstration on the straight pipe and is tested from 100 random initial clamp poses on each of
four pipes (straight, bend90, bend180, multibend); the table counts the successes (every leg
converged and collision free, far end reached, the pipe threaded through the ring).

    python paper_repro/table1.py                  # the paper's settings (local pool)
    python paper_repro/table1.py --executor ray   # the same on Ray (runs/ must be shared)
    python paper_repro/table1.py --n-poses 4 --pipes straight bend90 --methods human cbnirl
    python paper_repro/table1.py --no-plan        # publish what a stopped sweep has finished

Rows: TO+Human, TO+MaxEnt, TO+BN-IRL and TO+CBN-IRL (each at eta 1e-3 and 10), Dijkstra.
Resumable sweeps under ``runs/table1``: ``fits`` (one per model and eta, run directories in
``fits/runs/``, then the MaxEnt reward) and ``plans`` (one per pipe, row and chunk of poses);
``roadmaps`` holds each initial pose's roadmap, built by the first row that needs it and read by
the others (about 0.7 MB each, 400 in all).
Results in ``paper_repro/results/table1/``: ``table1.{csv,json,png,md}`` and
``table1_multibend.png``, a filmstrip of one TO+CBN-IRL pass of the multibend pipe.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cbnirl.analysis.experiments.scripts import (
    FitSettings,
    fail_on,
    fit_kwargs,
    parse_args,
    planned_results,
    print_rows,
    publish,
)
from cbnirl.analysis.experiments.table1 import (
    MODELS,
    PIPES,
    ROWS,
    filmstrip,
    first_success,
    fit_key,
    markdown,
    merge,
    table1_figure,
    table_rows,
)
from cbnirl.analysis.jobs.arm_fit import ARM_ALPHA, ARM_SPLIT_MERGE, ARM_TEMPERING
from cbnirl.analysis.jobs.arm_plan import TASK_FN
from cbnirl.analysis.jobs.sweep import SweepReport, Task, run_sweep
from cbnirl.analysis.methods import ARM_METHODS, LEARNED
from cbnirl.analysis.store.io import (
    atomic_savefig,
    atomic_write_json,
    atomic_write_text,
    file_sha256,
)

T1 = "cbnirl.analysis.experiments.table1:"
FILMSTRIP_PIPE = "multibend"


@dataclass(frozen=True)
class Args(FitSettings):
    n_poses: int = 100  # initial poses per pipe
    pipes: tuple[str, ...] = PIPES
    etas: tuple[float, ...] = (0.001, 10.0)  # BN-IRL and CBN-IRL, each
    methods: tuple[str, ...] = ROWS  # human, maxent, bnirl, cbnirl, dijkstra
    chunk: int = 10  # poses per plan task
    tempering: str = ARM_TEMPERING  # the arm's default (`cbnirl arm fit`)
    split_merge: int = ARM_SPLIT_MERGE  # split-merge moves per sweep, the arm's default
    alpha: float = ARM_ALPHA  # the arm's default rationality (see arm_fit.ARM_ALPHA)
    maxent_iterations: int = 400  # Adam steps of the MaxEnt fit (the 2D baselines' default)
    seed: int = 0  # fits
    pose_seed: int = 0  # initial poses; pose k's roadmaps are seeded pose_seed + k
    filmstrip: bool = True
    # False: plan nothing, publish the table of the plan tasks finished so far (a long sweep
    # stopped part way; its cells then say how many poses they hold, e.g. 40/40).
    plan: bool = True
    out: Path = Path("runs/table1")
    results: Path = Path("paper_repro/results/table1")


def check(args: Args) -> None:
    """Exit 2 with a message for settings that cannot run (before anything is computed)."""
    from cbnirl.sim.errors import InputError
    from cbnirl.sim.pipe.world import load_pipe_world

    problems = [f"--methods {m!r}: expected some of {', '.join(ROWS)}" for m in args.methods
                if m not in ROWS]  # fmt: skip
    if args.n_poses < 1 or args.chunk < 1:
        problems.append(f"--n-poses {args.n_poses}, --chunk {args.chunk}: expected >= 1")
    if "maxent" in args.methods and not set(MODELS) & set(args.methods):
        problems.append("--methods maxent: the reward is fitted on a run; add cbnirl or bnirl")
    for pipe in args.pipes:
        try:
            load_pipe_world(pipe)
        except InputError as exc:
            problems.append(str(exc))
    if problems:
        print("table1.py: error: " + "; ".join(problems), file=sys.stderr)
        sys.exit(2)


def rows_of(args: Args) -> list[tuple[str, float | None]]:
    """The table's rows: (method, eta) for the models, (method, None) for the others."""
    return [
        (m, eta)
        for m in ROWS
        if m in args.methods
        for eta in (args.etas if m in MODELS else (None,))
    ]


def fit_tasks(args: Args) -> list[Task]:
    sampler = {**fit_kwargs(args), "tempering": args.tempering, "alpha": args.alpha,
               "seed": args.seed, "split_merge": args.split_merge}  # fmt: skip
    return [
        Task(
            fit_key(m, eta),
            T1 + "fit_task",
            {
                "method": m,
                "eta": eta,
                **sampler,
                "run_dir": str(args.out / "fits" / "runs" / fit_key(m, eta)),
            },
        )  # fmt: skip
        for m, eta in rows_of(args)
        if m in MODELS
    ]


def maxent_tasks(args: Args, fits: dict[str, dict]) -> list[Task]:
    """The MaxEnt reward, once, on the first fitted run (every fit shares the training
    roadmap and demonstration: same seed and size)."""
    fit = fits[next(k for k in (fit_key(m, e) for m, e in rows_of(args)) if k in fits)]
    kwargs = {"run_dir": fit["run_dir"], "mode_sha256": fit["mode_sha256"],
              "iterations": args.maxent_iterations}  # fmt: skip
    return [Task("maxent", T1 + "maxent_task", kwargs)]


def _write_if_changed(path: Path, data: dict) -> None:
    # Rewritten only when different: plan tasks hold its digest, and a rewrite with the same
    # content keeps them finished.
    if not path.exists() or json.loads(path.read_text()) != data:
        atomic_write_json(path, data)


def plan_tasks(
    args: Args, fits: dict[str, dict], reward_file: Path | None
) -> list[tuple[str, Task]]:
    """(row key, task) per pipe, row and chunk of poses."""
    chunks = [list(range(a, min(a + args.chunk, args.n_poses)))
              for a in range(0, args.n_poses, args.chunk)]  # fmt: skip
    common = {"n_poses": args.n_poses, "seed": args.pose_seed}
    # Pose k's roadmap is the same in every row that uses one: built once, read by the others.
    options = {"roadmap_cache": str(args.out / "roadmaps")}
    per_row = []
    for method, eta in rows_of(args):
        row, entry = fit_key(method, eta), ARM_METHODS[method]
        kwargs: dict = {"run_dir": None, "method": entry.plan, "n_states": None, "digest": None}
        if entry.model is not None:  # a learned row: its fit's task
            fit = fits[row]
            kwargs.update(run_dir=fit["run_dir"], digest=fit["mode_sha256"])
        elif method == "maxent":
            kwargs.update(reward_file=str(reward_file), digest=file_sha256(reward_file))
        if entry.roadmap:
            kwargs["n_states"] = args.n_states  # the roadmaps of the replays and of Dijkstra
        per_row.append((row, kwargs))
    # Chunk by chunk across every row and pipe: a sweep stopped part way leaves every cell of the
    # table with the same initial poses done, and a rerun goes on from there.
    out = []
    for c in chunks:
        for row, kwargs in per_row:
            for pipe in args.pipes:
                key = f"{pipe}_{row}_poses={c[0]:03d}-{c[-1]:03d}"
                task_kwargs = {**kwargs, **common, "pipe": pipe, "pose_indices": c}
                out.append((row, Task(key, TASK_FN, task_kwargs, options)))
    return out


def write_filmstrip(args: Args, fits: dict, cells: dict) -> str | None:
    """One TO+CBN-IRL pass of the multibend pipe (the first eta's fit, the first pose that
    succeeded in the sweep), re-planned here with its path and rendered in frames."""
    from cbnirl.analysis.jobs.arm_plan import plan_initial_poses

    row = fit_key("cbnirl", args.etas[0])
    if not args.filmstrip or row not in fits:
        return None
    k = first_success(cells.get((row, FILMSTRIP_PIPE)))
    res = plan_initial_poses(
        fits[row]["run_dir"], FILMSTRIP_PIPE, args.n_poses, args.pose_seed, LEARNED, [k],
        args.n_states, keep_paths=True,
    )  # fmt: skip
    pose = res["poses"][0]
    outcome = "success" if pose["success"] else f"failed: {pose['reason'][:70]}"
    label = ARM_METHODS["cbnirl"].label
    title = (f"{label} (eta {args.etas[0]:g}, trained on straight) on {FILMSTRIP_PIPE}, "
             f"initial pose {k}: {pose['legs']} legs, {outcome}")  # fmt: skip
    path = args.results / f"table1_{FILMSTRIP_PIPE}.png"
    atomic_savefig(path, filmstrip(FILMSTRIP_PIPE, np.asarray(pose.get("q")), title), dpi=100)
    return str(path)


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    check(args)
    planned = fit_tasks(args)
    fit_report = run_sweep(planned, args.out / "fits", progress=progress, desc="fits", **executor)
    fail_on(fit_report)
    fits = planned_results(planned, args.out / "fits")
    reward_file = None
    if "maxent" in args.methods:
        planned = maxent_tasks(args, fits)
        report = run_sweep(planned, args.out / "fits", progress=progress, desc="maxent", **executor)
        fail_on(report)
        reward_file = args.out / "maxent_reward.json"
        _write_if_changed(reward_file, planned_results(planned, args.out / "fits")["maxent"])
    keyed = plan_tasks(args, fits, reward_file)
    tasks = [t for _, t in keyed]
    if args.plan:
        report = run_sweep(tasks, args.out / "plans", progress=progress, desc="plans", **executor)
    else:
        report = SweepReport(done=0, skipped=0, failures=[], seconds=0.0)
        if not (args.out / "plans" / "tasks").is_dir():
            print(f"table1.py: error: --no-plan: {args.out / 'plans'} holds no plan tasks yet, "
                  "so there is no table to publish (the fits are done and kept)",
                  file=sys.stderr)  # fmt: skip
            return 2
    results = planned_results(tasks, args.out / "plans")
    cells = merge((row, t.kwargs["pipe"], results[t.key]) for row, t in keyed if t.key in results)
    rows = table_rows(cells, rows_of(args), args.pipes, fits)
    print_rows(rows, f"Table 1: successes of {args.n_poses} initial poses",
               ("method", "eta", "subgoals", *args.pipes))  # fmt: skip
    film = write_filmstrip(args, fits, cells)
    note = (
        f"{args.n_poses} initial poses per pipe (seed {args.pose_seed}); fits on the straight "
        f"pipe's expert demonstration, {args.n_states}-state tool-pose roadmaps, {args.chains} "
        f"chains x {args.samples} draws, tempering {args.tempering}, split-merge moves per "
        f"sweep {args.split_merge}, alpha {args.alpha:g}. "
        "Success: every leg converged and collision free (dense check), the far end reached, "
        "the pipe threaded through the ring. Subgoals: of the posterior mode."
    )
    atomic_write_text(args.results / "table1.md", markdown(rows, args.pipes, note))
    keep = ("method", "fit_method", "eta", "alpha", "n_subgoals", "replayed_partitions",
            "constrained_partitions", "truncation_hits", "count_distribution",
            "seconds")  # fmt: skip
    summary = {
        "rows": rows,
        "fits": {k: {kk: v.get(kk) for kk in keep} for k, v in fits.items()},
        "cells": {f"{row}/{pipe}": c["summary"] for (row, pipe), c in cells.items()},
        "filmstrip": film,
    }
    publish(args, "table1", rows, table1_figure(rows, args.pipes), summary, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
