"""``cbnirl predict``: replay a fitted run's task in a new world."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cbnirl.analysis.errors import UsageError
from cbnirl.sim.registry import load_world, world_kind, world_kind_of

WORLD_HELP = world_kind("plane").help  # cbnirl.sim.registry: the 2D worlds' built-ins
# The option naming the new world, and what the message calls the world, per kind of world
# (cbnirl.sim.registry) whose runs `cbnirl predict` replays.
WORLD_OPTIONS = {"plane": ("--world", "2D"), "pipe": ("--pipe", "pipe")}


def add_predict_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``predict`` on the ``cbnirl`` sub-command parser."""
    p = sub.add_parser(
        "predict",
        help="replay a run's subgoals and constraints in a new world; the last line of output "
        "is a JSON object of metrics",
    )
    p.add_argument("run_dir", type=Path, help="run directory written by `cbnirl fit`")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--world", help=WORLD_HELP + " (runs fitted on a 2D world)")
    where.add_argument(
        "--pipe", help=world_kind("pipe").help + " (runs fitted by `cbnirl arm fit`)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the new world's roadmap (0)")
    p.add_argument("--n-states", type=int, help="roadmap states (default: the run's)")
    p.add_argument("--max-steps", type=int, default=2000, help="step limit (2000)")
    p.add_argument(
        "--out", type=Path, required=True, help="trajectory CSV to write (x,y or x,y,z,ux,uy,uz)"
    )
    p.add_argument("--plot", type=Path, help="also draw the prediction to this PNG")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-progress", action="store_true", help="hide progress bars")


def cmd_predict(args: argparse.Namespace) -> int:
    """Run ``cbnirl predict``; returns the exit code (errors propagate to the CLI)."""
    from cbnirl.analysis.jobs.predict import predict_config, predict_run, write_prediction
    from cbnirl.analysis.store.run import load_run

    outputs = [args.out, args.out.with_suffix(".json")] + ([args.plot] if args.plot else [])
    if args.out.suffix.lower() != ".csv":
        raise UsageError(f"--out {args.out}: expected a .csv file")
    for path in outputs:
        if path.exists() and not args.force:
            raise UsageError(f"{path}: exists (use --force to overwrite)")
    run, _ = load_run(args.run_dir)
    kind = world_kind_of(run.world).name
    if kind not in WORLD_OPTIONS:
        replays = " or ".join(f"a {noun} world ({flag})" for flag, noun in WORLD_OPTIONS.values())
        raise UsageError(
            f"{args.run_dir}: fitted on a {kind} world; `cbnirl predict` replays runs fitted on "
            f"{replays}"
        )
    flag, noun = WORLD_OPTIONS[kind]
    if (args.pipe is not None) != (flag == "--pipe"):
        raise UsageError(f"{args.run_dir}: fitted on a {noun} world; give {flag}")
    if kind == "pipe":
        return _predict_pipe(args, run)
    world = load_world(args.world, "plane")
    extra = {} if args.n_states is None else {"roadmap_n_states": args.n_states}
    cfg = predict_config(run, seed=args.seed, max_steps=args.max_steps, **extra)
    pred, metrics = predict_run(run, world, cfg, progress=not args.no_progress)
    csv_path, record = write_prediction(args.out, args.run_dir, world, pred, metrics, cfg)
    if args.plot:
        _plot(args.plot, world, pred, metrics)
    _print_human(world, pred, metrics, csv_path, record)
    print(json.dumps(metrics))
    return 0


def _predict_pipe(args: argparse.Namespace, run) -> int:
    from cbnirl.analysis.jobs.arm_predict import (
        pipe_predict_config,
        predict_pipe_run,
        write_pipe_prediction,
    )

    world = load_world(args.pipe, "pipe")
    extra = {} if args.n_states is None else {"roadmap_n_states": args.n_states}
    cfg = pipe_predict_config(run, seed=args.seed, max_steps=args.max_steps, **extra)
    task, pred, metrics = predict_pipe_run(run, world, cfg, progress=not args.no_progress)
    csv_path, record = write_pipe_prediction(args.out, args.run_dir, world, pred, metrics, cfg)
    if args.plot:
        _plot_pipe(args.plot, world, pred, metrics)
    _print_legs(pred)
    print(
        f"{world.name}: {metrics['steps']} steps, far end "
        f"{'reached' if metrics['reached_far_end'] else 'NOT reached'}, "
        f"{metrics['collisions']} collisions, {metrics['constraint_violations']} constraint "
        f"violations, {'threaded' if metrics['threaded'] else 'NOT threaded'} on the pipe: "
        f"{'success' if metrics['success'] else 'failure'}"
    )
    print(f"trajectory: {csv_path}")
    print(f"record:     {record}")
    print(json.dumps(metrics))
    return 0


def _plot_pipe(path: Path, world, pred, metrics) -> None:
    from cbnirl.analysis.report.arm_plots import pipe_prediction_figure
    from cbnirl.analysis.store.io import atomic_savefig

    subgoals = pred.roadmap.states[[leg.subgoal for leg in pred.legs]]
    title = f"{world.name}: {metrics['steps']} steps, success {metrics['success']}"
    fig = pipe_prediction_figure(world, pred.positions, subgoals, title)
    atomic_savefig(path, fig, dpi=110)


def _plot(path: Path, world, pred, metrics) -> None:
    import matplotlib.pyplot as plt

    from cbnirl.analysis.report.world_plots import prediction_figure
    from cbnirl.analysis.store.io import atomic_savefig
    from cbnirl.sim.plane.demos import reference_path

    subgoals = pred.roadmap.states[[leg.subgoal for leg in pred.legs]]
    dtw = metrics["dtw"]
    title = f"{world.name}: {metrics['steps']} steps" + (f", DTW {dtw:.1f}" if dtw else "")
    fig = prediction_figure(world, pred.positions, subgoals, reference_path(world), title)
    atomic_savefig(path, fig, dpi=110)
    plt.close(fig)


def _print_legs(pred) -> None:
    for i, leg in enumerate(pred.legs):
        band = "none" if not leg.constrained else f"zeta x {leg.band_scale}"
        if leg.constrained and leg.band_scale is None:
            band = "DROPPED (no reachable state in the band, even widened 4x)"
        print(
            f"leg {i + 1}: subgoal state {leg.subgoal}, {leg.steps} steps, constraint {band}, "
            f"planned at {leg.plan_scale}, {'reached' if leg.reached else 'NOT reached'}"
        )


def _print_human(world, pred, metrics, csv_path, record) -> None:
    _print_legs(pred)
    dtw = metrics["dtw"]
    print(
        f"{world.name}: {metrics['steps']} steps, goal "
        f"{'reached' if metrics['reached_goal'] else 'NOT reached'}, "
        f"{metrics['collisions']} collisions"
        + (
            ""
            if dtw is None
            else f", DTW {dtw:.1f} total ({metrics['dtw_per_point']:.3f} per point)"
        )
    )
    print(f"trajectory: {csv_path}")
    print(f"record:     {record}")
