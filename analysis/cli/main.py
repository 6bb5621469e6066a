"""The ``cbnirl`` command line.

Exit codes: 0 success, 2 bad input (a message naming the file, field or value; nothing written).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from cbnirl.analysis.cli.arm import (
    METHOD_HELP,
    SPLIT_MERGE_HELP,
    add_arm_parser,
    add_kernel_and_variants,
    add_split_merge_replicas,
    cmd_arm,
    load_plugins,
)
from cbnirl.analysis.cli.predict import add_predict_parser, cmd_predict
from cbnirl.analysis.errors import RunError, SweepError, UsageError
from cbnirl.analysis.jobs.arm_fit import parse_tempering
from cbnirl.models.errors import ModelInputError
from cbnirl.sim.errors import InputError
from cbnirl.sim.registry import load_world, world_kind

EXIT_OK, EXIT_INPUT = 0, 2


def _world_parser(sub: argparse._SubParsersAction) -> None:
    world = sub.add_parser("world", help="make or draw 2D worlds")
    wsub = world.add_subparsers(dest="world_cmd", required=True)
    make = wsub.add_parser("make", help="write a built-in world as a JSON file")
    make.add_argument("name", choices=world_kind("plane").builtins)
    make.add_argument("--h", type=float, default=1.5, help="sinusoid amplitude, in [0.5, 3]")
    make.add_argument("--w", type=float, default=1.5, help="sinusoid frequency, in [0.5, 3]")
    make.add_argument("--theta0", type=float, default=0.0, help="sinusoid phase, in [-pi, pi]")
    make.add_argument("--out", required=True, type=Path, help="JSON file to write")
    make.add_argument("--force", action="store_true", help="overwrite an existing file")
    show = wsub.add_parser("show", help="draw a world with its roadmap, demo and projection")
    _problem_args(show)
    show.add_argument("--out", type=Path, help="PNG to write (default: runs/<world>.png)")


WORLD_HELP = world_kind("plane").help  # cbnirl.sim.registry: the 2D worlds' built-ins


def _problem_args(p: argparse.ArgumentParser, world_flag: bool = False) -> None:
    """WORLD, demonstration and roadmap options (``world show`` and ``precompute``, ``fit``)."""
    if world_flag:
        p.add_argument("--world", required=True, help=WORLD_HELP)
    else:
        p.add_argument("world", help=WORLD_HELP)
    p.add_argument("--demo", type=Path, help="demonstration CSV (x,y) or NPY (T x 2)")
    p.add_argument("--seed", type=int, default=0, help="seed of roadmap and sampler (default 0)")
    p.add_argument("--n-states", type=int, default=5000, help="roadmap states (default 5000)")
    p.add_argument("--k", type=int, default=12, help="actions per state (default 12)")
    p.add_argument("--d-max", type=float, default=2.0, help="longest roadmap edge (default 2)")
    p.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _mdp_args(p: argparse.ArgumentParser) -> None:
    """MDP and constraint options (``precompute`` and ``fit``)."""
    p.add_argument("--gamma", type=float, default=0.95, help="discount (default 0.95)")
    p.add_argument(
        "--p-success", type=float, default=1.0, help="intended-move probability (default 1)"
    )
    p.add_argument("--zeta", default="auto", help="constraint tolerance or 'auto' (default)")
    p.add_argument("--grid-size", type=int, default=10, help="M, constraint means (default 10)")


def _precompute_parser(sub: argparse._SubParsersAction) -> None:
    pre = sub.add_parser(
        "precompute", help="roadmap, projected demo and every Q* table, with a summary and a PNG"
    )
    _problem_args(pre)
    _mdp_args(pre)
    pre.add_argument("--solver", choices=["auto", "bfs", "vi"], default="auto")
    pre.add_argument("--out", type=Path, default=Path("runs/precompute"), help="output folder")
    pre.add_argument("--force", action="store_true", help="replace an existing output folder")
    pre.add_argument("--save-tables", action="store_true", help="also write qtables/problem .npz")


def _fit_parser(sub: argparse._SubParsersAction) -> None:
    from cbnirl.models.variants import REGISTRY

    fit = sub.add_parser("fit", help="fit CBN-IRL (or a variant) and write a run directory")
    _problem_args(fit, world_flag=True)
    _mdp_args(fit)
    fit.add_argument(
        "--method",
        default="cbnirl",
        help=f"model variant: {', '.join(sorted(REGISTRY))}, {METHOD_HELP}",
    )
    fit.add_argument("--eta", type=float, default=0.1, help="partition concentration (0.1)")
    fit.add_argument("--alpha", type=float, default=100.0, help="rationality (100)")
    fit.add_argument("--rho", type=float, default=0.5, help="prior P(constraint switch on)")
    fit.add_argument("--truncation", type=int, default=10, help="most partitions, K (10)")
    fit.add_argument("--chains", type=int, default=4)
    fit.add_argument("--warmup", type=int, default=500)
    fit.add_argument("--samples", type=int, default=3000)
    fit.add_argument("--chain-method", choices=["vectorized", "sequential"], default="vectorized")
    fit.add_argument(
        "--anneal",
        type=float,
        metavar="T",
        help="MAP search: cool the conditionals to temperature T during warm-up (draws are then "
        "not posterior samples)",
    )
    fit.add_argument(
        "--tempering",
        default="none",
        help="parallel tempering: likelihood powers of each chain's replicas, e.g. 1,0.5,0.25,0.1 "
        "(exact; replicas x the cost), or 'none' (default)",
    )
    fit.add_argument("--split-merge", type=int, default=0, metavar="N", help=SPLIT_MERGE_HELP)
    add_split_merge_replicas(fit)
    add_kernel_and_variants(fit)
    fit.add_argument("--out", type=Path, required=True, help="run directory to create")
    fit.add_argument("--force", action="store_true", help="replace an existing run directory")
    rep = sub.add_parser("report", help="rebuild report.html of a saved run")
    rep.add_argument("run_dir", type=Path)


def version() -> str:
    """The installed ``cbnirl`` distribution's version, as ``cbnirl --version`` prints it."""
    from importlib import metadata

    return metadata.version("cbnirl")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``cbnirl``."""
    parser = argparse.ArgumentParser(
        prog="cbnirl",
        description="CBN-IRL: subgoals and local constraints from a single demonstration.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="cmd", required=True)
    _world_parser(sub)
    _precompute_parser(sub)
    _fit_parser(sub)
    add_predict_parser(sub)
    add_arm_parser(sub)
    return parser


def _config(args: argparse.Namespace):
    from cbnirl.inference.problem import ProblemConfig
    from cbnirl.sim.plane.roadmap import RoadmapConfig

    roadmap = RoadmapConfig(n_states=args.n_states, k=args.k, d_max=args.d_max, seed=args.seed)
    extra = {}
    if hasattr(args, "zeta"):
        zeta = args.zeta if args.zeta == "auto" else _float(args.zeta, "--zeta")
        extra = dict(
            gamma=args.gamma, p_success=args.p_success, zeta=zeta, grid_size=args.grid_size
        )
    return ProblemConfig(roadmap=roadmap, **extra)


def _float(text: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"{name}: expected a number or 'auto', got {text!r}") from None


def _load(args: argparse.Namespace):
    from cbnirl.sim.plane.demos import load_demo

    world = load_world(args.world, "plane")
    demo = None if args.demo is None else load_demo(args.demo, dim=2, world=world)
    return world, demo


def _cmd_world_make(args: argparse.Namespace) -> int:
    from cbnirl.analysis.store.io import atomic_write_json
    from cbnirl.sim.plane.builtins import semicircle, sinusoid

    if args.out.exists() and not args.force:
        raise UsageError(f"{args.out}: exists (use --force to overwrite)")
    world = semicircle() if args.name == "semicircle" else sinusoid(args.h, args.w, args.theta0)
    atomic_write_json(args.out, world.to_dict())
    print(f"wrote {args.name} world to {args.out}")
    return EXIT_OK


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "world"


def _cmd_world_show(args: argparse.Namespace) -> int:
    import matplotlib.pyplot as plt

    from cbnirl.analysis.report.world_plots import world_figure
    from cbnirl.analysis.store.io import atomic_savefig
    from cbnirl.inference.problem import prepare

    world, demo = _load(args)
    prep = prepare(world, demo, _config(args), progress=not args.no_progress)
    out = args.out or Path("runs") / f"{_slug(world.name)}.png"
    fig = world_figure(world, prep.roadmap, prep.demo)
    atomic_savefig(out, fig, dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return EXIT_OK


def _print_summary(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    rm, demo, cons, q = (summary[k] for k in ("roadmap", "demonstration", "constraints", "qstar"))
    table = Table(title=f"precomputation: {summary['world']['name']}", show_header=False)
    rows = [
        (
            "roadmap",
            f"{rm['states']} states x {rm['actions']} actions, "
            f"{rm['boundary_states']} boundary states, {rm['seconds']:.2f} s",
        ),
        (
            "demonstration",
            f"{demo['points']} points -> {demo['observations']} observations, "
            f"max deviation {demo['max_deviation']:.2f}, {demo['seconds']:.2f} s",
        ),
        ("constraint features", ", ".join(cons["candidates"]) or "none selected"),
        ("zeta", ", ".join(f"{z:.3g}" for z in cons["zeta"]) or "-"),
        ("bands linked", f"{sum(cons['bands_linked'])}/{len(cons['bands_linked'])}"),
        ("Q* solves", f"{q['solves']} = {q['constraints']} constraints x {q['subgoals']} subgoals"),
        ("Q* time", f"{q['seconds']:.2f} s ({q['solves_per_second']:.0f} solves/s, {q['solver']})"),
    ]
    for key, value in rows:
        table.add_row(key, value)
    Console().print(table)


def _cmd_precompute(args: argparse.Namespace) -> int:
    from cbnirl.analysis.jobs.precompute import run_precompute, write_precompute

    if args.out.exists() and not args.force:
        raise UsageError(f"{args.out}: exists (use --force to replace it)")
    world, demo = _load(args)
    result = run_precompute(world, demo, _config(args), args.solver, not args.no_progress)
    out = write_precompute(result, args.out, force=args.force, tables=args.save_tables)
    _print_summary(result.summary)
    print(f"summary: {out / 'summary.json'}")
    print(f"figure:  {out / 'overview.png'}")
    return EXIT_OK


def _fit_config(args: argparse.Namespace):
    from cbnirl.inference.sampler.fit import FitConfig

    return FitConfig(
        method=args.method,
        alpha=args.alpha,
        eta=args.eta,
        rho=args.rho,
        num_slots=args.truncation,
        chains=args.chains,
        warmup=args.warmup,
        samples=args.samples,
        seed=args.seed,
        chain_method=args.chain_method,
        anneal_final_temperature=args.anneal,
        tempering=parse_tempering(args.tempering),
        split_merge=args.split_merge,
        split_merge_replicas=args.split_merge_replicas,
        kernel=args.kernel,
    )


def _cmd_fit(args: argparse.Namespace) -> int:
    from cbnirl.analysis.jobs.fit import fit_world
    from cbnirl.analysis.report.html import print_summary, write_report
    from cbnirl.analysis.store.run import save_run

    if args.out.exists() and not args.force:
        raise UsageError(f"{args.out}: exists (use --force to replace it)")
    variant_files = load_plugins(args)  # before --method is resolved
    fit_cfg = _fit_config(args)
    fit_cfg.validate()
    world, demo = _load(args)
    run = fit_world(
        world, demo, _config(args), fit_cfg, progress=not args.no_progress,
        variant_files=variant_files,
    )  # fmt: skip
    out = save_run(run, args.out, force=args.force, report=write_report)
    print_summary(run, json.loads((out / "metrics.json").read_text()))
    print(f"run:    {out}")
    print(f"report: {out / 'report.html'}")
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    import shutil
    import tempfile

    from cbnirl.analysis.report.html import print_summary, write_report
    from cbnirl.analysis.store.run import load_run, metrics_dict

    run, tree = load_run(args.run_dir)
    with tempfile.TemporaryDirectory(dir=args.run_dir) as tmp:
        write_report(run, tree, Path(tmp))
        for item in Path(tmp).iterdir():
            shutil.move(str(item), args.run_dir / item.name)  # same folder: atomic renames
    print_summary(run, metrics_dict(run, tree))
    print(f"report: {args.run_dir / 'report.html'}")
    return EXIT_OK


COMMANDS = {
    ("world", "make"): _cmd_world_make,
    ("world", "show"): _cmd_world_show,
    ("precompute", None): _cmd_precompute,
    ("fit", None): _cmd_fit,
    ("report", None): _cmd_report,
    ("predict", None): cmd_predict,
}


def _command(args: argparse.Namespace):
    if args.cmd == "arm":
        return cmd_arm
    return COMMANDS[(args.cmd, getattr(args, "world_cmd", None))]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``cbnirl``; returns the exit code."""
    args = build_parser().parse_args(argv)
    command = _command(args)
    try:
        return command(args)
    except (
        InputError,
        ModelInputError,
        UsageError,
        RunError,
        SweepError,
    ) as exc:
        print(f"cbnirl: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except FileExistsError as exc:
        print(f"cbnirl: error: {exc}: exists (use --force)", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
