"""Where Table 1's planning time goes: per row (and pipe) of a ``paper_repro/table1.py`` sweep,
from the sweep's own task records (``runs/table1/plans/tasks/*.json``), nothing re-run.

For each row: poses planned, successes, the median seconds per pose, the median and p90 SQP
seconds per leg (every leg of the plans as recorded), the task-seconds (the tasks' own
``seconds``, summed) and their share. For the sweep as a whole: the task-seconds and the wall
time from the first task's start to the last one's end (record times), which with the local
executor's workers on all cores is what "the whole Table 1 takes".

    .venv/bin/python benchmarks/table1_cost.py [--plans runs/table1/plans] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance

PLANS = Path("runs/table1/plans")
OUT = Path("benchmarks/results/table1_cost.json")
TARGET_MIN = 60.0  # budget in minutes for the whole table, local executor
FULL_PLANS = 7 * 4 * 100  # rows x pipes x initial poses of the paper's table


def row_of(key: str) -> tuple[str, str]:
    """``(pipe, row)`` of a plan task key ``{pipe}_{row}_poses=AAA-BBB``."""
    head = key.rsplit("_poses=", 1)[0]
    pipe, _, row = head.partition("_")
    return pipe, row


def _records(plans: Path) -> list[dict[str, Any]]:
    files = sorted((plans / "tasks").glob("*.json"))
    if not files:
        raise SystemExit(f"{plans}: no finished plan tasks under tasks/ (run table1.py first)")
    return [json.loads(f.read_text()) for f in files]


def _stats(records: list[dict[str, Any]]) -> dict[str, Any]:
    poses = [p for r in records for p in r["result"]["poses"]]
    legs = [s for p in poses for s in p["leg_sqp_seconds"]]
    # QP solves of the legs that converged: how close they come to SQPConfig.max_qp_solves
    solves = [
        n
        for p in poses
        if "leg_qp_solves" in p  # records without the field are skipped
        for n, ok in zip(p["leg_qp_solves"], p["leg_success"], strict=True)
        if ok
    ]
    return {
        "poses": len(poses),
        "successes": int(sum(p["success"] for p in poses)),
        "median_s_per_pose": float(np.median([p["seconds"] for p in poses])),
        "median_sqp_s_per_leg": float(np.median(legs)) if legs else None,
        "p90_sqp_s_per_leg": float(np.percentile(legs, 90)) if legs else None,
        "p99_qp_solves_converged_leg": float(np.percentile(solves, 99)) if solves else None,
        "max_qp_solves_converged_leg": max(solves, default=None),
        "task_seconds": float(sum(r["seconds"] for r in records)),
    }


def _wall(records: list[dict[str, Any]]) -> float:
    ends = [datetime.fromisoformat(r["provenance"]["created"]).timestamp() for r in records]
    starts = [e - r["seconds"] for e, r in zip(ends, records, strict=True)]
    return max(ends) - min(starts)


def cost(plans: Path) -> dict[str, Any]:
    """The cost table of the sweep under ``plans`` (module docstring)."""
    records = _records(plans)
    by_row: dict[str, list] = defaultdict(list)
    by_cell: dict[str, list] = defaultdict(list)
    for r in records:
        pipe, row = row_of(r["key"])
        by_row[row].append(r)
        by_cell[f"{row}/{pipe}"].append(r)
    total = sum(r["seconds"] for r in records)
    rows = {row: _stats(rs) | {"share": sum(r["seconds"] for r in rs) / total}
            for row, rs in by_row.items()}  # fmt: skip
    return {
        "plans": str(plans),
        "tasks": len(records),
        "task_seconds": float(total),
        "wall_seconds": float(_wall(records)),
        "rows": rows,
        "cells": {cell: _stats(rs) for cell, rs in sorted(by_cell.items())},
    }


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _print(res: dict[str, Any]) -> None:
    print("| row | poses | successes | median s/pose | median SQP s/leg | p90 SQP s/leg "
          "| task s | share |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for row, s in sorted(res["rows"].items(), key=lambda kv: -kv[1]["task_seconds"]):
        print(f"| {row} | {s['poses']} | {s['successes']} | {_fmt(s['median_s_per_pose'], 1)} "
              f"| {_fmt(s['median_sqp_s_per_leg'])} | {_fmt(s['p90_sqp_s_per_leg'])} "
              f"| {s['task_seconds']:.0f} | {100 * s['share']:.0f}% |")  # fmt: skip
    wall = res["wall_seconds"] / 60
    poses = sum(s["poses"] for s in res["rows"].values())
    head = f"{res['tasks']} tasks, {poses} plans, {res['task_seconds']:.0f} task-s"
    head += f", wall {wall:.1f} min"
    if poses < FULL_PLANS:  # a part of the table: no verdict, the rate only
        print(f"{head}; partial ({poses} of {FULL_PLANS} plans): at this rate the whole table "
              f"takes about {wall * FULL_PLANS / poses:.0f} min")  # fmt: skip
    else:
        verdict = "met" if wall <= TARGET_MIN else "MISSED"
        print(f"{head} (target {TARGET_MIN:.0f} min: {verdict})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=Path, default=PLANS, help=f"a sweep's plans (default {PLANS})")
    ap.add_argument("--out", type=Path, default=OUT, help=f"JSON (default {OUT})")
    args = ap.parse_args(argv)
    res = cost(args.plans)
    _print(res)
    config = {"plans": str(args.plans), "out": str(args.out)}
    atomic_write_json(args.out, res | {"config": config, "provenance": provenance(config, 0)})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
