"""Threads of the local sweep's workers: the same plan tasks on a pool of all CPUs, each worker
with its share of the threads (the default, :func:`cbnirl.analysis.jobs.executors.limit_threads`)
and with the libraries' own defaults (a thread per core in every worker: the reference).

The tasks are TO+Human plans (``plan_initial_poses``, no fit needed) of ``--poses`` initial
poses on each of ``--pipes``, split in ``--chunks`` tasks per pipe: SQP legs whose QPs
proxsuite solves with OpenMP, the work of ``paper_repro/table1.py``. The two settings run
``--repeats`` times, alternating, in fresh pools; the table gives the median wall time of a
pool and the median seconds of a task, and their ratio.

    .venv/bin/python benchmarks/bench_sweep_threads.py [--poses 6] [--repeats 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.arm_plan import TASK_FN
from cbnirl.analysis.jobs.executors import run_local, worker_threads
from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance

OUT = Path("benchmarks/results/bench_sweep_threads.json")


def _jobs(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any]]]:
    chunks = np.array_split(np.arange(args.poses), args.chunks)
    return [
        (
            f"{pipe}_{c[0]}",
            TASK_FN,
            {
                "run_dir": None,
                "pipe": pipe,
                "n_poses": args.poses,
                "seed": args.seed,
                "method": "human",
                "pose_indices": c.tolist(),
            },
        )  # fmt: skip
        for pipe in args.pipes
        for c in chunks
    ]


def _pool(jobs, workers: int, share: bool) -> tuple[float, list[float]]:
    seconds: list[float] = []

    def done(key: str, outcome: dict[str, Any]) -> None:
        if not outcome["ok"]:
            raise RuntimeError(f"{key}: {outcome['error']}")
        seconds.append(outcome["seconds"])

    t0 = time.perf_counter()
    run_local(jobs, workers, done, share_threads=share)
    return time.perf_counter() - t0, seconds


def bench(args: argparse.Namespace) -> dict[str, Any]:
    jobs = _jobs(args)
    runs: dict[str, dict[str, list]] = {k: {"wall": [], "task": []} for k in ("shared", "default")}
    for _ in range(args.repeats):
        for name, share in (("shared", True), ("default", False)):
            wall, tasks = _pool(jobs, args.workers, share)
            runs[name]["wall"].append(wall)
            runs[name]["task"].extend(tasks)
    return {
        name: {
            "median_wall_s": float(np.median(r["wall"])),
            "median_task_s": float(np.median(r["task"])),
            "walls": r["wall"],
        }  # fmt: skip
        for name, r in runs.items()
    } | {"tasks": len(jobs), "workers": args.workers, "threads": worker_threads(args.workers)}


def _print(res: dict[str, Any]) -> None:
    print(f"{res['tasks']} tasks on {res['workers']} workers "
          f"({res['threads']} thread(s) each when shared)")  # fmt: skip
    print("| threads | median pool wall s | median task s |")
    print("|---|---|---|")
    for name in ("shared", "default"):
        r = res[name]
        print(f"| {name} | {r['median_wall_s']:.1f} | {r['median_task_s']:.1f} |")
    ratio = res["default"]["median_wall_s"] / res["shared"]["median_wall_s"]
    print(f"default / shared wall: {ratio:.2f}x")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=6, help="initial poses per pipe")
    ap.add_argument("--pipes", nargs="+", default=["straight", "bend90"])
    ap.add_argument("--chunks", type=int, default=2, help="tasks per pipe")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    print(f"bench_sweep_threads on {platform.node()}")
    res = bench(args)
    _print(res)
    config = vars(args) | {"out": str(args.out)}
    atomic_write_json(
        args.out, res | {"config": config, "provenance": provenance(config, args.seed)}
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
