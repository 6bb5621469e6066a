"""Fig. 5 (left), in simulation: screwdriver insertion into a two-hole pegboard. CBN-IRL and
BN-IRL learn from one expert demonstration on the training board; each learned task is then
replayed from random initial tool poses on a new board (moved, tilted 25 degrees, spun 30
degrees, the other hole targeted) and on the training board itself. Success: the tip reaches
the insertion depth in the target hole, the shaft touches the board nowhere (visited poses and
densely interpolated moves) and the tool stays co-axial once its tip is in the hole. The tool
alone: the arm is not planned.

    python paper_repro/screwdriver.py

Resumable sweeps under ``runs/screwdriver``: ``train`` (one fit per method) and ``test`` (one
task per board and chunk of initial poses); a rerun resumes instead of recomputing. Results in
``paper_repro/results/screwdriver/``: ``screwdriver.{csv,png,json}``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cbnirl.analysis.experiments.scripts import (
    FitSettings,
    fail_on,
    fit_kwargs,
    parse_args,
    planned_results,
    publish,
)
from cbnirl.analysis.jobs.arm_fit import ARM_BETAS, ARM_ETA, ARM_TRUNCATION
from cbnirl.analysis.jobs.sweep import SweepReport, Task, run_sweep
from cbnirl.analysis.methods import PEG_METHODS, peg_method
from cbnirl.analysis.store.io import atomic_write_json, file_sha256

EXP = "cbnirl.analysis.experiments.screwdriver:"


@dataclass(frozen=True)
class Args(FitSettings):
    truncation: int = ARM_TRUNCATION  # `cbnirl arm fit`'s defaults, as for the clamp
    eta: float = ARM_ETA
    alpha: float = 100.0
    tempering: tuple[float, ...] = ARM_BETAS
    leg_rule: str = "own+entry"  # see cbnirl.analysis.experiments.screwdriver.LEG_RULE
    methods: tuple[str, ...] = tuple(PEG_METHODS)  # cbnirl-subsets, bnirl
    train_board: str = "train"
    test_boards: tuple[str, ...] = ("test", "train")  # the first is drawn; train: the same board
    n_poses: int = 100
    chunk: int = 10  # initial poses per test task
    figure_paths: int = 4  # replays per method drawn on the figure
    seed: int = 0
    out: Path = Path("runs/screwdriver")
    results: Path = Path("paper_repro/results/screwdriver")


def _train(args: Args, executor: dict, progress: bool) -> tuple[dict[str, Any], SweepReport]:
    kw = {"board": args.train_board, "seed": args.seed, "eta": args.eta, "alpha": args.alpha,
          "tempering": list(args.tempering), "leg_rule": args.leg_rule,
          **fit_kwargs(args)}  # fmt: skip
    tasks = [Task(f"fit_{m}", peg_method(m).target, {"method": m, **kw}) for m in args.methods]
    report = run_sweep(tasks, args.out / "train", progress=progress, desc="fit", **executor)
    fail_on(report)
    done = planned_results(tasks, args.out / "train")
    return {m: done[f"fit_{m}"] for m in args.methods}, report


def _test_tasks(args: Args, board: str, tasks_file: Path) -> list[Task]:
    from cbnirl.sim.peg.board import load_pegboard
    from cbnirl.sim.peg.poses import sample_peg_poses
    from cbnirl.sim.peg.world import peg_world

    poses = sample_peg_poses(peg_world(load_pegboard(board)), args.n_poses, args.seed)
    common = {"board": board, "tasks_file": str(tasks_file), "seed": args.seed,
              "tasks_sha256": file_sha256(tasks_file), "n_states": args.n_states}  # fmt: skip
    return [
        Task(f"test_{Path(board).stem}_{lo:04d}", EXP + "peg_test",
             {**common, "poses": poses[lo : lo + args.chunk].tolist(), "first_index": lo,
              "keep_paths": True})
        for lo in range(0, args.n_poses, args.chunk)
    ]  # fmt: skip


def _csv_row(board: str, row: dict[str, Any]) -> dict[str, Any]:
    skip = ("path", "legs", "seconds")
    out = {"board": board, **{k: v for k, v in row.items() if k not in skip}}
    out["roadmap_seconds"] = row["seconds"]["roadmap"]
    out["rollout_seconds"] = row["seconds"]["rollout"]
    return out


def _fit_summary(fit: dict[str, Any]) -> dict[str, Any]:
    parts = [
        {"subgoal_features": p["subgoal_features"], "constraint": p["constraint"]}
        for p in fit["mode"]["partitions"]
    ]
    return {"n_subgoals": fit["n_subgoals"], "count_distribution": fit["count_distribution"],
            "candidate_features": fit["candidate_features"], "partitions": parts,
            "seconds": fit["seconds"]}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    from cbnirl.analysis.experiments.screwdriver import COAXIAL_ANGLE, screwdriver_figure, summarise
    from cbnirl.sim.peg.board import load_pegboard

    fits, report = _train(args, executor, progress)
    tasks_file = args.out / "tasks.json"
    learned = {m: fits[m]["task"] for m in args.methods}
    if not tasks_file.exists() or json.loads(tasks_file.read_text()) != learned:
        atomic_write_json(tasks_file, learned)
    reports, rows, shown, summary = [report], [], [], {"fits": {}, "tests": {}}
    for board in args.test_boards:
        tests = _test_tasks(args, board, tasks_file)
        reports.append(run_sweep(tests, args.out / "test", progress=progress, desc=board,
                                 **executor))  # fmt: skip
        fail_on(reports[-1])
        mine = [r for t in planned_results(tests, args.out / "test").values() for r in t["rows"]]
        mine.sort(key=lambda r: (r["pose"], r["method"]))
        summary["tests"][board] = summarise(mine)
        rows += [_csv_row(board, r) for r in mine]
        if board == args.test_boards[0]:
            # Every replay for the tilt panel; the first few with their paths.
            shown = [r if r["pose"] < args.figure_paths else {**r, "path": None} for r in mine]
    summary["fits"] = {m: _fit_summary(f) for m, f in fits.items()}
    first = summary["tests"][args.test_boards[0]]
    counts = {m: f"{first[m]['successes']}/{first[m]['poses']}" for m in args.methods}
    fig = screwdriver_figure(load_pegboard(args.train_board), load_pegboard(args.test_boards[0]),
                             fits, shown, counts, COAXIAL_ANGLE)  # fmt: skip
    total = SweepReport(sum(r.done for r in reports), sum(r.skipped for r in reports),
                        [f for r in reports for f in r.failures],
                        sum(r.seconds for r in reports))  # fmt: skip
    publish(args, "screwdriver", rows, fig, summary, total)
    short = {m: {"n_subgoals": fits[m]["n_subgoals"],
                 **{b: f"{s[m]['successes']}/{s[m]['poses']}" for b, s in summary["tests"].items()}}
             for m in args.methods}  # fmt: skip
    print(json.dumps(short))
    return 0


if __name__ == "__main__":
    sys.exit(main())
