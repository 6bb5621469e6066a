"""``cbnirl arm``: the clamp-passing world (pipes, rendering, fitting on tool poses)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

PIPE_HELP = "built-in pipe (straight, bend90, bend180, multibend) or a pipe JSON file"
ARM_METHOD = "cbnirl-subsets"
# Parallel tempering by default on the arm: without it, chains stay in the partition structure
# they start in (R-hat 3 on the number of subgoals, straight pipe); with it they agree.
ARM_TEMPERING = "1,0.5,0.25,0.1"


TEMPERING_HELP = (
    "parallel tempering: likelihood powers of each chain's replicas, comma-separated, the first 1 "
    f"(exact posterior, replicas x the cost), or 'none' (arm default {ARM_TEMPERING})"
)


def parse_tempering(text: str) -> tuple[float, ...] | None:
    """``"1,0.5,0.25"`` -> (1.0, 0.5, 0.25); ``"none"`` -> None."""
    if text.strip().lower() in ("none", "off", ""):
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ArmUsageError(
            f"--tempering {text!r}: expected comma-separated numbers or 'none'"
        ) from None


class ArmUsageError(Exception):
    """An output that exists, or an option that makes no sense (the CLI turns it into exit 2)."""


def add_arm_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``arm pipe make``, ``arm show`` and ``arm fit``."""
    from cbnirl.models.variants import REGISTRY

    arm = sub.add_parser("arm", help="the UR5e clamp-passing world: pipes, rendering, fitting")
    asub = arm.add_subparsers(dest="arm_cmd", required=True)
    pipe = asub.add_parser("pipe", help="pipe files")
    psub = pipe.add_subparsers(dest="pipe_cmd", required=True)
    make = psub.add_parser("make", help="write a built-in pipe as a JSON file")
    make.add_argument("name", help="straight, bend90, bend180 or multibend")
    make.add_argument("--out", type=Path, required=True, help="JSON file to write")
    make.add_argument("--force", action="store_true", help="overwrite an existing file")
    show = asub.add_parser("show", help="render the arm, clamp, table and pipe (headless)")
    show.add_argument("--pipe", required=True, help=PIPE_HELP)
    show.add_argument("--demo", type=Path, help="demonstration to draw (default: the expert's)")
    show.add_argument("--out", type=Path, required=True, help="PNG to write")
    show.add_argument("--width", type=int, default=960)
    show.add_argument("--height", type=int, default=720)
    show.add_argument("--force", action="store_true", help="overwrite an existing file")
    fit = asub.add_parser("fit", help="fit CBN-IRL on a clamp demonstration (5D tool poses)")
    fit.add_argument("--pipe", default="straight", help=PIPE_HELP + " (straight)")
    fit.add_argument(
        "--demo", type=Path, help="CSV/NPY of T x 5, T x 6 or T x 7 poses (default: the expert)"
    )
    fit.add_argument(
        "--method",
        default=ARM_METHOD,
        help=f"model variant ({ARM_METHOD}); one of {', '.join(sorted(REGISTRY))}",
    )
    fit.add_argument("--eta", type=float, default=0.001, help="partition concentration (0.001)")
    fit.add_argument("--alpha", type=float, default=100.0, help="rationality (100)")
    fit.add_argument("--seed", type=int, default=0, help="seed of roadmap and sampler (0)")
    fit.add_argument("--n-states", type=int, default=5000, help="roadmap states (5000)")
    fit.add_argument("--truncation", type=int, default=10, help="most partitions, K (10)")
    fit.add_argument("--chains", type=int, default=4)
    fit.add_argument("--warmup", type=int, default=500)
    fit.add_argument("--samples", type=int, default=3000)
    fit.add_argument("--tempering", default=ARM_TEMPERING, help=TEMPERING_HELP)
    fit.add_argument("--out", type=Path, required=True, help="run directory to create")
    fit.add_argument("--force", action="store_true", help="replace an existing run directory")
    fit.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _check_out(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise ArmUsageError(f"{path}: exists (use --force to overwrite)")


def _cmd_pipe_make(args: argparse.Namespace) -> int:
    from cbnirl.analysis.io import atomic_write_json
    from cbnirl.sim.pipes import builtin_pipe

    _check_out(args.out, args.force)
    pipe = builtin_pipe(args.name)
    atomic_write_json(args.out, pipe.to_dict())
    print(f"{pipe.name}: {len(pipe.centerline)} centre-line points, length {pipe.length:.3f} m")
    print(f"pipe: {args.out}")
    return 0


def _demo(args: argparse.Namespace, world):
    from cbnirl.sim.pipe_demo import expert_tool_demo, load_tool_demo

    return expert_tool_demo(world) if args.demo is None else load_tool_demo(args.demo, world)


def _cmd_show(args: argparse.Namespace) -> int:
    from cbnirl.sim.arm_scene import HOME_Q, ArmScene, save_png
    from cbnirl.sim.ik import solve_ik
    from cbnirl.sim.kinematics import ArmKinematics
    from cbnirl.sim.pipe_world import load_pipe_world
    from cbnirl.sim.tool_space import split

    if args.out.suffix.lower() != ".png":
        raise ArmUsageError(f"--out {args.out}: expected a .png file")
    _check_out(args.out, args.force)
    world = load_pipe_world(args.pipe)
    demo = _demo(args, world)
    p, u = split(demo[:1], world.weight)
    ik = solve_ik(ArmKinematics(), p, u, HOME_Q[None])
    q = ik.q[0] if bool(ik.success[0]) else HOME_Q
    scene = ArmScene(world.pipe)
    try:
        image = scene.render(q, args.width, args.height, path_points=split(demo, world.weight)[0])
    finally:
        scene.close()
    save_png(image, args.out)
    where = "at the demonstration's first pose" if bool(ik.success[0]) else "at home (IK failed)"
    print(f"{world.name}: arm {where}; demonstration of {len(demo)} poses drawn in green")
    print(f"image: {args.out}")
    return 0


def _cmd_fit(args: argparse.Namespace) -> int:
    from cbnirl.analysis.fitjob import fit_world
    from cbnirl.analysis.report import print_summary, write_report
    from cbnirl.analysis.run import save_run
    from cbnirl.inference.arm_problem import arm_problem_config
    from cbnirl.inference.fit import FitConfig
    from cbnirl.sim.pipe_world import load_pipe_world
    from cbnirl.sim.tool_roadmap import ToolRoadmapConfig

    _check_out(args.out, args.force)
    fit_cfg = FitConfig(
        method=args.method,
        alpha=args.alpha,
        eta=args.eta,
        num_slots=args.truncation,
        chains=args.chains,
        warmup=args.warmup,
        samples=args.samples,
        seed=args.seed,
        tempering=parse_tempering(args.tempering),
    )
    fit_cfg.validate()
    if args.n_states < 100:
        raise ArmUsageError(f"--n-states {args.n_states}: expected at least 100")
    world = load_pipe_world(args.pipe)
    demo = None if args.demo is None else _demo(args, world)
    problem_cfg = arm_problem_config(
        roadmap=ToolRoadmapConfig(n_states=args.n_states, seed=args.seed)
    )
    run = fit_world(world, demo, problem_cfg, fit_cfg, progress=not args.no_progress)
    out = save_run(run, args.out, force=args.force, report=write_report)
    print_summary(run, json.loads((out / "metrics.json").read_text()))
    print(f"run:    {out}")
    print(f"report: {out / 'report.html'}")
    return 0


ARM_COMMANDS = {"show": _cmd_show, "fit": _cmd_fit}


def cmd_arm(args: argparse.Namespace) -> int:
    """Run an ``arm`` sub-command; returns the exit code (errors propagate to the CLI)."""
    if args.arm_cmd == "pipe":
        return _cmd_pipe_make(args)
    return ARM_COMMANDS[args.arm_cmd](args)
