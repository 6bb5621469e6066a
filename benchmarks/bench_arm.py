"""The 5D clamp-passing pipeline: collision checks, roadmaps, kinematics, IK and the fit.

Measures, each a median of ``--repeats`` runs (after one untimed warm-up where a first call
pays for compilation or caches):

(a) clamp collision checks per second: ``ClampPipeScene.in_collision`` on ``--poses`` random
    poses near each built-in pipe (drawn from the tool roadmap's sampling mixture, so the hit
    rate is the one roadmaps see);
(b) the 5D tool-roadmap build for ``--n-states`` states on each built-in pipe, and the share of
    it spent in collision checks;
(c) forward kinematics and Jacobians of the flange for ``--configs`` random configurations
    (``ArmKinematics``, pytorch-kinematics, batched, one torch thread), against MuJoCo's
    ``mj_kinematics`` (and ``mj_jacSite``) over the same configurations, one at a time, as the
    reference in the same run; both must agree;
(d) IK per pose: ``solve_ik`` batched over ``--ik-poses`` clamp poses taken from the expert
    demonstrations of the built-in pipes (the task's workspace), from the home configuration;
(e) the 5D fit on the straight pipe with the default problem config and
    ``FitConfig(method="cbnirl-subsets", eta=0.001)`` (the arm default; 4 chains, 500 warm-up,
    3000 samples), split into roadmap, projection, Q* and sampling (``Run.seconds``); the first
    fit in the process (compilation included) and the median of the further
    ``--fit-repeats - 1``.

Prints a table and writes JSON with provenance.

    .venv/bin/python benchmarks/bench_arm.py [--repeats 3] [--fit-repeats 2] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.jobs.arm_fit import ARM_BETAS, ARM_ETA, ARM_METHOD
from cbnirl.analysis.store.io import atomic_write_json
from cbnirl.analysis.store.provenance import provenance
from cbnirl.sim.pipe.tube import BUILTIN_PIPES
from cbnirl.sim.pipe.world import PipeWorld, load_pipe_world
from cbnirl.sim.tool.space import split

OUT = Path("benchmarks/results/bench_arm.json")
# A smoke run (--quick) writes outside the repository: benchmarks/results keeps measured runs.
QUICK_OUT = Path(tempfile.gettempdir()) / "cbnirl_bench" / "bench_arm_quick.json"
# --quick: every size shrunk so the whole script runs in well under a minute (a smoke run).
QUICK = {
    "poses": 2000,
    "n_states": 800,
    "configs": 100,
    "ik_poses": 20,
    "fit_n_states": 800,
    "fit_chains": 1,
    "fit_warmup": 20,
    "fit_samples": 40,
    "repeats": 1,
    "fit_repeats": 1,
}


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[list[float], Any]:
    """Wall times of ``repeats`` calls of ``fn`` and the last call's result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def _near_pipe_poses(world: PipeWorld, n: int, seed: int) -> np.ndarray:
    """``n`` poses ``(n, 6)`` from the tool roadmap's sampling mixture about ``world``."""
    from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, draw_samples

    rng = np.random.default_rng(seed)
    return draw_samples(world, ToolRoadmapConfig(seed=seed), rng, n)


def bench_collision(pipes: tuple[str, ...], n: int, repeats: int, seed: int) -> list[dict]:
    """(a) ``ClampPipeScene.in_collision`` checks per second on each pipe."""
    from cbnirl.sim.pipe.clamp import ClampPipeScene

    rows = []
    for name in pipes:
        world = load_pipe_world(name)
        scene = ClampPipeScene(world.pipe)
        p, u = split(_near_pipe_poses(world, n, seed), world.weight)
        scene.in_collision(p[:100], u[:100])  # warm-up: first contacts allocate MuJoCo's arena
        times, hits = _timed(lambda s=scene, p=p, u=u: s.in_collision(p, u), repeats)
        med = statistics.median(times)
        rows.append(
            {
                "pipe": name,
                "poses": n,
                "seconds_median": med,
                "seconds_all": times,
                "checks_per_second": n / med,
                "hit_fraction": float(np.mean(hits)),
            }
        )
    return rows


def bench_roadmap(pipes: tuple[str, ...], n_states: int, repeats: int, seed: int) -> list[dict]:
    """(b) 5D tool-roadmap build time on each pipe, and its share of collision checks."""
    from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap

    rows = []
    for name in pipes:
        world = load_pipe_world(name)
        scene = world.scene
        check = scene.in_collision
        spent = {"seconds": 0.0, "poses": 0}

        def counted(p, u, check=check, spent=spent):
            # Instance attribute over the method: counts the roadmap's own checks only.
            t0 = time.perf_counter()
            out = check(p, u)
            spent["seconds"] += time.perf_counter() - t0
            spent["poses"] += len(out)
            return out

        scene.in_collision = counted
        cfg = ToolRoadmapConfig(n_states=n_states, seed=seed)
        times, rm, checks = [], None, []
        for _ in range(repeats):
            spent.update(seconds=0.0, poses=0)
            t, rm = _timed(lambda w=world, c=cfg: build_tool_roadmap(w, c, progress=False), 1)
            times += t
            checks.append(dict(spent))
        med = statistics.median(times)
        rows.append(
            {
                "pipe": name,
                "n_states_target": n_states,
                "states": len(rm.states),
                "boundary_fraction": float(np.mean(rm.collision)),
                "seconds_median": med,
                "seconds_all": times,
                "collision_seconds_median": statistics.median(c["seconds"] for c in checks),
                "collision_poses": checks[-1]["poses"],
            }
        )
    return rows


def _mujoco_reference(q: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
    """Flange poses and Jacobians of ``q`` with MuJoCo, one configuration at a time, timed."""
    import mujoco

    from cbnirl.sim.arm.ur5e import ur5e_mjcf

    model = mujoco.MjModel.from_xml_string(ur5e_mjcf())
    data = mujoco.MjData(model)
    site = model.site("flange").id
    pos, jac = np.zeros((len(q), 3)), np.zeros((len(q), 6, 6))
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    t0 = time.perf_counter()
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        pos[i] = data.site_xpos[site]
    t_fk = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # mj_jacSite needs the com-based frames
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        jac[i, :3], jac[i, 3:] = jacp, jacr
    t_jac = time.perf_counter() - t0
    return {"fk_s": t_fk, "jacobian_s": t_jac}, pos, jac


def bench_kinematics(n: int, repeats: int, seed: int) -> dict:
    """(c) batched FK and Jacobians (pytorch-kinematics) against MuJoCo on the same q."""
    import torch

    from cbnirl.sim.arm.kinematics import ArmKinematics
    from cbnirl.sim.arm.ur5e import UR5E_LIMITS

    torch.set_num_threads(1)
    kin = ArmKinematics()
    lo, hi = np.array(UR5E_LIMITS).T
    q = np.random.default_rng(seed).uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, 6))
    qt = torch.as_tensor(q, dtype=torch.float64)
    kin.forward(qt[:2]), kin.jacobian(qt[:2])  # warm-up: first calls build caches
    t_fk, pose = _timed(lambda: kin.forward(qt), repeats)
    t_jac, jac = _timed(lambda: kin.jacobian(qt), repeats)
    refs = [_mujoco_reference(q) for _ in range(repeats)]
    _, pos_ref, jac_ref = refs[-1]
    return {
        "configs": n,
        "torch_threads": torch.get_num_threads(),
        "torch_fk_s": statistics.median(t_fk),
        "torch_jacobian_s": statistics.median(t_jac),
        "mujoco_fk_s": statistics.median(r[0]["fk_s"] for r in refs),
        "mujoco_jacobian_s": statistics.median(r[0]["jacobian_s"] for r in refs),
        "fk_max_error_m": float(np.abs(pose[:, :3, 3].numpy() - pos_ref).max()),
        "jacobian_max_error": float(np.abs(jac.numpy() - jac_ref).max()),
    }


def _workspace_poses(n: int) -> np.ndarray:
    """``n`` clamp poses ``(n, 6)`` evenly picked from the built-in pipes' expert demos."""
    from cbnirl.sim.pipe.demo import expert_tool_demo

    demos = np.vstack([expert_tool_demo(load_pipe_world(name)) for name in BUILTIN_PIPES])
    return demos[np.linspace(0, len(demos) - 1, n).round().astype(int)]


def bench_ik(n: int, repeats: int) -> dict:
    """(d) batched IK of ``n`` workspace poses from the home configuration, per pose."""
    from cbnirl.sim.arm.ik import solve_ik, tool_forward
    from cbnirl.sim.arm.kinematics import ArmKinematics
    from cbnirl.sim.arm.scene import HOME_Q

    kin = ArmKinematics()
    p, u = split(_workspace_poses(n))
    solve_ik(kin, p[:2], u[:2], HOME_Q)  # warm-up
    times, res = _timed(lambda: solve_ik(kin, p, u, HOME_Q), repeats)
    reached, _ = tool_forward(kin, res.q)
    med = statistics.median(times)
    return {
        "poses": n,
        "seconds_median": med,
        "seconds_all": times,
        "seconds_per_pose": med / n,
        "success_fraction": float(np.mean(res.success)),
        "iterations_median": float(np.median(res.iterations)),
        "position_error_max_m": float(res.position_error.max()),
        "angle_error_max_rad": float(res.angle_error.max()),
        # Independent of the solver's own bookkeeping: FK of the returned q.
        "fk_check_max_m": float(np.abs(reached.numpy() - p).max()),
    }


def bench_fit(args: argparse.Namespace) -> dict:
    """(e) the whole 5D fit on the straight pipe, split into its parts (``Run.seconds``)."""
    import dataclasses

    from cbnirl.analysis.jobs.fit import fit_world
    from cbnirl.inference.sampler.fit import FitConfig
    from cbnirl.inference.tool_problem import arm_problem_config

    problem = arm_problem_config()
    if args.fit_n_states is not None:
        roadmap = dataclasses.replace(problem.roadmap, n_states=args.fit_n_states)
        problem = dataclasses.replace(problem, roadmap=roadmap)
    sizes = {
        k: v
        for k, v in {
            "chains": args.fit_chains,
            "warmup": args.fit_warmup,
            "samples": args.fit_samples,
        }.items()
        if v is not None
    }
    # As `cbnirl arm fit` does by default: per-feature constraint subsets, parallel tempering.
    fit_cfg = FitConfig(method=ARM_METHOD, eta=ARM_ETA, tempering=ARM_BETAS, **sizes)
    world = load_pipe_world("straight")
    rows = []
    for _ in range(args.fit_repeats):
        t0 = time.perf_counter()
        run = fit_world(world, None, problem, fit_cfg, progress=False)
        wall = time.perf_counter() - t0
        rows.append(
            {
                **{k: float(v) for k, v in run.seconds.items()},
                "wall": wall,
                "states": len(run.problem.states),
                "observations": len(run.visited) - 1,
                "candidate_subgoals": len(run.problem.subgoals),
                "constraint_rows": int(run.layout.n_rows),
                "mode_subgoals": len(run.result.mode.partitions),
            }
        )
    parts = [k for k in rows[0] if k in ("roadmap", "projection", "qstar", "sampling", "wall")]
    warm = rows[1:]
    return {
        "fit": fit_cfg.to_dict(),
        "roadmap_states_target": problem.roadmap.n_states,
        "first": rows[0],
        "warm_median": {k: statistics.median(r[k] for r in warm) for k in parts} if warm else None,
        "rows": rows,
    }


def _print(result: dict) -> None:
    print(f"\n(a) clamp collision checks, {result['collision'][0]['poses']} poses near each pipe")
    print(f"{'pipe':10s} {'checks/s':>10s} {'hits':>6s} {'median s':>9s}")
    for r in result["collision"]:
        print(
            f"{r['pipe']:10s} {r['checks_per_second']:10.0f} {r['hit_fraction']:6.2f} "
            f"{r['seconds_median']:9.3f}"
        )
    print(f"\n(b) tool roadmap, {result['roadmap'][0]['n_states_target']} states")
    print(f"{'pipe':10s} {'states':>7s} {'build s':>8s} {'collision s':>12s} {'boundary':>9s}")
    for r in result["roadmap"]:
        print(
            f"{r['pipe']:10s} {r['states']:7d} {r['seconds_median']:8.2f} "
            f"{r['collision_seconds_median']:12.2f} {r['boundary_fraction']:9.2f}"
        )
    k = result["kinematics"]
    print(f"\n(c) kinematics, {k['configs']} configurations, torch threads {k['torch_threads']}")
    print(f"{'':10s} {'torch (batched) ms':>19s} {'MuJoCo (loop) ms':>17s} {'ratio':>6s}")
    for part in ("fk", "jacobian"):
        t, m = k[f"torch_{part}_s"], k[f"mujoco_{part}_s"]
        print(f"{part:10s} {1e3 * t:19.2f} {1e3 * m:17.2f} {m / t:6.2f}")
    print(f"max |torch - MuJoCo|: flange {k['fk_max_error_m']:.1e} m, "
          f"Jacobian {k['jacobian_max_error']:.1e}")  # fmt: skip
    ik = result["ik"]
    print(
        f"\n(d) IK, {ik['poses']} poses batched: {1e3 * ik['seconds_per_pose']:.2f} ms per pose "
        f"({ik['seconds_median']:.2f} s), success {ik['success_fraction']:.2f}, median "
        f"{ik['iterations_median']:.0f} iterations"
    )
    f = result["fit"]
    print(f"\n(e) 5D fit, straight pipe, {f['fit']['chains']} chains x "
          f"({f['fit']['warmup']} + {f['fit']['samples']}), seconds")  # fmt: skip
    print(f"{'part':12s} {'first':>8s} {'warm':>8s}")
    for part in ("roadmap", "projection", "qstar", "sampling", "wall"):
        warm = f["warm_median"][part] if f["warm_median"] else float("nan")
        print(f"{part:12s} {f['first'][part]:8.2f} {warm:8.2f}")
    print(f"mode subgoals: {[r['mode_subgoals'] for r in f['rows']]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fit-repeats", type=int, default=2, help="the first pays compilation")
    ap.add_argument("--poses", type=int, default=20000)
    ap.add_argument("--n-states", type=int, default=5000)
    ap.add_argument("--configs", type=int, default=1000)
    ap.add_argument("--ik-poses", type=int, default=200)
    ap.add_argument("--fit-n-states", type=int, default=None, help="default: the problem's")
    ap.add_argument("--fit-chains", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-warmup", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-samples", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="every size shrunk: a smoke run")
    ap.add_argument("--out", type=Path, default=None, help=f"default {OUT} ({QUICK_OUT} if quick)")
    args = ap.parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    # A smoke run must not overwrite the recorded numbers.
    args.out = args.out or (QUICK_OUT if args.quick else OUT)
    pipes = BUILTIN_PIPES
    print(f"bench_arm on {platform.node()}{' (quick)' if args.quick else ''}")
    result: dict[str, Any] = {
        "collision": bench_collision(pipes, args.poses, args.repeats, args.seed),
        "roadmap": bench_roadmap(pipes, args.n_states, args.repeats, args.seed),
        "kinematics": bench_kinematics(args.configs, args.repeats, args.seed),
        "ik": bench_ik(args.ik_poses, args.repeats),
        "fit": bench_fit(args),
    }
    _print(result)
    config = vars(args) | {"out": str(args.out)}
    result |= {"config": config, "provenance": provenance(config, args.seed)}
    atomic_write_json(args.out, result)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
