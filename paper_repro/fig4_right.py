"""Fig. 4 right: generalisation to 1,000 random sinusoidal passages (h, w in [0.5, 3], theta0 in
[-pi, pi]). CBN-IRL and BN-IRL learn from the demonstration of one passage, at each eta; each
learned task is replayed in every new passage and scored by DTW to that passage's reference path
(the path at distance ratio 0.5 between the walls).

    python paper_repro/fig4_right.py                 # the paper's settings (local pool)
    python paper_repro/fig4_right.py --executor ray  # the same on Ray

Two resumable sweeps: ``runs/fig4_right/fits`` (one per method and eta) and
``runs/fig4_right/passages`` (one per passage, every learned task replayed on one roadmap).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from cbnirl.analysis.experiments.fig4_right import (
    fig4_right_figure,
    fig4_right_rows,
    random_passages,
)
from cbnirl.analysis.experiments.scripts import (
    FitSettings,
    fail_on,
    fit_kwargs,
    parse_args,
    planned_results,
    print_rows,
    publish,
)
from cbnirl.analysis.jobs.sweep import Task, run_sweep
from cbnirl.analysis.methods import plane_models
from cbnirl.analysis.store.io import atomic_write_json, file_sha256

FIT = "cbnirl.analysis.experiments.fig4_right:passage_fit"
TEST = "cbnirl.analysis.experiments.fig4_right:passage_test"
COLUMNS = ("method", "eta", "subgoals", "passages", "dtw_total_mean", "dtw_total_std",
           "dtw_total_median", "dtw_resampled_mean", "reached_goal", "collisions")  # fmt: skip


@dataclass(frozen=True)
class Args(FitSettings):
    passages: int = 1000
    etas: tuple[float, ...] = (0.01, 0.1, 1.0, 10.0)
    methods: tuple[str, ...] = plane_models()  # cbnirl, bnirl
    train_h: float = 1.5  # the demonstrated passage
    train_w: float = 1.5
    train_theta0: float = 0.0
    seed: int = 0  # fits and the test roadmaps' seeds
    passage_seed: int = 2019  # draws the test passages
    out: Path = Path("runs/fig4_right")
    results: Path = Path("paper_repro/results")


def fit_tasks(args: Args) -> list[Task]:
    train = {"h": args.train_h, "w": args.train_w, "theta0": args.train_theta0}
    sampler = fit_kwargs(args)
    return [
        Task(
            f"{m}_eta={eta:g}",
            FIT,
            {"method": m, "eta": eta, "seed": args.seed, **train, **sampler},
        )
        for m in args.methods
        for eta in args.etas
    ]


def test_tasks(args: Args, tasks_file: Path) -> list[Task]:
    digest = file_sha256(tasks_file)
    common = {"tasks_file": str(tasks_file), "tasks_sha256": digest, "seed": args.seed}
    common["n_states"] = args.n_states
    return [
        Task(f"passage_{i:04d}", TEST, {"index": i, **p, **common})
        for i, p in enumerate(random_passages(args.passages, args.passage_seed))
    ]


def _write_if_changed(path: Path, data: dict) -> None:
    if not path.exists() or json.loads(path.read_text()) != data:
        atomic_write_json(path, data)


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    planned = fit_tasks(args)
    fit_report = run_sweep(planned, args.out / "fits", progress=progress, desc="fits", **executor)
    fail_on(fit_report)
    fits = planned_results(planned, args.out / "fits")
    tasks_file = args.out / "learned_tasks.json"
    _write_if_changed(tasks_file, {k: v["task"] for k, v in fits.items()})
    planned = test_tasks(args, tasks_file)
    report = run_sweep(
        planned, args.out / "passages", progress=progress, desc="passages", **executor
    )
    records = list(planned_results(planned, args.out / "passages").values())
    rows = fig4_right_rows(records, fits)
    print_rows(rows, f"Fig. 4 right: {len(records)} passages (DTW: total)", COLUMNS)
    keep = ("method", "eta", "n_subgoals", "truncation_hits", "count_distribution")
    summary = {"rows": rows, "fits": {k: {kk: v.get(kk) for kk in keep} for k, v in fits.items()}}
    publish(args, "fig4_right", rows, fig4_right_figure(rows, records, fits), summary, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
