"""Blocked Gibbs sampling on the default semicircle problem, against the original kernel.

Default problem: the built-in semicircle, 5000-state roadmap (seed 0), N = 86 observations,
G = 87 candidate subgoals, C = 11 constraint rows, truncation K = 10. Measures, in one run:

(a) sampling speed after compilation: sweeps per second per chain for 1 chain and for 4 chains,
    vectorized and sequential, through the loop NumPyro's ``MCMC`` compiles (``kernel.sample``
    in a ``fori_loop`` storing every sweep's latent sites, ``log_joint`` and ``n_occupied``),
    compiled once, median of ``--repeats`` runs;
(b) the whole default fit as a user pays it, in a fresh process each time: imports, building the
    problem, Q* precomputation and ``fit(FitConfig())`` (4 vectorized chains x (500 warm-up +
    3000) sweeps, compilation included; ``--fit-chains``, ``--fit-warmup`` and ``--fit-samples``
    change them), with its parts; then a second fit in the same process;
(c) the reference: the original kernel (``benchmarks/reference_gibbs.py``), measured the same way;
    and in (a), the kernel with one split-merge move per sweep (``cbnirl+sm``).

"Per chain" is sweeps each chain advances per second of wall time: vectorized chains advance
together, sequential ones one after the other (so 4 sequential chains advance at a quarter of
the rate of their combined throughput). Prints a table and writes JSON.

    .venv/bin/python benchmarks/bench_gibbs.py [--repeats 3] [--sweeps 2000] [--fit-repeats 3]

A smoke run shrinks every size, e.g. ``--repeats 1 --sweeps 5 --settings 1-vectorized
--kernels cbnirl --fit-repeats 1 --n-states 800 --fit-chains 1 --fit-warmup 5 --fit-samples 10
--out /tmp/bench_gibbs.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

T_START = time.perf_counter()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_gibbs import ReferenceBlockedGibbs  # noqa: E402

from cbnirl.analysis.store.io import atomic_write_json  # noqa: E402
from cbnirl.analysis.store.provenance import provenance  # noqa: E402
from cbnirl.inference.problem import ProblemConfig, prepare  # noqa: E402
from cbnirl.inference.sampler import fit as fit_module  # noqa: E402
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
}
SETTINGS = ((1, "vectorized"), (4, "vectorized"), (4, "sequential"))
SETTING_NAMES = {f"{chains}-{method}": (chains, method) for chains, method in SETTINGS}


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


def _fit_child(kernel: str, n_states: int, seed: int, sizes: dict[str, int]) -> dict:
    """One whole default fit (``FitConfig(**sizes)``) in this (fresh) process; its parts, then a
    second, warm fit."""
    import_seconds = time.perf_counter() - T_START
    compile_log: list[tuple[str, float]] = []

    def on_event(event: str, seconds: float, **kwargs) -> None:
        if event.startswith("/jax/core/compile/"):
            compile_log.append((event.rsplit("/", 1)[-1], seconds))

    jax.monitoring.register_event_duration_secs_listener(on_event)
    if kernel == "reference":
        fit_module.BlockedGibbs = ReferenceBlockedGibbs  # fit() itself, with the reference kernel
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
    res = fit(problem, qt, FitConfig(**sizes), progress=False)
    t3 = time.perf_counter()
    spent = {}
    for event, seconds in compile_log:
        spent[event] = spent.get(event, 0.0) + seconds
    report_seconds = _report_seconds(prep, qt, res)
    t4 = time.perf_counter()
    again = fit(problem, qt, FitConfig(**sizes), progress=False)
    t5 = time.perf_counter()
    mode = res.mode
    return {
        "kernel": kernel,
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
        "mode": [list(p) for p in mode.partitions],
        "mode_count_probability": mode.count_probability,
        "mean_log_joint": float(res.log_joint.mean()),
    }


def _report_seconds(prep, qt, res) -> float:
    """Writing the run directory with its report (what ``cbnirl fit`` does after sampling)."""
    import tempfile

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
    ("fit(FitConfig())", "fit_seconds"),
    ("  MCMC (init + compile + sweeps)", "fit_mcmc_seconds"),
    ("  of which XLA compilation", "fit_xla_compile_seconds"),
    ("  of which tracing + lowering", "fit_trace_lower_seconds"),
    ("  summaries (derived, mode)", "fit_summaries_seconds"),
    ("Q* + fit", "qstar_plus_fit_seconds"),
    ("run directory + report", "report_seconds"),
    ("Q* + fit + report (the issue's whole fit)", "qstar_fit_report_seconds"),
    ("whole process", "process_seconds"),
    ("second fit, same process", "second_fit_seconds"),
)


def _print_fits(fits: dict, repeats: int) -> None:
    print(f"\n(b) whole default fit in a fresh process, seconds, median of {repeats}")
    print(f"{'part':<40}{'reference':>10}{'cbnirl':>10}{'vs ref':>8}")
    for label, key in FIT_PARTS:
        a, b = fits["reference"][key], fits["cbnirl"][key]
        print(f"{label:<40}{a:>10.2f}{b:>10.2f}{a / b if b else float('nan'):>7.1f}x")
    for name in ("reference", "cbnirl"):
        f = fits[name]
        print(
            f"posterior mode ({name}): {f['mode']}, P(count) = {f['mode_count_probability']:.3f}, "
            f"mean log joint {f['mean_log_joint']:.1f}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweeps", type=int, default=2000)
    ap.add_argument("--fit-repeats", type=int, default=3)
    ap.add_argument("--n-states", type=int, default=5000)
    ap.add_argument("--fit-chains", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-warmup", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--fit-samples", type=int, default=None, help="default: FitConfig's")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_gibbs.json"))
    ap.add_argument(
        "--settings", nargs="+", choices=list(SETTING_NAMES), default=list(SETTING_NAMES),
        help="(a): chains and chain method of each measurement (default all)",
    )  # fmt: skip
    ap.add_argument(
        "--kernels", nargs="+", choices=["cbnirl", "cbnirl+sm"], default=["cbnirl", "cbnirl+sm"],
        help="(a): the kernels measured against the reference (default both)",
    )  # fmt: skip
    ap.add_argument("--fit-child", choices=sorted(KERNELS), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sizes = {
        name: getattr(args, f"fit_{name}")
        for name in ("chains", "warmup", "samples")
        if getattr(args, f"fit_{name}") is not None
    }
    if args.fit_child:
        print(json.dumps(_fit_child(args.fit_child, args.n_states, args.seed, sizes)))
        return 0

    load_before = os.getloadavg()
    fits = {}
    if args.fit_repeats > 0:  # first, while nothing else loads the machine
        for name in ("reference", "cbnirl"):
            runs = [
                _whole_fit(name, args.n_states, args.seed, sizes) for _ in range(args.fit_repeats)
            ]
            fits[name] = _median_fit(runs)
    problem, qt = _problem(args.n_states, args.seed)
    data, hyper = model_inputs(problem, qt, FitConfig())
    rows = [
        _sampling_speed(name, chains, method, data, hyper, args.sweeps, args.repeats, args.seed)
        for chains, method in (SETTING_NAMES[key] for key in args.settings)
        for name in ("reference", *args.kernels)
    ]
    ref = {(r["chains"], r["chain_method"]): r for r in rows if r["kernel"] == "reference"}
    for r in rows:
        base = ref[(r["chains"], r["chain_method"])]["sweeps_per_second_per_chain"]
        r["speedup_vs_reference"] = r["sweeps_per_second_per_chain"] / base
    load_after = os.getloadavg()

    n_rows, n_goals, n_obs, _ = data.q_obs.shape
    print(
        f"Blocked Gibbs, semicircle: N = {n_obs} observations, G = {n_goals} subgoals, "
        f"C = {n_rows} constraint rows, K = {hyper.num_slots} slots; "
        f"load average {load_before[0]:.1f} -> {load_after[0]:.1f} on {os.cpu_count()} CPUs\n"
    )
    print(f"(a) sampling after compilation, {args.sweeps} sweeps, median of {args.repeats}")
    head = f"{'kernel':<11}{'chains':>7}{'method':>12}{'sweeps/s/chain':>16}{'total/s':>10}"
    print(head + f"{'vs ref':>8}{'compile s':>11}")
    for r in rows:
        print(
            f"{r['kernel']:<11}{r['chains']:>7}{r['chain_method']:>12}"
            f"{r['sweeps_per_second_per_chain']:>16.0f}{r['chain_sweeps_per_second']:>10.0f}"
            f"{r['speedup_vs_reference']:>7.1f}x{r['compile_seconds']:>11.2f}"
        )
    if fits:
        _print_fits(fits, args.fit_repeats)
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
        **provenance(vars(args) | {"out": str(args.out)}, args.seed),
    }
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
