"""Table 1's shared roadmaps: building a pose's tool-pose roadmap against reading it back.

Every Table 1 row that replays or searches a roadmap (TO+CBN-IRL and TO+BN-IRL at two etas,
Dijkstra: 5 rows) builds initial pose ``k``'s roadmap from the same world and settings, seeded
``pose_seed + k``; with the sweep's roadmap folder (:mod:`cbnirl.analysis.store.roadmap_cache`) one
row builds it and four read it. For ``--poses`` initial poses of each pipe (Table 1's sample:
100 poses, seed 0, the first ones of it), this times the build (``build_tool_roadmap``, as the
plans call it), the write and the read, checks that the roadmap read back is the one built, and
projects the saving on the whole table (400 poses, 4 reads instead of 4 builds each).

    .venv/bin/python benchmarks/bench_roadmap_cache.py [--poses 5] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.arm_plan import initial_poses, pose_world
from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance
from cbnirl.analysis.store.roadmap_cache import load_roadmap, save_roadmap
from cbnirl.sim.pipe.tube import BUILTIN_PIPES
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap

OUT = Path("benchmarks/results/bench_roadmap_cache.json")
# A smoke run (--quick) writes outside the repository: benchmarks/results keeps measured runs.
QUICK_OUT = Path(tempfile.gettempdir()) / "cbnirl_bench" / "bench_roadmap_cache_quick.json"
TABLE_POSES = 400  # Table 1: 100 initial poses on each of 4 pipes
TABLE_READS = 4  # rows that read a pose's roadmap another row built


def _same(a, b) -> bool:
    arrays = ("states", "neighbors", "features", "collision")
    return all(
        getattr(a, f).dtype == getattr(b, f).dtype and np.array_equal(getattr(a, f), getattr(b, f))
        for f in arrays
    ) and (a.feature_names, a.start, a.goal) == (b.feature_names, b.start, b.goal)


def _pose(world, cfg: ToolRoadmapConfig, folder: Path, reads: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    built = build_tool_roadmap(world, cfg, progress=False)
    build_s = time.perf_counter() - t0
    path = folder / f"pose{cfg.seed}.npz"
    t0 = time.perf_counter()
    save_roadmap(path, built)
    write_s = time.perf_counter() - t0
    times, same = [], True
    for _ in range(reads):
        t0 = time.perf_counter()
        back = load_roadmap(path)
        times.append(time.perf_counter() - t0)
        same &= _same(back, built)
    return {"states": len(built.states), "build_s": build_s, "write_s": write_s,
            "read_s": float(np.median(times)), "bytes": path.stat().st_size,
            "same": bool(same)}  # fmt: skip


def bench(args: argparse.Namespace) -> dict[str, Any]:
    rows: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for pipe in args.pipes:
            base, poses = initial_poses(pipe, args.sample, args.pose_seed)
            rows[pipe] = []
            for k in range(args.poses):
                cfg = ToolRoadmapConfig(n_states=args.n_states, seed=args.pose_seed + k)
                world = pose_world(base, poses.states[k])
                rows[pipe].append(_pose(world, cfg, Path(tmp), TABLE_READS))
    every = [r for per in rows.values() for r in per]
    build = float(np.median([r["build_s"] for r in every]))
    read = float(np.median([r["read_s"] for r in every]))
    saving = TABLE_POSES * TABLE_READS * (build - read)
    return {"poses": rows, "median_build_s": build, "median_read_s": read,
            "all_same": all(r["same"] for r in every),
            "table1_projected_saving_task_s": saving}  # fmt: skip


def _print(result: dict[str, Any]) -> None:
    print(f"{'pipe':10s} {'states':>7s} {'build s':>8s} {'write ms':>9s} {'read ms':>8s} "
          f"{'MB':>5s}  same")  # fmt: skip
    for pipe, per in result["poses"].items():

        def med(key: str, per=per) -> float:
            return float(np.median([r[key] for r in per]))

        print(f"{pipe:10s} {med('states'):7.0f} {med('build_s'):8.3f} "
              f"{1e3 * med('write_s'):9.1f} {1e3 * med('read_s'):8.1f} {med('bytes') / 1e6:5.2f}  "
              f"{all(r['same'] for r in per)}")  # fmt: skip
    saving = result["table1_projected_saving_task_s"]
    print(
        f"median build {result['median_build_s']:.3f} s, read "
        f"{1e3 * result['median_read_s']:.1f} ms; read back bit for bit: {result['all_same']}"
    )
    print(f"Table 1 (400 poses, 4 of 5 roadmaps read instead of built): about {saving:.0f} "
          f"task-seconds saved, {saving / 120:.1f} min on 2 workers")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=5, help="initial poses per pipe (5)")
    ap.add_argument("--pipes", nargs="+", default=list(BUILTIN_PIPES))
    ap.add_argument("--sample", type=int, default=100, help="size of the pose sample (100)")
    ap.add_argument("--pose-seed", type=int, default=0)
    ap.add_argument("--n-states", type=int, default=5000)
    ap.add_argument("--quick", action="store_true", help="1 pose of 2 pipes: a smoke run")
    ap.add_argument("--out", type=Path, default=None, help=f"default {OUT} ({QUICK_OUT} if quick)")
    args = ap.parse_args(argv)
    if args.quick:
        args.poses, args.pipes = 1, args.pipes[:2]
    args.out = args.out or (QUICK_OUT if args.quick else OUT)
    print(f"bench_roadmap_cache on {platform.node()}{' (quick)' if args.quick else ''}")
    result = bench(args)
    _print(result)
    config = vars(args) | {"out": str(args.out)}
    result |= {"config": config, "provenance": provenance(config, args.pose_seed)}
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
