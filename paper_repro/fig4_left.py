"""Fig. 4 left: semicircle, training world = test world. DTW to the demonstration against the
number of subgoals, CBN-IRL and BN-IRL over an eta grid, MaxEnt and Deep MaxEnt, several seeds.

    python paper_repro/fig4_left.py                 # the paper's settings (local pool)
    python paper_repro/fig4_left.py --executor ray  # the same on Ray

Tasks land in ``runs/fig4_left/tasks`` (a rerun resumes); the figure, CSV and summary in
``paper_repro/results/``. DTW: total of Euclidean point distances (cbnirl.analysis.metrics).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from cbnirl.analysis.experiments.fig4_left import fig4_left_figure, fig4_left_rows
from cbnirl.analysis.experiments.scripts import (
    FitSettings,
    fit_kwargs,
    parse_args,
    planned_results,
    print_rows,
    publish,
)
from cbnirl.analysis.jobs.sweep import Task, run_sweep
from cbnirl.analysis.methods import PLANE_METHODS, plane_models

TRIAL = "cbnirl.analysis.experiments.fig4_left:semicircle_trial"
COLUMNS = ("method", "eta", "trials", "subgoals_mean", "dtw_total_mean", "dtw_total_std",
           "floor_dtw_mean", "ratio_to_floor_mean", "dtw_resampled_mean",
           "reached_goal")  # fmt: skip


@dataclass(frozen=True)
class Args(FitSettings):
    # A log grid from 1e-2 to 16 that holds 0.1 and 1 exactly (the paper's reference points).
    etas: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 2.0, 4.0, 8.0, 16.0)
    methods: tuple[str, ...] = tuple(PLANE_METHODS)  # cbnirl, bnirl, maxent, deepmaxent
    seeds: int = 5
    seed: int = 0  # trial seeds are seed, seed + 1, ...
    out: Path = Path("runs/fig4_left")
    results: Path = Path("paper_repro/results")


def tasks(args: Args) -> list[Task]:
    """One task per (method, eta, seed); the baselines have no eta."""
    out = []
    sampler = fit_kwargs(args)
    for s in range(args.seed, args.seed + args.seeds):
        for m in args.methods:
            etas = args.etas if m in plane_models() else (None,)
            for eta in etas:
                key = f"{m}_eta={eta:.4g}_seed={s}" if eta is not None else f"{m}_seed={s}"
                kwargs = {"method": m, "eta": eta, "seed": s, **sampler}
                out.append(Task(key, TRIAL, kwargs))
    return out


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    planned = tasks(args)
    report = run_sweep(planned, args.out, progress=progress, desc="fig4 left", **executor)
    rows = fig4_left_rows(list(planned_results(planned, args.out).values()))
    print_rows(rows, "Fig. 4 left (DTW: total of Euclidean point distances)", COLUMNS)
    publish(args, "fig4_left", rows, fig4_left_figure(rows), {"rows": rows}, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
