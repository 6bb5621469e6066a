"""Blocked Gibbs sampling on the default semicircle problem: the fast kernel, the generic kernel
and the original kernel, in one run.

Default problem: the built-in semicircle, 5000-state roadmap (seed 0), N = 86 observations,
G = 87 candidate subgoals, C = 11 constraint rows, truncation K = 10. Kernels (``--kernels``):
``cbnirl``, the fast kernel (``cbnirl.inference.sampler.kernel.BlockedGibbs``); ``generic``, the
generic kernel reading every conditional from the model
(``cbnirl.inference.generic.kernel.GenericGibbs``); each with one split-merge move per sweep
(``cbnirl+sm``, ``generic+sm``). Measures, in one run:

(a) sampling speed after compilation: sweeps per second per chain for 1 chain and for 4 chains,
    vectorized and sequential, through the loop NumPyro's ``MCMC`` compiles (``kernel.sample``
    in a ``fori_loop`` storing every sweep's latent sites, ``log_joint`` and ``n_occupied``),
    compiled once, median of ``--repeats`` runs;
(b) the whole default fit as a user pays it, in a fresh process each time, for the reference and
    for each of ``cbnirl`` and ``generic`` among ``--kernels``: imports, building the problem,
    Q* precomputation and ``fit(FitConfig(kernel=...))`` (4 vectorized chains x (500 warm-up +
    3000) sweeps, compilation included; ``--fit-chains``, ``--fit-warmup`` and ``--fit-samples``
    change them), with its parts, then a second fit in the same process; and the command line,
    ``cbnirl fit --world semicircle --kernel fast|generic --out DIR --force``, timed from
    interpreter start to exit;
(c) the reference: the original kernel (``benchmarks/reference_gibbs.py``), measured the same way;
(d) the same posterior: the total variation distance between the generic and the fast kernel's
    P(n_subgoals) on the default fit of (b) (seed ``--seed``), or of fits in this process when
    (b) does not run.

It checks the generic kernel against the targets: at least 300 sweeps/s per chain with 4
vectorized chains, the whole ``cbnirl fit --kernel generic`` within 60 s, and a total variation
of at most 0.05 (4 x 3000 draws, seed 0); a check at other sizes is marked so.

"Per chain" is sweeps each chain advances per second of wall time: vectorized chains advance
together, sequential ones one after the other (so 4 sequential chains advance at a quarter of
the rate of their combined throughput). Prints a table and writes JSON.

    .venv/bin/python benchmarks/bench_gibbs.py [--repeats 3] [--sweeps 2000] [--fit-repeats 3]

A smoke run shrinks every size, e.g. ``--repeats 1 --sweeps 5 --settings 1-vectorized
--kernels cbnirl generic --fit-repeats 1 --n-states 800 --fit-chains 1 --fit-warmup 5
--fit-samples 10 --out /tmp/bench_gibbs.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

T_START = time.perf_counter()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_gibbs import ReferenceBlockedGibbs  # noqa: E402

from cbnirl.analysis.store.io import atomic_write_json  # noqa: E402
from cbnirl.analysis.store.provenance import provenance  # noqa: E402
from cbnirl.inference.generic.kernel import GenericGibbs  # noqa: E402
from cbnirl.inference.kernels import register_fast_kernel  # noqa: E402
from cbnirl.inference.problem import ProblemConfig, prepare  # noqa: E402
from cbnirl.inference.sampler.fit import FitConfig, fit, model_inputs  # noqa: E402
from cbnirl.inference.sampler.kernel import BlockedGibbs  # noqa: E402
from cbnirl.models.model import cbnirl_model  # noqa: E402
from cbnirl.models.qtables import precompute_qtables  # noqa: E402
from cbnirl.sim.plane.builtins import semicircle  # noqa: E402
from cbnirl.sim.plane.roadmap import RoadmapConfig  # noqa: E402

KERNELS = {
    "cbnirl": BlockedGibbs,
    "reference": ReferenceBlockedGibbs,
    # one split-merge move per sweep (cbnirl.inference.sampler.split_merge): what it adds to a sweep
    "cbnirl+sm": partial(BlockedGibbs, split_merge=1),
    "generic": GenericGibbs,
    "generic+sm": partial(GenericGibbs, split_merge=1),
}
MEASURED = ("cbnirl", "cbnirl+sm", "generic", "generic+sm")  # against the reference
# the kernels of (b): bench name -> FitConfig.kernel (the reference is swapped in for "fast")
FIT_KERNELS = {"reference": "fast", "cbnirl": "fast", "generic": "generic"}
SETTINGS = ((1, "vectorized"), (4, "vectorized"), (4, "sequential"))
SETTING_NAMES = {f"{chains}-{method}": (chains, method) for chains, method in SETTINGS}
DEFAULT_N_STATES = 5000

# the issue's targets for the generic kernel
TARGET_SWEEPS = 300.0  # sweeps/s per chain, 4 vectorized chains, at least
TARGET_FIT_SECONDS = 60.0  # the whole `cbnirl fit --kernel generic`, interpreter start to exit
TARGET_TV = 0.05  # P(n_subgoals), generic against fast, 4 x 3000 draws, seed 0
TARGET_FIT = FitConfig()


def _problem(n_states: int, seed: int):
    cfg = ProblemConfig(roadmap=RoadmapConfig(n_states=n_states, seed=seed))
    problem = prepare(semicircle(), config=cfg, progress=False).problem
    return problem, precompute_qtables(problem, progress=False)


def _collected(state):
    return state.latent, state.log_joint, state.n_occupied


def _sampling_loop(kernel, args: tuple, sweeps: int):
    """The loop ``MCMC`` compiles: ``sweeps`` calls of ``kernel.sample`` in a ``fori_loop``,
    storing each sweep's latent sites, log joint and occupied-slot count (as
    ``numpyro.util.fori_collect`` does; that one is rebuilt, so recompiled, on every call)."""

    @jax.jit
    def run(state):
        def body(i, carry):
            state, store = carry
            state = kernel.sample(state, args, {})
            store = jax.tree.map(lambda a, v: a.at[i].set(v), store, _collected(state))
            return state, store

        store = jax.tree.map(lambda v: jnp.zeros((sweeps,) + v.shape, v.dtype), _collected(state))
        return jax.lax.fori_loop(0, sweeps, body, (state, store))

    return run


def _sampling_speed(name, chains, method, data, hyper, sweeps, repeats, seed) -> dict:
    """Sweeps/s of ``chains`` chains, driven as ``MCMC`` drives them, after one compiling run."""
    kernel = KERNELS[name](cbnirl_model)
    args = (data, hyper)
    keys = jax.random.split(jax.random.PRNGKey(seed), chains)
    if method == "vectorized":
        starts = [kernel.init(keys if chains > 1 else keys[0], 0, None, args, {})]
    else:  # one chain after the other, all through the same compiled loop
        starts = [kernel.init(key, 0, None, args, {}) for key in keys]
    loop = _sampling_loop(kernel, args, sweeps)

    def run() -> float:
        t0 = time.perf_counter()
        for state in starts:
            jax.block_until_ready(loop(state))
        return time.perf_counter() - t0

    first = run()
    times = [run() for _ in range(repeats)]
    med = statistics.median(times)
    return {
        "kernel": name,
        "chains": chains,
        "chain_method": method,
        "sweeps": sweeps,
        "seconds_median": med,
        "seconds_all": times,
        "compile_seconds": first - med,
        "sweeps_per_second_per_chain": sweeps / med,
        "chain_sweeps_per_second": chains * sweeps / med,
    }


def _fit_config(kernel: str, seed: int, sizes: dict[str, int]) -> FitConfig:
    """The default fit with ``kernel`` (a name of :data:`FIT_KERNELS`), seeded ``seed``."""
    return FitConfig(kernel=FIT_KERNELS[kernel], seed=seed, **sizes)


def _fit_child(kernel: str, n_states: int, seed: int, sizes: dict[str, int]) -> dict:
    """One whole default fit (``FitConfig(**sizes)`` with the kernel) in this (fresh) process;
    its parts, then a second, warm fit."""
    import_seconds = time.perf_counter() - T_START
    compile_log: list[tuple[str, float]] = []

    def on_event(event: str, seconds: float, **kwargs) -> None:
        if event.startswith("/jax/core/compile/"):
            compile_log.append((event.rsplit("/", 1)[-1], seconds))

    jax.monitoring.register_event_duration_secs_listener(on_event)
    if kernel == "reference":  # fit() itself, with the reference as the model's fast kernel
        register_fast_kernel(cbnirl_model, ReferenceBlockedGibbs)
    cfg = _fit_config(kernel, seed, sizes)
    t0 = time.perf_counter()
    prep = prepare(
        semicircle(),
        config=ProblemConfig(roadmap=RoadmapConfig(n_states=n_states, seed=seed)),
        progress=False,
    )
    problem = prep.problem
    t1 = time.perf_counter()
    qt = precompute_qtables(problem, progress=False)
    t2 = time.perf_counter()
    compile_log.clear()
    res = fit(problem, qt, cfg, progress=False)
    t3 = time.perf_counter()
    if res.kernel != cfg.kernel:
        raise RuntimeError(f"the {kernel} fit ran the {res.kernel} kernel, not {cfg.kernel}")
    spent = {}
    for event, seconds in compile_log:
        spent[event] = spent.get(event, 0.0) + seconds
    report_seconds = _report_seconds(prep, qt, res)
    t4 = time.perf_counter()
    again = fit(problem, qt, cfg, progress=False)
    t5 = time.perf_counter()
    mode = res.mode
    return {
        "kernel": kernel,
        "fit_kernel": res.kernel,
        "import_seconds": import_seconds,
        "prepare_seconds": t1 - t0,
        "qstar_seconds": t2 - t1,
        "fit_seconds": t3 - t2,
        "fit_mcmc_seconds": res.seconds,
        "fit_summaries_seconds": (t3 - t2) - res.seconds,
        "fit_xla_compile_seconds": spent.get("backend_compile_duration", 0.0),
        "fit_trace_lower_seconds": spent.get("jaxpr_trace_duration", 0.0)
        + spent.get("jaxpr_to_mlir_module_duration", 0.0),
        "qstar_plus_fit_seconds": t3 - t1,
        "report_seconds": report_seconds,
        "qstar_fit_report_seconds": t3 - t1 + report_seconds,
        "second_fit_seconds": t5 - t4,
        "second_fit_mcmc_seconds": again.seconds,
        "draws": list(res.derived.n_subgoals.shape),
        "mode": [list(p) for p in mode.partitions],
        "mode_count_probability": mode.count_probability,
        "count_distribution": _count_distribution(res.derived.n_subgoals),
        "mean_log_joint": float(res.log_joint.mean()),
    }


def _count_distribution(n_subgoals) -> dict[str, float]:
    """P(n_subgoals) over all draws of all chains, keyed by the count (as JSON keys are)."""
    values, counts = np.unique(np.asarray(n_subgoals), return_counts=True)
    total = float(counts.sum())
    return {str(int(v)): float(c) / total for v, c in zip(values, counts, strict=True)}


def _total_variation(p: dict[str, float], q: dict[str, float]) -> float:
    """Total variation distance between two distributions over the subgoal count."""
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in set(p) | set(q))


def _report_seconds(prep, qt, res) -> float:
    """Writing the run directory with its report (what ``cbnirl fit`` does after sampling)."""
    from cbnirl.analysis.report.html import write_report
    from cbnirl.analysis.store.run import Run, save_run

    run = Run(
        prep.world,
        prep.problem,
        prep.demo.path,
        prep.demo.visited,
        qt.layout,
        qt.masks,
        res,
        {
            "world": prep.world.to_dict(),
            "problem": prep.config.to_dict(),
            "fit": res.config.to_dict(),
        },
        {},
        {"sampling": res.seconds},
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        save_run(run, Path(tmp) / "run", report=write_report)
        return time.perf_counter() - t0


def _whole_fit(kernel: str, n_states: int, seed: int, sizes: dict[str, int]) -> dict:
    """:func:`_fit_child` in a fresh interpreter (compile and warm-up costs included)."""
    cmd = [sys.executable, __file__, "--fit-child", kernel, "--n-states", str(n_states)]
    cmd += ["--seed", str(seed)]
    for name, value in sizes.items():
        cmd += [f"--fit-{name}", str(value)]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"the {kernel} fit failed:\n{out.stderr[-3000:]}")
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["process_seconds"] = wall
    return row


def _cli_fit_command(kernel: str, out: Path, options: list[str]) -> list[str]:
    """The fresh process of a whole command-line fit: ``cbnirl fit --world semicircle --kernel
    KERNEL --out OUT --force [options]``."""
    exe = shutil.which("cbnirl", path=str(Path(sys.executable).parent)) or shutil.which("cbnirl")
    if exe is None:
        raise RuntimeError("no `cbnirl` executable next to this interpreter or on PATH")
    return [exe, "fit", "--world", "semicircle", "--kernel", kernel, "--out", str(out), "--force",
            *options]  # fmt: skip


def _cli_fit(kernel: str, n_states: int, seed: int, sizes: dict[str, int]) -> dict:
    """Wall time of one whole command-line fit, interpreter start to exit; the run directory's
    recorded kernel and P(n_subgoals)."""
    options = [] if n_states == DEFAULT_N_STATES else ["--n-states", str(n_states)]
    options += [] if seed == 0 else ["--seed", str(seed)]
    for name, value in sizes.items():
        options += [f"--{name}", str(value)]
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = _cli_fit_command(FIT_KERNELS[kernel], run_dir, options)
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if out.returncode != 0:
            raise RuntimeError(f"`{' '.join(cmd[:4])} ...` failed:\n{out.stderr[-3000:]}")
        config = json.loads((run_dir / "config.json").read_text())
        mode_json = json.loads((run_dir / "mode.json").read_text())
    asked = config["fit"].get("kernel")
    ran = config.get("kernel", asked)  # the kernel that ran, where the run records it
    if asked != FIT_KERNELS[kernel] or ran != FIT_KERNELS[kernel]:
        raise RuntimeError(f"the {kernel} command-line fit asked for {asked!r} and ran {ran!r}")
    shown = [a if a != str(run_dir) else "DIR" for a in cmd]
    return {
        "kernel": kernel,
        "command": shown,
        "process_seconds": wall,
        "fit_kernel": ran,
        "count_distribution": mode_json.get("count_distribution"),
    }


def _median_fit(rows: list[dict]) -> dict:
    """Per-field medians of repeated whole fits (the last run's posterior summary)."""
    out = dict(rows[-1])
    for key in rows[-1]:
        if key.endswith("_seconds"):
            out[key] = statistics.median(r[key] for r in rows)
            out[key.replace("_seconds", "_seconds_all")] = [r[key] for r in rows]
    return out


FIT_PARTS = (
    ("imports", "import_seconds"),
    ("build problem", "prepare_seconds"),
    ("Q* precomputation", "qstar_seconds"),
    ("fit(FitConfig(kernel=...))", "fit_seconds"),
    ("  MCMC (init + compile + sweeps)", "fit_mcmc_seconds"),
    ("  of which XLA compilation", "fit_xla_compile_seconds"),
    ("  of which tracing + lowering", "fit_trace_lower_seconds"),
    ("  summaries (derived, mode)", "fit_summaries_seconds"),
    ("Q* + fit", "qstar_plus_fit_seconds"),
    ("run directory + report", "report_seconds"),
    ("Q* + fit + report", "qstar_fit_report_seconds"),
    ("whole process", "process_seconds"),
    ("second fit, same process", "second_fit_seconds"),
)


def _print_fits(fits: dict, cli: dict, repeats: int) -> None:
    names = list(fits)
    others = [n for n in names if n != "reference"]
    print(f"\n(b) whole default fit in a fresh process, seconds, median of {repeats}")
    head = f"{'part':<42}" + "".join(f"{n:>10}" for n in names)
    print(head + "".join(f"{n + ' vs ref':>16}" for n in others))
    rows = [(label, {n: fits[n][key] for n in names}) for label, key in FIT_PARTS]
    rows.append(
        ("`cbnirl fit --kernel ...`, whole process", {n: cli[n]["process_seconds"] for n in cli})
    )
    for label, values in rows:
        line = f"{label:<42}" + "".join(
            f"{values[n]:>10.2f}" if n in values else f"{'-':>10}" for n in names
        )
        for n in others:
            ref, value = values.get("reference"), values.get(n)
            ratio = f"{ref / value:.1f}x" if ref and value else "-"
            line += f"{ratio:>16}"
        print(line)
    for name in names:
        f = fits[name]
        print(
            f"posterior mode ({name}): {f['mode']}, P(count) = {f['mode_count_probability']:.3f}, "
            f"mean log joint {f['mean_log_joint']:.1f}"
        )
    for name, row in cli.items():
        print(f"command line ({name}): {' '.join(row['command'])}")


def _posterior(fits: dict, n_states: int, seed: int, sizes: dict) -> dict:
    """(d): P(n_subgoals) of the generic and the fast kernel on the default fit, and their total
    variation distance; from (b)'s fits when it ran both, else from fits in this process."""
    if "cbnirl" in fits and "generic" in fits:
        dists = {n: fits[n]["count_distribution"] for n in ("cbnirl", "generic")}
        draws = fits["generic"]["draws"]
        source = "the fits of (b)"
    else:
        problem, qt = _problem(n_states, seed)
        dists, draws = {}, None
        for name in ("cbnirl", "generic"):
            res = fit(problem, qt, _fit_config(name, seed, sizes), progress=False)
            dists[name] = _count_distribution(res.derived.n_subgoals)
            draws = list(res.derived.n_subgoals.shape)
        source = "fits in this process"
    return {
        "source": source,
        "seed": seed,
        "draws": draws,  # chains x draws, each kernel
        "count_distribution": dists,
        "total_variation": _total_variation(dists["cbnirl"], dists["generic"]),
    }


def _targets(rows, cli, posterior, n_states: int, seed: int, sizes: dict) -> list[dict]:
    """The issue's targets for the generic kernel, with the fast kernel's value of the same run.
    ``at_issue_size`` is false where the run's sizes differ from the issue's (a smoke run)."""
    cfg = _fit_config("generic", seed, sizes)
    default_problem = n_states == DEFAULT_N_STATES and seed == 0  # roadmap seed 0
    default_fit = default_problem and (cfg.chains, cfg.warmup, cfg.samples) == (
        TARGET_FIT.chains,
        TARGET_FIT.warmup,
        TARGET_FIT.samples,
    )
    speed = {
        r["kernel"]: r["sweeps_per_second_per_chain"]
        for r in rows
        if (r["chains"], r["chain_method"]) == (4, "vectorized")
    }
    fit_s = {n: r["process_seconds"] for n, r in cli.items()}
    checks = [
        ("sweeps/s per chain, 4 vectorized chains", "sweeps/s", ">=", TARGET_SWEEPS,
         speed.get("generic"), speed.get("cbnirl"), default_problem),
        ("`cbnirl fit --kernel generic`, whole process", "s", "<=", TARGET_FIT_SECONDS,
         fit_s.get("generic"), fit_s.get("cbnirl"), default_fit),
        ("P(n_subgoals) total variation vs fast", "", "<=", TARGET_TV,
         None if posterior is None else posterior["total_variation"], None, default_fit),
    ]  # fmt: skip
    out = []
    for name, unit, op, limit, value, fast, at_size in checks:
        passed = None if value is None else (value >= limit if op == ">=" else value <= limit)
        out.append({
            "target": name, "unit": unit, "op": op, "limit": limit, "generic": value,
            "fast": fast, "passed": passed, "at_issue_size": at_size,
        })  # fmt: skip
    return out


def _print_targets(targets: list[dict]) -> None:
    print("\ntargets of the generic kernel (fast kernel: same run)")
    print(f"{'target':<46}{'generic':>10}{'target':>10}{'fast':>10}  result")
    for t in targets:
        value, fast = (
            "-" if v is None else f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"
            for v in (t["generic"], t["fast"])
        )
        result = {None: "not measured", True: "pass", False: "FAIL"}[t["passed"]]
        if t["passed"] is not None and not t["at_issue_size"]:
            result += " (not at the issue's size)"
        print(
            f"{t['target']:<46}{value:>10}{t['op'] + ' ' + format(t['limit'], 'g'):>10}"
            f"{fast:>10}  {result}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweeps", type=int, default=2000)
    ap.add_argument("--fit-repeats", type=int, default=3)
    ap.add_argument("--n-states", type=int, default=DEFAULT_N_STATES)
    ap.add_argument("--fit-chains", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-warmup", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-samples", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--seed", type=int, default=0, help="roadmap and sampler seed (default 0)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_gibbs.json"))
    ap.add_argument(
        "--settings", nargs="+", choices=list(SETTING_NAMES), default=list(SETTING_NAMES),
        help="(a): chains and chain method of each measurement (default all)",
    )  # fmt: skip
    ap.add_argument(
        "--kernels", nargs="+", choices=MEASURED, default=list(MEASURED),
        help="the kernels measured against the reference in (a) (default all); cbnirl and "
        "generic among them are also fitted in (b), and both are needed for (d)",
    )  # fmt: skip
    ap.add_argument("--fit-child", choices=sorted(FIT_KERNELS), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sizes = {
        name: getattr(args, f"fit_{name}")
        for name in ("chains", "warmup", "samples")
        if getattr(args, f"fit_{name}") is not None
    }
    if args.fit_child:
        print(json.dumps(_fit_child(args.fit_child, args.n_states, args.seed, sizes)))
        return 0

    t_run = time.perf_counter()
    fitted = [name for name in ("cbnirl", "generic") if name in args.kernels]
    load_before = os.getloadavg()
    fits, cli = {}, {}
    if args.fit_repeats > 0:  # first, while nothing else loads the machine
        for name in ("reference", *fitted):
            runs = [
                _whole_fit(name, args.n_states, args.seed, sizes) for _ in range(args.fit_repeats)
            ]
            fits[name] = _median_fit(runs)
        for name in fitted:
            runs = [
                _cli_fit(name, args.n_states, args.seed, sizes) for _ in range(args.fit_repeats)
            ]
            cli[name] = _median_fit(runs)
    problem, qt = _problem(args.n_states, args.seed)
    data, hyper = model_inputs(problem, qt, FitConfig())
    rows = [
        _sampling_speed(name, chains, method, data, hyper, args.sweeps, args.repeats, args.seed)
        for chains, method in (SETTING_NAMES[key] for key in args.settings)
        for name in ("reference", *args.kernels)
    ]
    by_setting = {(r["kernel"], r["chains"], r["chain_method"]): r for r in rows}
    for r in rows:
        ref = by_setting[("reference", r["chains"], r["chain_method"])]
        r["speedup_vs_reference"] = (
            r["sweeps_per_second_per_chain"] / ref["sweeps_per_second_per_chain"]
        )
        fast = by_setting.get(("cbnirl", r["chains"], r["chain_method"]))
        if r["kernel"].startswith("generic") and fast is not None:
            r["speed_vs_fast"] = (
                r["sweeps_per_second_per_chain"] / fast["sweeps_per_second_per_chain"]
            )
    posterior = None
    if len(fitted) == 2:
        posterior = _posterior(fits, args.n_states, args.seed, sizes)
    targets = _targets(rows, cli, posterior, args.n_states, args.seed, sizes)
    load_after = os.getloadavg()

    n_rows, n_goals, n_obs, _ = data.q_obs.shape
    print(
        f"Blocked Gibbs, semicircle: N = {n_obs} observations, G = {n_goals} subgoals, "
        f"C = {n_rows} constraint rows, K = {hyper.num_slots} slots; "
        f"load average {load_before[0]:.1f} -> {load_after[0]:.1f} on {os.cpu_count()} CPUs\n"
    )
    print(f"(a) sampling after compilation, {args.sweeps} sweeps, median of {args.repeats}")
    head = f"{'kernel':<12}{'chains':>7}{'method':>12}{'sweeps/s/chain':>16}{'total/s':>10}"
    print(head + f"{'vs ref':>8}{'vs fast':>9}{'compile s':>11}")
    for r in rows:
        vs_fast = f"{r['speed_vs_fast']:.2f}x" if "speed_vs_fast" in r else "-"
        print(
            f"{r['kernel']:<12}{r['chains']:>7}{r['chain_method']:>12}"
            f"{r['sweeps_per_second_per_chain']:>16.0f}{r['chain_sweeps_per_second']:>10.0f}"
            f"{r['speedup_vs_reference']:>7.1f}x{vs_fast:>9}{r['compile_seconds']:>11.2f}"
        )
    if fits:
        _print_fits(fits, cli, args.fit_repeats)
    if posterior is not None:
        chains, draws = posterior["draws"]
        source = posterior["source"]
        print(f"\n(d) P(n_subgoals), {chains} x {draws} draws, seed {args.seed} ({source})")
        counts = sorted({int(k) for d in posterior["count_distribution"].values() for k in d})
        print(f"{'kernel':<12}" + "".join(f"{'n=' + str(k):>8}" for k in counts))
        for name, dist in posterior["count_distribution"].items():
            print(f"{name:<12}" + "".join(f"{dist.get(str(k), 0.0):>8.3f}" for k in counts))
        print(f"total variation distance: {posterior['total_variation']:.4f}")
    _print_targets(targets)
    result = {
        "benchmark": "bench_gibbs",
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_before": load_before,
            "load_average_after": load_after,
        },
        "problem": {
            "observations": int(n_obs),
            "subgoals": int(n_goals),
            "constraint_rows": int(n_rows),
            "slots": int(hyper.num_slots),
        },
        "sampling": rows,
        "whole_fit": fits,
        "command_line_fit": {"fits": cli},
        "same_posterior": posterior,
        "targets": targets,
        "run_seconds": time.perf_counter() - t_run,
        **provenance(vars(args) | {"out": str(args.out)}, args.seed),
    }
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
