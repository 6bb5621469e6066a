"""The SQP planner of one arm leg: solve time per trajectory on the straight-pipe leg.

The straight-pipe leg of ``tests/sim/sqp/test_solver.py``: the clamp threaded at the opening,
the goal at its far end, aligned; ``centre_alignment <= 0.01`` and
``relative_orientation <= 0.1`` (about 0) at every waypoint; the pipe and the table as
obstacles (margin 0.01 m); L = ``--waypoints`` (20). The start is perturbed ``--starts`` times
(seeded): the clamp centre moved up to ``--radial`` m off the centre line and up to ``--along``
m along it, its axis tilted up to ``--tilt`` rad, then solved by IK from the unperturbed start
(collision-free draws only). Each start is planned once, timed as a whole (``plan_leg``: the IK
of the goal for the initial guess, every linearisation and QP, the dense check), after one
untimed warm-up plan. Prints the distribution (median, p90, max) of the solve time, the
iteration and QP counts, the QP sizes, and writes JSON with provenance.

    .venv/bin/python benchmarks/bench_sqp.py [--starts 20] [--waypoints 20] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance
from cbnirl.sim.arm.ik import solve_ik
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.pipe.tube import load_pipe
from cbnirl.sim.sqp.proxqp import is_plain_build
from cbnirl.sim.sqp.solver import LegProblem, SQPConfig, plan_leg

OUT = Path("benchmarks/results/bench_sqp.json")
# A smoke run (--quick) writes outside the repository: benchmarks/results keeps measured runs.
QUICK_OUT = Path(tempfile.gettempdir()) / "cbnirl_bench" / "bench_sqp_quick.json"
QUICK = {"starts": 3}  # --quick: a smoke run
CONSTRAINTS = (("centre_alignment", 0.0, 0.01), ("relative_orientation", 0.0, 0.1))
TARGET_S = 1.0  # median solve time per trajectory


def _perturbed_starts(args: argparse.Namespace, kin: ArmKinematics, scene: ArmScene):
    """``args.starts`` collision-free start configurations near the threaded opening pose."""
    pipe = scene.pipe
    a, b = pipe.centerline[0], pipe.centerline[-1]
    t = (b - a) / np.linalg.norm(b - a)
    nominal = solve_ik(kin, a, t, HOME_Q).q[0]
    rng = np.random.default_rng(args.seed)
    out = []
    while len(out) < args.starts:
        side = rng.normal(size=3)
        side -= (side @ t) * t
        side /= np.linalg.norm(side)
        p = a + rng.uniform(-args.along, args.along) * t + rng.uniform(0, args.radial) * side
        turn = rng.normal(size=3)
        turn -= (turn @ t) * t
        u = t + np.tan(rng.uniform(0, args.tilt)) * turn / np.linalg.norm(turn)
        res = solve_ik(kin, p, u, nominal, restarts=0)
        if res.success[0] and not scene.in_collision(res.q[0]):
            out.append(res.q[0])
    return out, b, t


def _row(res, seconds: float) -> dict[str, Any]:
    return {
        "seconds": seconds,
        "converged": res.converged,
        "dense_collision_free": res.dense_collision_free,
        "iterations": res.iterations,
        "qp_solves": res.qp_solves,
        "dense_points": res.dense_points,
        "cost": res.cost,
        "violations": res.violations._asdict(),
        "qp_size": res.qp_size._asdict(),
        "reason": res.reason,
    }


def _quantiles(values: list[float]) -> dict[str, float]:
    arr = np.asarray(values, float)
    return {
        "median": float(np.median(arr)),
        "p90": float(np.quantile(arr, 0.9)),
        "max": float(arr.max()),
    }


def bench(args: argparse.Namespace) -> dict[str, Any]:
    """Plan the straight-pipe leg from each perturbed start; one row per start."""
    torch.set_num_threads(1)  # also proxsuite's OpenMP threads (the runtime is shared)
    kin, scene = ArmKinematics(), ArmScene(load_pipe("straight"))
    starts, goal, axis = _perturbed_starts(args, kin, scene)
    config = SQPConfig()

    def problem(q0: np.ndarray) -> LegProblem:
        return LegProblem(scene, kin, q0, goal, axis, CONSTRAINTS, n_waypoints=args.waypoints)

    plan_leg(problem(starts[0]), config)  # warm-up: first torch and proxsuite calls allocate
    rows = []
    for q0 in starts:
        t0 = time.perf_counter()
        res = plan_leg(problem(q0), config)
        rows.append(_row(res, time.perf_counter() - t0))
    return {
        "waypoints": args.waypoints,
        "proxsuite_build": "plain" if is_plain_build() else "vectorised",
        "seconds": _quantiles([r["seconds"] for r in rows]),
        "iterations": _quantiles([r["iterations"] for r in rows]),
        "qp_solves": _quantiles([r["qp_solves"] for r in rows]),
        "success": sum(r["converged"] and r["dense_collision_free"] for r in rows),
        "qp_sizes": sorted({tuple(r["qp_size"].values()) for r in rows}),
        "sqp_config": vars(config),
        "rows": rows,
    }


def _print(result: dict[str, Any], n: int) -> None:
    s, it, qp = result["seconds"], result["iterations"], result["qp_solves"]
    print(f"straight-pipe leg, L = {result['waypoints']}, {n} perturbed starts, "
          f"proxsuite {result['proxsuite_build']} build")  # fmt: skip
    print(f"{'quantity':22s} {'median':>8s} {'p90':>8s} {'max':>8s}")
    print(f"{'solve time (s)':22s} {s['median']:8.3f} {s['p90']:8.3f} {s['max']:8.3f}")
    print(f"{'linearisations':22s} {it['median']:8.0f} {it['p90']:8.1f} {it['max']:8.0f}")
    print(f"{'QP solves':22s} {qp['median']:8.0f} {qp['p90']:8.1f} {qp['max']:8.0f}")
    for var, eq, ineq, box in result["qp_sizes"]:
        print(f"QP: {var} variables, {eq} equality rows, {ineq} inequality rows, {box} box")
    print(f"converged and collision free: {result['success']} / {n}")
    verdict = "met" if s["median"] <= TARGET_S else "MISSED"
    print(f"target median <= {TARGET_S} s: {verdict}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--waypoints", type=int, default=20)
    ap.add_argument("--radial", type=float, default=0.004, help="m off the centre line")
    ap.add_argument("--along", type=float, default=0.02, help="m along the pipe, either way")
    ap.add_argument("--tilt", type=float, default=0.04, help="rad")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="3 starts: a smoke run")
    ap.add_argument("--out", type=Path, default=None, help=f"default {OUT} ({QUICK_OUT} if quick)")
    args = ap.parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    args.out = args.out or (QUICK_OUT if args.quick else OUT)  # a smoke run keeps the record
    print(f"bench_sqp on {platform.node()}{' (quick)' if args.quick else ''}")
    result = bench(args)
    _print(result, args.starts)
    config = vars(args) | {"out": str(args.out)}
    result |= {"config": config, "provenance": provenance(config, args.seed)}
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
