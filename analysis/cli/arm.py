"""``cbnirl arm``: the clamp-passing world (pipes, rendering, fitting on tool poses)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI imports this module at start-up: the heavy ones only when used
    import numpy as np

    from cbnirl.analysis.store.run import Run
    from cbnirl.inference.sampler.fit import FitConfig
    from cbnirl.sim.pipe.world import PipeWorld

PIPE_HELP = "built-in pipe (straight, bend90, bend180, multibend) or a pipe JSON file"
ARM_METHOD = "cbnirl-subsets"
# Parallel tempering by default on the arm: without it, chains stay in the partition structure
# they start in (R-hat 3 on the number of subgoals, straight pipe); with it they agree.
ARM_TEMPERING = "1,0.5,0.25,0.1"
# Rationality of the Boltzmann policy on the arm. Q* = gamma**(h - 1) at h hops from a subgoal,
# so the log-likelihood margin of one hop is alpha (1 - gamma) gamma**(h - 1): with gamma 0.95
# and the straight pipe's demonstration 40 hops long, alpha 100 gives 0.7-1.5 nats over most
# of it, too little to tell which subgoal an action heads for, and partitions then take
# observations from all over the demonstration (at eta 10: 0/100 on multibend). Alpha 1000
# gives 7-15 nats (measured on 12 poses per pipe: eta 10 multibend 12/12).
ARM_ALPHA = 1000.0
# Split-merge moves per sweep on the arm (cbnirl.inference.sampler.split_merge). Without them the
# eta 1e-3 fit's chains stay in the partitions they start in (R-hat of the subgoal count 2.40,
# bulk ESS 5, Table 1's fit: 4 chains x 3000, tempering); with one move per sweep R-hat 1.0007,
# ESS 4007, the same mode of 4 subgoals, at 137 s of sampling against 58 s.
ARM_SPLIT_MERGE = 1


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
    fit.add_argument("--alpha", type=float, default=ARM_ALPHA, help=f"rationality ({ARM_ALPHA:g})")
    fit.add_argument("--seed", type=int, default=0, help="seed of roadmap and sampler (0)")
    fit.add_argument("--n-states", type=int, default=5000, help="roadmap states (5000)")
    fit.add_argument("--truncation", type=int, default=10, help="most partitions, K (10)")
    fit.add_argument("--chains", type=int, default=4)
    fit.add_argument("--warmup", type=int, default=500)
    fit.add_argument("--samples", type=int, default=3000)
    fit.add_argument("--tempering", default=ARM_TEMPERING, help=TEMPERING_HELP)
    fit.add_argument(
        "--split-merge", type=int, default=ARM_SPLIT_MERGE, metavar="N", help=SPLIT_MERGE_HELP
    )
    add_split_merge_replicas(fit)
    fit.add_argument("--out", type=Path, required=True, help="run directory to create")
    fit.add_argument("--force", action="store_true", help="replace an existing run directory")
    fit.add_argument("--no-progress", action="store_true", help="hide progress bars")
    _add_plan_parser(asub)


PLAN_METHODS = ("learned", "human", "maxent", "dijkstra")  # arm_plan_job.METHODS, kept light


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
        default="learned",
        help="learned (TO + the run's task: CBN-IRL or BN-IRL), human, maxent or dijkstra "
        "(learned)",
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
        raise ArmUsageError(f"{path}: exists (use --force to overwrite)")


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
    from cbnirl.sim.pipe.demo import expert_tool_demo, load_tool_demo

    return expert_tool_demo(world) if args.demo is None else load_tool_demo(args.demo, world)


def _cmd_show(args: argparse.Namespace) -> int:
    from cbnirl.sim.arm.ik import solve_ik
    from cbnirl.sim.arm.kinematics import ArmKinematics
    from cbnirl.sim.arm.scene import HOME_Q, ArmScene, save_png
    from cbnirl.sim.pipe.world import load_pipe_world
    from cbnirl.sim.tool.space import split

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


def arm_fit_config(
    method: str = ARM_METHOD,
    eta: float = 0.001,
    alpha: float = ARM_ALPHA,
    truncation: int = 10,
    chains: int = 4,
    warmup: int = 500,
    samples: int = 3000,
    seed: int = 0,
    tempering: str = ARM_TEMPERING,
    split_merge: int = ARM_SPLIT_MERGE,
    split_merge_replicas: int | None = None,
) -> FitConfig:
    """The :class:`~cbnirl.inference.sampler.fit.FitConfig` of ``arm fit`` (the arm's defaults,
    tempering
    included), validated.

    Parameters
    ----------
    method, eta, alpha, truncation, chains, warmup, samples, seed
        As the ``arm fit`` options of the same names.
    tempering : str
        ``"1,0.5,0.25,0.1"`` or ``"none"`` (see :func:`parse_tempering`).
    split_merge : int
        Split-merge moves per sweep (``FitConfig.split_merge``).
    split_merge_replicas : int, optional
        How many of the coldest replicas get them (``FitConfig.split_merge_replicas``; all).

    Raises
    ------
    ArmUsageError
        If ``tempering`` is not a list of numbers.
    ModelInputError
        If a field is out of range (``FitConfig.validate``).
    """
    from cbnirl.inference.sampler.fit import FitConfig

    fit_cfg = FitConfig(
        method=method,
        alpha=alpha,
        eta=eta,
        num_slots=truncation,
        chains=chains,
        warmup=warmup,
        samples=samples,
        seed=seed,
        tempering=parse_tempering(tempering),
        split_merge=split_merge,
        split_merge_replicas=split_merge_replicas,
    )
    fit_cfg.validate()
    return fit_cfg


def check_n_states(n_states: int) -> None:
    """Raise :class:`ArmUsageError` for a roadmap too small to fit on."""
    if n_states < 100:
        raise ArmUsageError(f"--n-states {n_states}: expected at least 100")


def fit_arm(
    world: PipeWorld,
    demo: np.ndarray | None,
    fit_cfg: FitConfig,
    n_states: int = 5000,
    progress: bool = True,
) -> Run:
    """Fit on a pipe world as ``arm fit`` does: a tool-pose roadmap of ``n_states`` seeded by the
    fit's seed, the demonstration (None: the expert's) projected on it, then the sampler.

    Returns
    -------
    Run
        The fitted run (not yet saved; see :func:`cbnirl.analysis.store.run.save_run`).

    Raises
    ------
    ArmUsageError
        If ``n_states`` is below 100.
    """
    from cbnirl.analysis.jobs.fit import fit_world
    from cbnirl.inference.tool_problem import arm_problem_config
    from cbnirl.sim.tool.roadmap import ToolRoadmapConfig

    check_n_states(n_states)
    problem_cfg = arm_problem_config(
        roadmap=ToolRoadmapConfig(n_states=n_states, seed=fit_cfg.seed)
    )
    return fit_world(world, demo, problem_cfg, fit_cfg, progress=progress)


def _cmd_fit(args: argparse.Namespace) -> int:
    from cbnirl.analysis.report.html import print_summary, write_report
    from cbnirl.analysis.store.run import save_run
    from cbnirl.sim.pipe.world import load_pipe_world

    _check_out(args.out, args.force)
    fit_cfg = arm_fit_config(
        args.method, args.eta, args.alpha, args.truncation, args.chains, args.warmup,
        args.samples, args.seed, args.tempering, args.split_merge, args.split_merge_replicas,
    )  # fmt: skip
    check_n_states(args.n_states)  # before the pipe and demonstration are read
    world = load_pipe_world(args.pipe)
    demo = None if args.demo is None else _demo(args, world)
    run = fit_arm(world, demo, fit_cfg, args.n_states, progress=not args.no_progress)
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
        raise ArmUsageError(f"--poses {text!r}: expected comma-separated integers") from None
    if bad := [i for i in indices if not 0 <= i < n]:
        raise ArmUsageError(f"--poses: {bad} outside the {n} initial poses (0 to {n - 1})")
    return indices


def _check_reward(path: Path) -> None:
    from cbnirl.analysis.jobs.arm_plan import load_reward

    if not path.is_file():
        raise ArmUsageError(f"--reward {path}: no such file")
    try:
        load_reward(path)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:  # JSON errors included
        raise ArmUsageError(f"--reward {path}: not a MaxEnt tool reward ({exc})") from None


def _plan_inputs(args: argparse.Namespace) -> None:
    """Everything about ``arm plan``'s input that can be checked before planning."""
    from cbnirl.analysis.store.run import load_run
    from cbnirl.sim.pipe.world import load_pipe_world

    if args.method not in PLAN_METHODS:
        raise ArmUsageError(f"--method {args.method!r}: expected one of {', '.join(PLAN_METHODS)}")
    if args.initial_poses < 1:
        raise ArmUsageError(f"--initial-poses {args.initial_poses}: expected at least 1")
    if args.n_states is not None:
        check_n_states(args.n_states)
    if args.out.suffix.lower() != ".json":
        raise ArmUsageError(f"--out {args.out}: expected a .json file")
    _check_out(args.out, args.force)
    _pose_indices(args.poses, args.initial_poses)
    load_pipe_world(args.pipe)  # names the pipe file and field if it is bad
    cache = args.roadmap_cache
    if cache is not None and cache.exists() and not cache.is_dir():
        raise ArmUsageError(f"--roadmap-cache {cache}: not a folder")
    if args.method == "learned" and args.run_dir is None:
        raise ArmUsageError("--method learned: give the RUN_DIR of `cbnirl arm fit`")
    if args.method == "maxent" and args.run_dir is None and args.reward is None:
        raise ArmUsageError("--method maxent: give a RUN_DIR to fit the reward on, or --reward")
    if args.reward is not None:
        if args.method != "maxent":
            raise ArmUsageError(f"--reward {args.reward}: only for --method maxent")
        _check_reward(args.reward)
    if args.run_dir is not None:
        run, _ = load_run(args.run_dir)
        if run.world.kind != "pipe":
            raise ArmUsageError(
                f"{args.run_dir}: fitted on a 2D world, not an arm run (`cbnirl arm fit`)"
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
