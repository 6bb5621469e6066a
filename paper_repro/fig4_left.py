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

from cbnirl.analysis.fig4 import fig4_left_figure, fig4_left_rows
from cbnirl.analysis.io import atomic_savefig
from cbnirl.analysis.scripts import fail_on, parse_args, write_csv, write_summary
from cbnirl.analysis.sweep import Task, collect, run_sweep

TRIAL = "cbnirl.analysis.experiments:semicircle_trial"


@dataclass(frozen=True)
class Args:
    # A log grid from 1e-2 to 16 that holds 0.1 and 1 exactly (the paper's reference points).
    etas: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 2.0, 4.0, 8.0, 16.0)
    methods: tuple[str, ...] = ("cbnirl", "bnirl", "maxent", "deepmaxent")
    seeds: int = 5
    seed: int = 0  # trial seeds are seed, seed + 1, ...
    n_states: int = 5000
    chains: int = 4
    warmup: int = 500
    samples: int = 3000
    truncation: int = 20  # most partitions K; above the paper's subgoal counts at these eta
    out: Path = Path("runs/fig4_left")
    results: Path = Path("paper_repro/results")


def tasks(args: Args) -> list[Task]:
    """One task per (method, eta, seed); the baselines have no eta."""
    out = []
    sampler = {"n_states": args.n_states, "chains": args.chains, "warmup": args.warmup}
    sampler["samples"] = args.samples
    sampler["truncation"] = args.truncation
    for s in range(args.seed, args.seed + args.seeds):
        for m in args.methods:
            etas = args.etas if m in ("cbnirl", "bnirl") else (None,)
            for eta in etas:
                key = f"{m}_eta={eta:.4g}_seed={s}" if eta is not None else f"{m}_seed={s}"
                kwargs = {"method": m, "eta": eta, "seed": s, **sampler}
                out.append(Task(key, TRIAL, kwargs))
    return out


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    planned = tasks(args)
    report = run_sweep(planned, args.out, progress=progress, desc="fig4 left", **executor)
    keys = {t.key for t in planned}
    records = [r["result"] for r in collect(args.out) if r["key"] in keys]
    rows = fig4_left_rows(records)
    write_csv(args.results / "fig4_left.csv", rows)
    atomic_savefig(args.results / "fig4_left.png", fig4_left_figure(rows), dpi=120)
    write_summary(args.results / "fig4_left.json", args, {"rows": rows}, report)
    for row in rows:
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()})
    fail_on(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
