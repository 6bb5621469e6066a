"""Q* precomputation on the default semicircle problem, against plain NumPy value iteration.

Default problem: the built-in semicircle, 5000 roadmap states, 12 actions, every distinct observed
state a candidate subgoal, M = 10 constraint means plus "no constraint". Measures the whole
precomputation (every subgoal x constraint) for the exact BFS path (p = 1, the default), the JAX
value iteration at p = 1 and at p = 0.85, and the NumPy reference on a sample of solves (its total
is extrapolated from the per-solve median and says so). Prints a table and writes JSON.

    .venv/bin/python benchmarks/bench_qstar.py [--repeats 3] [--numpy-solves 12] [--out FILE]

A smoke run: ``--repeats 1 --numpy-solves 1 --n-states 800 --grid-size 2 --out /tmp/q.json``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from numpy_vi import numpy_value_iteration  # noqa: E402

from cbnirl.analysis.store.io import atomic_write_json  # noqa: E402
from cbnirl.analysis.store.provenance import provenance  # noqa: E402
from cbnirl.inference.problem import ProblemConfig, prepare  # noqa: E402
from cbnirl.models.mdp import constraint_masks  # noqa: E402
from cbnirl.models.qtables import precompute_qtables  # noqa: E402
from cbnirl.sim.plane.builtins import semicircle  # noqa: E402
from cbnirl.sim.plane.roadmap import RoadmapConfig  # noqa: E402


def _time_precompute(problem, solver: str, repeats: int) -> dict:
    precompute_qtables(problem, solver=solver, progress=False)  # compile / warm caches
    times, qt = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        qt = precompute_qtables(problem, solver=solver, progress=False)
        times.append(time.perf_counter() - t0)
    n_c, n_g = qt.q_obs.shape[:2]
    n_s, n_a = problem.neighbors.shape
    med = statistics.median(times)
    backups = float(np.sum(qt.iterations)) * n_g * n_s * n_a
    return {
        "solver": solver,
        "p_success": problem.p_success,
        "seconds_median": med,
        "seconds_all": times,
        "solves": n_c * n_g,
        "solves_per_second": n_c * n_g / med,
        "sweeps_per_constraint": qt.iterations.tolist(),
        "backups_per_second": backups / med if solver == "vi" else None,
        "_qt": qt,
    }


def _time_numpy(problem, qt, n_solves: int, seed: int) -> dict:
    masks = constraint_masks(problem)
    n_c, n_g = qt.q_obs.shape[:2]
    rng = np.random.default_rng(seed)
    pick = rng.choice(n_c * n_g, size=min(n_solves, n_c * n_g), replace=False)
    times, sweeps, err = [], [], 0.0
    for flat in pick:
        c, g = divmod(int(flat), n_g)
        t0 = time.perf_counter()
        v, n = numpy_value_iteration(
            problem.neighbors, masks[c], int(problem.subgoals[g]), problem.gamma, problem.p_success
        )
        times.append(time.perf_counter() - t0)
        sweeps.append(n)
        err = max(err, float(np.abs(v - qt.values[c, g]).max()))
    per = statistics.median(times)
    n_s, n_a = problem.neighbors.shape
    return {
        "solver": "numpy (reference)",
        "p_success": problem.p_success,
        "solves_timed": len(pick),
        "seconds_per_solve_median": per,
        "seconds_median": per * n_c * n_g,
        "extrapolated": True,
        "solves": n_c * n_g,
        "solves_per_second": 1.0 / per,
        "backups_per_second": statistics.median(sweeps) * n_s * n_a / per,
        "max_abs_diff_vs_cbnirl": err,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy-solves", type=int, default=12)
    ap.add_argument("--n-states", type=int, default=5000)
    ap.add_argument("--grid-size", type=int, default=ProblemConfig().grid_size, help="M")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_qstar.json"))
    args = ap.parse_args(argv)

    roadmap = RoadmapConfig(n_states=args.n_states, seed=args.seed)
    cfg = ProblemConfig(roadmap=roadmap, grid_size=args.grid_size)
    t0 = time.perf_counter()
    prep = prepare(semicircle(), config=cfg, progress=False)
    prep_seconds = time.perf_counter() - t0
    det = prep.problem
    sto = det._replace(p_success=0.85)
    rows = [
        _time_precompute(det, "bfs", args.repeats),
        _time_precompute(det, "vi", args.repeats),
        _time_precompute(sto, "vi", args.repeats),
    ]
    rows.append(_time_numpy(det, rows[1]["_qt"], args.numpy_solves, args.seed))
    rows.append(_time_numpy(sto, rows[2]["_qt"], args.numpy_solves, args.seed))
    for r in rows:
        r.pop("_qt", None)
    ref = {0.85: rows[4]["seconds_median"], 1.0: rows[3]["seconds_median"]}

    n_s, n_a = det.neighbors.shape
    print(
        f"Q* precomputation, semicircle: {n_s} states x {n_a} actions, "
        f"{rows[0]['solves']} solves; problem built in {prep_seconds:.1f} s\n"
    )
    print(f"{'solver':<20}{'p':>6}{'total s':>10}{'solves/s':>11}{'backups/s':>12}{'speed-up':>10}")
    for r in rows:
        bps = "-" if r["backups_per_second"] is None else f"{r['backups_per_second']:.3g}"
        total = f"{r['seconds_median']:.3f}" + ("*" if r.get("extrapolated") else "")
        speed = ref[r["p_success"]] / r["seconds_median"]
        r["speedup_vs_numpy"] = speed
        print(
            f"{r['solver']:<20}{r['p_success']:>6}{total:>10}{r['solves_per_second']:>11.0f}"
            f"{bps:>12}{speed:>9.0f}x"
        )
    print("\n* extrapolated from the median of timed NumPy solves; speed-up vs NumPy at the same p")
    result = {
        "benchmark": "bench_qstar",
        "machine": {"cpus": __import__("os").cpu_count(), "platform": platform.platform()},
        "problem": {
            "states": n_s,
            "actions": n_a,
            "subgoals": len(det.subgoals),
            "constraints": int(rows[0]["solves"] // len(det.subgoals)),
            "prepare_seconds": prep_seconds,
        },
        "rows": rows,
        **provenance(vars(args) | {"out": str(args.out)}, args.seed),
    }
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
