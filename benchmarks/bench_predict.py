"""Prediction in new passages: what one Fig. 4-right task costs, and its parts.

For ``--passages`` random sinusoidal passages (the Fig. 4-right box) this times, per passage:
building the 5000-state roadmap (confined between the walls, the default; and unconfined, for
comparison), replaying a learned task on it (exact BFS Q*, the default for deterministic moves,
against JAX value iteration as the reference, both in this run), and DTW against the reference
path (dtaidistance's C DTW, the default, against tslearn's, after its JIT warm-up). The task is
the one CBN-IRL learns on passages: one subgoal at the goal with |wall_ratio - 0.5| <= 0.2.
Prints medians and writes JSON.

    .venv/bin/python benchmarks/bench_predict.py [--passages 10] [--out FILE]

A smoke run: ``--passages 1 --n-states 500 --out /tmp/bench_predict.json``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from cbnirl.analysis.experiments.fig4_right import random_passages
from cbnirl.analysis.metrics import dtw
from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance
from cbnirl.inference.replay.predict import PredictConfig, rollout
from cbnirl.inference.replay.task import LearnedPartition, LearnedTask
from cbnirl.sim.plane.builtins import sinusoid
from cbnirl.sim.plane.demos import reference_path
from cbnirl.sim.plane.features import feature_names, features
from cbnirl.sim.plane.roadmap import RoadmapConfig, build_roadmap


def _task(world, p_success: float) -> LearnedTask:
    goal = LearnedPartition(
        features(world, world.goal)[0], np.array([0]), np.array([0.5]), np.array([0.2])
    )
    return LearnedTask(feature_names(world), (goal,), 0.95, p_success)


def _clock(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _passage(params: dict, n_states: int, seed: int) -> dict:
    from tslearn.metrics import dtw_path_from_metric

    world = sinusoid(**params)
    rm, t_conf = _clock(lambda: build_roadmap(world, RoadmapConfig(n_states, seed=seed), False))
    unconf = RoadmapConfig(n_states, seed=seed, confine=False)
    _, t_unconf = _clock(lambda: build_roadmap(world, unconf, False))
    cfg = PredictConfig(seed=seed)
    pred, t_bfs = _clock(lambda: rollout(_task(world, 1.0), world, rm, cfg))
    # p slightly below 1 takes the value-iteration path; the greedy path must not change.
    vi, t_vi = _clock(lambda: rollout(_task(world, 1.0 - 1e-9), world, rm, cfg))
    ref = reference_path(world)
    d, t_dtw = _clock(lambda: dtw(pred.positions, ref))
    d_ts, t_ts = _clock(lambda: dtw_path_from_metric(pred.positions, ref, metric="euclidean")[1])
    return {
        "params": params,
        "states": len(rm.states),
        "roadmap_confined_s": t_conf,
        "roadmap_unconfined_s": t_unconf,
        "rollout_bfs_s": t_bfs,
        "rollout_vi_s": t_vi,
        "same_path": bool(np.array_equal(pred.visited, vi.visited)),
        "dtw_dtaidistance_s": t_dtw,
        "dtw_tslearn_s": t_ts,
        "dtw_agree": bool(np.isclose(d.total, d_ts)),
        "reached_goal": pred.reached_goal,
        "collisions": pred.collisions,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passages", type=int, default=10)
    parser.add_argument("--n-states", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_predict.json"))
    parser.add_argument(
        "--warmup-states", type=int, default=500, help="roadmap of the untimed warm-up passage"
    )
    args = parser.parse_args(argv)
    from tslearn.metrics import dtw_path_from_metric

    dtw_path_from_metric(np.zeros((3, 2)), np.ones((4, 2)))  # JIT warm-up, not timed
    warm = random_passages(1, args.seed + 1)[0]
    _passage(warm, args.warmup_states, args.seed)  # JAX compile of the VI path, not timed
    rows = [_passage(p, args.n_states, args.seed) for p in random_passages(args.passages, 7)]
    keys = [k for k in rows[0] if k.endswith("_s")]
    med = {k: statistics.median(r[k] for r in rows) for k in keys}
    per_task = med["roadmap_confined_s"] + 8 * (med["rollout_bfs_s"] + med["dtw_dtaidistance_s"])
    print(f"{args.passages} passages, {args.n_states} states, medians on {platform.node()}:")
    print(f"{'quantity':34s} {'median s':>10s}")
    for k in keys:
        print(f"{k:34s} {med[k]:10.4f}")
    print(f"{'one Fig.4-right task (8 tasks)':34s} {per_task:10.3f}")
    print(f"1000 passages, 2 workers: about {1000 * per_task / 2 / 60:.1f} min")
    print(f"greedy paths equal (BFS vs VI): {all(r['same_path'] for r in rows)}; "
          f"DTW equal (dtaidistance vs tslearn): {all(r['dtw_agree'] for r in rows)}")  # fmt: skip
    result = {"medians_s": med, "per_task_s": per_task, "rows": rows, "config": vars(args)}
    result["config"]["out"] = str(args.out)
    result["provenance"] = provenance(result["config"], args.seed)
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
