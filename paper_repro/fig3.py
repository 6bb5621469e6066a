"""Fig. 3: BN-IRL against CBN-IRL trajectories. Top: the semicircle (trained and replayed in
it). Bottom: trained on one sinusoidal passage, replayed in a new one.

    python paper_repro/fig3.py

Resumable sweeps under ``runs/fig3`` (``train``, ``test``); the figure and summary in
``paper_repro/results/`` (``fig3.png``, ``fig3.json``).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from cbnirl.analysis.experiments.fig3 import fig3_figure
from cbnirl.analysis.experiments.scripts import (
    FitSettings,
    fail_on,
    fit_kwargs,
    parse_args,
    planned_results,
    write_summary,
)
from cbnirl.analysis.jobs.sweep import Task, run_sweep
from cbnirl.analysis.store.io import atomic_savefig, atomic_write_json, file_sha256
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.demos import reference_path

LEFT = "cbnirl.analysis.experiments.fig4_left:"
RIGHT = "cbnirl.analysis.experiments.fig4_right:"


@dataclass(frozen=True)
class Args(FitSettings):
    semicircle_eta: float = 0.1  # both methods; BN-IRL then finds few subgoals
    passage_eta_cbnirl: float = 0.1
    passage_eta_bnirl: float = 10.0  # the paper's "BN-IRL with many subgoals"
    test_h: float = 2.5  # the new passage
    test_w: float = 2.5
    test_theta0: float = 1.0
    seed: int = 0
    out: Path = Path("runs/fig3")
    results: Path = Path("paper_repro/results")


def _count(n: int) -> str:
    return f"{n} subgoal" + ("" if n == 1 else "s")


def main(argv: list[str] | None = None) -> int:
    args, executor, progress = parse_args(Args, argv, __doc__)
    s, base = fit_kwargs(args), {"seed": args.seed, "h": 1.5, "w": 1.5, "theta0": 0.0}
    train = [
        Task(f"semicircle_{m}", LEFT + "semicircle_trial",
             {"method": m, "eta": args.semicircle_eta, "seed": args.seed, **s})
        for m in ("bnirl", "cbnirl")
    ] + [
        Task(f"passage_{m}", RIGHT + "passage_fit", {"method": m, "eta": eta, **base, **s})
        for m, eta in (("bnirl", args.passage_eta_bnirl), ("cbnirl", args.passage_eta_cbnirl))
    ]  # fmt: skip
    report = run_sweep(train, args.out / "train", progress=progress, desc="fig3", **executor)
    fail_on(report)
    done = planned_results(train, args.out / "train")
    tasks_file = args.out / "passage_tasks.json"
    learned = {m: done[f"passage_{m}"]["task"] for m in ("bnirl", "cbnirl")}
    if not tasks_file.exists() or json.loads(tasks_file.read_text()) != learned:
        atomic_write_json(tasks_file, learned)
    test = {"index": 0, "h": args.test_h, "w": args.test_w, "theta0": args.test_theta0,
            "tasks_file": str(tasks_file), "tasks_sha256": file_sha256(tasks_file),
            "seed": args.seed, "n_states": args.n_states, "keep_paths": True}  # fmt: skip
    test_tasks = [Task("test", RIGHT + "passage_test", test)]
    report = run_sweep(test_tasks, args.out / "test", progress=progress, desc="fig3 test",
                       **executor)  # fmt: skip
    fail_on(report)
    tested = planned_results(test_tasks, args.out / "test")["test"]["results"]
    circle, passage = semicircle(), sinusoid(args.test_h, args.test_w, args.test_theta0)
    panels, summary = [], {}
    for m in ("bnirl", "cbnirl"):
        r = done[f"semicircle_{m}"]
        subgoals = [leg["subgoal_position"] for leg in r["legs"]]
        title = f"semicircle: {m}, {_count(r['n_subgoals'])}, DTW {r['dtw']:.0f}"
        panels.append({"world": circle, "reference": reference_path(circle), "path": r["path"],
                       "subgoals": subgoals, "method": m, "title": title})  # fmt: skip
        summary[f"semicircle_{m}"] = {"n_subgoals": r["n_subgoals"], "dtw": r["dtw"]}
    for m in ("bnirl", "cbnirl"):
        r, k = tested[m], done[f"passage_{m}"]["n_subgoals"]
        title = f"new passage: {m}, {_count(k)}, DTW {r['dtw']:.0f}"
        panels.append({"world": passage, "reference": reference_path(passage), "path": r["path"],
                       "subgoals": r["subgoals"], "method": m, "title": title})  # fmt: skip
        summary[f"passage_{m}"] = {"n_subgoals": k, "dtw": r["dtw"]}
    atomic_savefig(args.results / "fig3.png", fig3_figure(panels), dpi=110)
    write_summary(args.results / "fig3.json", args, summary, report)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
