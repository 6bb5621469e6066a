"""``cbnirl arm``: the clamp-passing world (pipes, rendering, fitting on tool poses).

The fit's defaults and the fit itself are :mod:`cbnirl.analysis.jobs.arm_fit`'s, the plan
methods :mod:`cbnirl.analysis.methods`'; both are import-light (the CLI imports this module at
start-up), the heavy modules are imported by the commands that use them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cbnirl.analysis.errors import UsageError
from cbnirl.analysis.jobs.arm_fit import (
    ARM_ALPHA,
    ARM_ETA,
    ARM_METHOD,
    ARM_N_STATES,
    ARM_SPLIT_MERGE,
    ARM_TEMPERING,
    ARM_TRUNCATION,
    arm_fit_config,
    check_n_states,
    fit_arm,
)
from cbnirl.analysis.methods import LEARNED, arm_plan_methods
from cbnirl.sim.registry import world_kind, world_kind_of

PIPE_HELP = world_kind("pipe").help  # cbnirl.sim.registry: the pipes' built-ins

SPLIT_MERGE_HELP = (
    "split-merge moves on the partition per sweep (exact; they move a whole subtask between "
    "partitions at once, where single-site Gibbs crawls), 0 for none"
)
SPLIT_MERGE_REPLICAS_HELP = (
    "with tempering, run the split-merge moves on the N coldest replicas only (default: all; "
    "each replica costs the moves in full, and fewer may mix worse: check the report's R-hat)"
)
TEMPERING_HELP = (
    "parallel tempering: likelihood powers of each chain's replicas, comma-separated, the first 1 "
    f"(exact posterior, replicas x the cost), or 'none' (arm default {ARM_TEMPERING})"
)


KERNEL_HELP = "auto: the fast kernel for a model it is registered for, the generic one otherwise"
VARIANTS_HELP = (
    "a Python file that registers model variants (cbnirl.models.register_variant), imported "
    "before --method is read; repeat for several"
)
METHOD_HELP = "or a variant a --variants file registers"


def add_kernel_and_variants(parser: argparse.ArgumentParser) -> None:
    """``--kernel`` (``FitConfig.kernel``) and ``--variants FILE.py``, for both fit commands."""
    from cbnirl.inference.kernels import KERNEL_CHOICES

    parser.add_argument("--kernel", choices=KERNEL_CHOICES, default="auto", help=KERNEL_HELP)
    parser.add_argument(
        "--variants", type=Path, action="append", metavar="FILE.py", help=VARIANTS_HELP
    )


def load_plugins(args: argparse.Namespace) -> list[dict] | None:
    """Import the ``--variants`` files (before ``--method`` is resolved); their config records.

    Raises
    ------
    UsageError
        A file that is missing, not ``.py``, fails to import or registers no variant.
    """
    if not args.variants:
        return None
    from cbnirl.analysis.jobs.plugins import load_variant_files, variant_file_records

    load_variant_files(args.variants)
    return variant_file_records(args.variants)


def add_split_merge_replicas(parser: argparse.ArgumentParser) -> None:
    """``--split-merge-replicas N`` (``FitConfig.split_merge_replicas``), for both fit commands."""
    parser.add_argument(
        "--split-merge-replicas",
        type=int,
        default=None,
        metavar="N",
        help=SPLIT_MERGE_REPLICAS_HELP,
    )


def add_arm_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``arm pipe make``, ``arm show``, ``arm fit`` and ``arm plan``."""
    from cbnirl.models.variants import REGISTRY

    arm = sub.add_parser("arm", help="the UR5e clamp-passing world: pipes, rendering, fitting")
    asub = arm.add_subparsers(dest="arm_cmd", required=True)
    pipe = asub.add_parser("pipe", help="pipe files")
    psub = pipe.add_subparsers(dest="pipe_cmd", required=True)
    make = psub.add_parser("make", help="write a built-in pipe as a JSON file")
    make.add_argument("name", help="one of " + ", ".join(world_kind("pipe").builtins))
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
        help=f"model variant ({ARM_METHOD}); one of {', '.join(sorted(REGISTRY))}, {METHOD_HELP}",
    )
    fit.add_argument(
        "--eta", type=float, default=ARM_ETA, help=f"partition concentration ({ARM_ETA:g})"
    )
    fit.add_argument("--alpha", type=float, default=ARM_ALPHA, help=f"rationality ({ARM_ALPHA:g})")
    fit.add_argument("--seed", type=int, default=0, help="seed of roadmap and sampler (0)")
    fit.add_argument(
        "--n-states", type=int, default=ARM_N_STATES, help=f"roadmap states ({ARM_N_STATES})"
    )
    fit.add_argument(
        "--truncation",
        type=int,
        default=ARM_TRUNCATION,
        help=f"most partitions, K ({ARM_TRUNCATION})",
    )
    fit.add_argument("--chains", type=int, default=4)
    fit.add_argument("--warmup", type=int, default=500)
    fit.add_argument("--samples", type=int, default=3000)
    fit.add_argument("--tempering", default=ARM_TEMPERING, help=TEMPERING_HELP)
    fit.add_argument(
        "--split-merge", type=int, default=ARM_SPLIT_MERGE, metavar="N", help=SPLIT_MERGE_HELP
    )
    add_split_merge_replicas(fit)
    add_kernel_and_variants(fit)
    fit.add_argument("--out", type=Path, required=True, help="run directory to create")
    fit.add_argument("--force", action="store_true", help="replace an existing run directory")
    fit.add_argument("--no-progress", action="store_true", help="hide progress bars")
    _add_plan_parser(asub)


PLAN_METHODS = arm_plan_methods()  # learned, then the baselines (cbnirl.analysis.methods)


def _add_plan_parser(asub: argparse._SubParsersAction) -> None:
    plan = asub.add_parser(
        "plan",
        help="trajectory optimisation from sampled initial poses (paper Table 1); the last line "
        "of output is a JSON summary",
    )
    plan.add_argument(
        "run_dir",
        type=Path,
        nargs="?",
        help="run directory of `arm fit` (learned: its task; maxent: fit the reward on it)",
    )
    plan.add_argument("--pipe", required=True, help=PIPE_HELP)
    plan.add_argument("--initial-poses", type=int, default=100, help="N poses drawn (100)")
    plan.add_argument("--seed", type=int, default=0, help="seed of the poses (0)")
    plan.add_argument(
        "--method",
        default=LEARNED,
        help=f"{LEARNED} (TO + the run's task: CBN-IRL or BN-IRL), "
        f"{', '.join(PLAN_METHODS[1:-1])} or {PLAN_METHODS[-1]} ({LEARNED})",
    )
    plan.add_argument(
        "--poses", help="comma-separated indices of the N poses to plan (default: all)"
    )
    plan.add_argument(
        "--n-states", type=int, help="roadmap states of replays and Dijkstra (default: the run's)"
    )
    plan.add_argument(
        "--reward",
        type=Path,
        help="maxent: a reward JSON (a maxent results file) instead of fitting on RUN_DIR",
    )
    plan.add_argument(
        "--roadmap-cache",
        type=Path,
        metavar="DIR",
        help="folder of roadmaps shared between plans of the same poses (another method, the "
        "same --seed): read where there, written where not; the plans are the same without it",
    )
    plan.add_argument("--out", type=Path, required=True, help="results JSON to write")
    plan.add_argument("--force", action="store_true", help="overwrite an existing file")
    plan.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _check_out(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise UsageError(f"{path}: exists (use --force to overwrite)")


def _cmd_pipe_make(args: argparse.Namespace) -> int:
    from cbnirl.analysis.store.io import atomic_write_json
    from cbnirl.sim.pipe.tube import builtin_pipe

    _check_out(args.out, args.force)
    pipe = builtin_pipe(args.name)
    atomic_write_json(args.out, pipe.to_dict())
    print(f"{pipe.name}: {len(pipe.centerline)} centre-line points, length {pipe.length:.3f} m")
    print(f"pipe: {args.out}")
    return 0


def _demo(args: argparse.Namespace, world):
    from cbnirl.sim.pipe.demo import expert_tool_demo
    from cbnirl.sim.tool.demo import load_tool_demo

    return expert_tool_demo(world) if args.demo is None else load_tool_demo(args.demo, world)


def _cmd_show(args: argparse.Namespace) -> int:
    from cbnirl.sim.arm.ik import solve_ik
    from cbnirl.sim.arm.kinematics import ArmKinematics
    from cbnirl.sim.arm.scene import HOME_Q, ArmScene, save_png
    from cbnirl.sim.pipe.world import load_pipe_world
    from cbnirl.sim.tool.space import split

    if args.out.suffix.lower() != ".png":
        raise UsageError(f"--out {args.out}: expected a .png file")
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
    from cbnirl.analysis.report.html import print_summary, write_report
    from cbnirl.analysis.store.run import save_run
    from cbnirl.sim.pipe.world import load_pipe_world

    _check_out(args.out, args.force)
    variant_files = load_plugins(args)  # before --method is resolved
    fit_cfg = arm_fit_config(
        args.method, args.eta, args.alpha, args.truncation, args.chains, args.warmup,
        args.samples, args.seed, args.tempering, args.split_merge, args.split_merge_replicas,
        args.kernel,
    )  # fmt: skip
    check_n_states(args.n_states)  # before the pipe and demonstration are read
    world = load_pipe_world(args.pipe)
    demo = None if args.demo is None else _demo(args, world)
    run = fit_arm(
        world, demo, fit_cfg, args.n_states, progress=not args.no_progress,
        variant_files=variant_files,
    )  # fmt: skip
    out = save_run(run, args.out, force=args.force, report=write_report)
    print_summary(run, json.loads((out / "metrics.json").read_text()))
    print(f"run:    {out}")
    print(f"report: {out / 'report.html'}")
    return 0


def _pose_indices(text: str | None, n: int) -> list[int] | None:
    if text is None:
        return None
    try:
        indices = [int(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--poses {text!r}: expected comma-separated integers") from None
    if bad := [i for i in indices if not 0 <= i < n]:
        raise UsageError(f"--poses: {bad} outside the {n} initial poses (0 to {n - 1})")
    return indices


def _check_reward(path: Path) -> None:
    from cbnirl.analysis.jobs.arm_planners import load_reward

    if not path.is_file():
        raise UsageError(f"--reward {path}: no such file")
    try:
        load_reward(path)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:  # JSON errors included
        raise UsageError(f"--reward {path}: not a MaxEnt tool reward ({exc})") from None


def _plan_inputs(args: argparse.Namespace) -> None:
    """Everything about ``arm plan``'s input that can be checked before planning."""
    from cbnirl.analysis.store.run import load_run
    from cbnirl.sim.pipe.world import load_pipe_world

    if args.method not in PLAN_METHODS:
        raise UsageError(f"--method {args.method!r}: expected one of {', '.join(PLAN_METHODS)}")
    if args.initial_poses < 1:
        raise UsageError(f"--initial-poses {args.initial_poses}: expected at least 1")
    if args.n_states is not None:
        check_n_states(args.n_states)
    if args.out.suffix.lower() != ".json":
        raise UsageError(f"--out {args.out}: expected a .json file")
    _check_out(args.out, args.force)
    _pose_indices(args.poses, args.initial_poses)
    load_pipe_world(args.pipe)  # names the pipe file and field if it is bad
    cache = args.roadmap_cache
    if cache is not None and cache.exists() and not cache.is_dir():
        raise UsageError(f"--roadmap-cache {cache}: not a folder")
    if args.method == LEARNED and args.run_dir is None:
        raise UsageError("--method learned: give the RUN_DIR of `cbnirl arm fit`")
    if args.method == "maxent" and args.run_dir is None and args.reward is None:
        raise UsageError("--method maxent: give a RUN_DIR to fit the reward on, or --reward")
    if args.reward is not None:
        if args.method != "maxent":
            raise UsageError(f"--reward {args.reward}: only for --method maxent")
        _check_reward(args.reward)
    if args.run_dir is not None:
        run, _ = load_run(args.run_dir)
        if run.world.kind != "pipe":  # the arm plans along a pipe (cbnirl.sim.pipe)
            kind = world_kind_of(run.world).name
            kind = "2D" if kind == "plane" else kind
            raise UsageError(
                f"{args.run_dir}: fitted on a {kind} world, not an arm run (`cbnirl arm fit`)"
            )


def _cmd_plan(args: argparse.Namespace) -> int:
    from cbnirl.analysis.jobs.arm_plan import plan_initial_poses
    from cbnirl.analysis.store.io import atomic_write_json
    from cbnirl.analysis.store.provenance import provenance

    _plan_inputs(args)
    config = {
        "run_dir": None if args.run_dir is None else str(args.run_dir),
        "pipe": args.pipe,
        "n_poses": args.initial_poses,
        "seed": args.seed,
        "method": args.method,
        "pose_indices": _pose_indices(args.poses, args.initial_poses),
        "n_states": args.n_states,
        "reward_file": None if args.reward is None else str(args.reward),
    }
    cache = None if args.roadmap_cache is None else str(args.roadmap_cache)
    result = plan_initial_poses(**config, progress=not args.no_progress, roadmap_cache=cache)
    atomic_write_json(
        args.out, {**result, "config": config, "provenance": provenance(config, args.seed)}
    )
    s = result["summary"]
    for kind, count in s["failures"].items():
        print(f"  {count} x {kind}")
    print(
        f"{result['label']} on {result['pipe']}: {s['successes']}/{s['n']} initial poses, "
        f"median {s['median_seconds']:.2f} s a pose"
    )
    print(f"results: {args.out}")
    line = {"method": args.method, "label": result["label"], "pipe": result["pipe"]}
    keep = ("successes", "widened", "n", "errors", "median_seconds", "median_leg_sqp_seconds")
    print(json.dumps({**line, **{k: s[k] for k in keep}, "out": str(args.out)}))
    return 0


ARM_COMMANDS = {"show": _cmd_show, "fit": _cmd_fit, "plan": _cmd_plan}


def cmd_arm(args: argparse.Namespace) -> int:
    """Run an ``arm`` sub-command; returns the exit code (errors propagate to the CLI)."""
    if args.arm_cmd == "pipe":
        return _cmd_pipe_make(args)
    return ARM_COMMANDS[args.arm_cmd](args)
