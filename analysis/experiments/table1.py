"""Table 1 of the paper (5D clamp passing) as sweep tasks, and its table, figure and filmstrip.

Training: the expert's demonstration on the straight pipe, fitted as ``cbnirl arm fit`` fits
(:func:`~cbnirl.analysis.jobs.arm_fit.fit_arm`, the arm's defaults: tempering included), once per
model and eta (:func:`fit_task`), and the MaxEnt reward once on one of those runs
(:func:`maxent_task`). Testing: :func:`cbnirl.analysis.jobs.arm_plan.plan_initial_poses`, one
sweep task per pipe, method (and eta) and chunk of initial poses. The rows, their labels and
planners are :data:`cbnirl.analysis.methods.ARM_METHODS`. The paper_repro script lists the tasks
and turns the results into the table with the functions here.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cbnirl.analysis.jobs.arm_fit import ARM_ALPHA, ARM_TEMPERING  # noqa: E402
from cbnirl.analysis.jobs.arm_plan import run_digest, summarise  # noqa: E402
from cbnirl.analysis.jobs.arm_planners import arm_task  # noqa: E402
from cbnirl.analysis.methods import ARM_METHODS, arm_models  # noqa: E402
from cbnirl.sim.registry import world_kind  # noqa: E402

PIPES = world_kind("pipe").builtins  # the built-in pipes, in the paper's column order
MODELS = arm_models()  # Table 1 name -> model variant, of the learned rows
ROWS = tuple(ARM_METHODS)  # the table's order
# The paper's Table 1 (successes of 100): per pipe, or per pipe a pair (eta 1e-3, eta 10);
# Dijkstra has no row ("succeeded where a single subgoal could be used", text of Sec. 5).
PAPER = {
    ("human", None): (100, 100, 16, 0),
    ("maxent", None): (99, 100, 39, 0),
    ("bnirl", 0.001): (100, 0, 0, 0),
    ("bnirl", 10.0): (100, 0, 0, 0),
    ("cbnirl", 0.001): (100, 100, 97, 95),
    ("cbnirl", 10.0): (100, 100, 98, 98),
}
PAPER_SUBGOALS = {("bnirl", 0.001): 3, ("bnirl", 10.0): 17, ("cbnirl", 0.001): 2,
                  ("cbnirl", 10.0): 8}  # fmt: skip


def fit_key(method: str, eta: float | None = None) -> str:
    """Sweep key of a fit: ``cbnirl_eta=0.001``, ``maxent``."""
    return method if eta is None else f"{method}_eta={eta:g}"


def fit_task(
    method: str, eta: float, seed: int, run_dir: str, n_states: int = 5000, chains: int = 4,
    warmup: int = 500, samples: int = 3000, truncation: int = 20, tempering: str = ARM_TEMPERING,
    alpha: float | None = None, split_merge: int = 0,
) -> dict[str, Any]:  # fmt: skip
    """Fit ``method`` (``cbnirl`` or ``bnirl``) on the straight pipe's expert demonstration and
    save the run (with its report) to ``run_dir``, replacing one that is there.

    Returns
    -------
    dict
        The fit's subgoal count and posterior summary, ``run_dir`` and the digest of its
        ``mode.json`` (:func:`~cbnirl.analysis.jobs.arm_plan.run_digest`).
    """
    from cbnirl.analysis.jobs.arm_fit import arm_fit_config, fit_arm
    from cbnirl.analysis.report.html import write_report
    from cbnirl.analysis.store.run import save_run
    from cbnirl.sim.pipe.world import load_pipe_world

    if method not in MODELS:
        raise ValueError(f"method: expected one of {tuple(MODELS)}, got {method!r}")
    t0 = time.perf_counter()
    alpha = ARM_ALPHA if alpha is None else alpha
    cfg = arm_fit_config(
        MODELS[method], eta, alpha=alpha, truncation=truncation, chains=chains, warmup=warmup,
        samples=samples, seed=seed, tempering=tempering, split_merge=split_merge,
    )  # fmt: skip
    run = fit_arm(load_pipe_world("straight"), None, cfg, n_states, progress=False)
    save_run(run, run_dir, force=True, report=write_report)
    mode = run.result.mode
    task = arm_task(run)
    return {
        "method": method,
        "fit_method": MODELS[method],
        "eta": eta,
        "alpha": alpha,
        "n_subgoals": len(mode.partitions),
        "replayed_partitions": len(task.partitions),
        "constrained_partitions": int(sum(p.columns.size > 0 for p in task.partitions)),
        "count_distribution": {str(k): v for k, v in mode.count_distribution.items()},
        "truncation_hits": float(np.mean(run.result.derived.n_partitions >= truncation)),
        "run_dir": str(run_dir),
        "mode_sha256": run_digest(run_dir),
        "seconds": time.perf_counter() - t0,
    }


def maxent_task(run_dir: str, mode_sha256: str, iterations: int = 400) -> dict[str, Any]:
    """The MaxEnt tool reward fitted on a run's demonstration and roadmap (Table 1 trains it
    once, on the straight pipe) with ``iterations`` Adam steps (the 2D baselines' settings
    otherwise); ``mode_sha256`` ties it to that run."""
    from cbnirl.analysis.store.run import load_run
    from cbnirl.inference.baselines.arm_maxent import fit_tool_maxent
    from cbnirl.inference.baselines.maxent import MaxEntConfig

    if run_digest(run_dir) != mode_sha256:
        raise ValueError(f"{run_dir}: changed since the sweep was planned (digest differs)")
    t0 = time.perf_counter()
    reward = fit_tool_maxent(load_run(run_dir)[0], MaxEntConfig(iterations=iterations))
    return {
        "reward": reward.to_dict(),
        "run_dir": run_dir,
        "iterations": iterations,
        "seconds": time.perf_counter() - t0,
    }


def merge(
    results: Iterable[tuple[str, str, dict[str, Any]]],
) -> dict[tuple[str, str], dict[str, Any]]:
    """Chunks of plans, ``(row key, pipe, plan result)`` each, merged per (row key, pipe): all
    their pose records and the summary of those."""
    groups: dict[tuple[str, str], list] = defaultdict(list)
    for row, pipe, result in results:
        groups[(row, pipe)].extend(result["poses"])
    return {k: {"poses": v, "summary": summarise(v)} for k, v in groups.items()}


def table_rows(
    cells: dict[tuple[str, str], dict[str, Any]],
    rows: list[tuple[str, float | None]],
    pipes: tuple[str, ...],
    fits: dict[str, dict[str, Any]],
) -> list[dict[str, Any]]:
    """One row per (method, eta) in Table 1's order: ``successes/n`` per pipe, subgoals, and
    the paper's numbers beside."""
    out = []
    for method, eta in rows:
        key = fit_key(method, eta)
        fit = fits.get(key, {})
        paper = PAPER.get((method, eta))
        row: dict[str, Any] = {
            "method": ARM_METHODS[method].label,
            "eta": "" if eta is None else eta,
            "subgoals": fit.get("n_subgoals", ""),
            "paper_subgoals": PAPER_SUBGOALS.get((method, eta), ""),
        }
        for pipe in pipes:
            s = cells.get((key, pipe), {"summary": {"successes": 0, "n": 0}})["summary"]
            row[pipe] = f"{s['successes']}/{s['n']}"
            row[f"{pipe}_successes"] = s["successes"]
            row[f"{pipe}_n"] = s["n"]
            row[f"{pipe}_widened"] = s.get("widened", 0)  # successes with a band widened
            known = paper is not None and pipe in PIPES
            row[f"{pipe}_paper"] = f"{paper[PIPES.index(pipe)]}/100" if known else ""
        out.append(row)
    return out


def markdown(rows: list[dict[str, Any]], pipes: tuple[str, ...], note: str) -> str:
    """Table 1 as markdown: ours, then the paper's, with a note under it."""
    head = "| method | eta | subgoals | " + " | ".join(pipes) + " |"
    rule = "|---" * (3 + len(pipes)) + "|"
    ours = [
        f"| {r['method']} | {r['eta']} | {r['subgoals']} | "
        + " | ".join(r[p] for p in pipes)
        + " |"
        for r in rows
    ]
    paper = [
        f"| {r['method']} | {r['eta']} | {r['paper_subgoals']} | "
        + " | ".join(r[f"{p}_paper"] or "-" for p in pipes)
        + " |"
        for r in rows
    ]
    widened = [
        f"{' '.join(str(x) for x in (r['method'], r['eta']) if x != '')} on {p}: "
        f"{r[f'{p}_widened']}"
        for r in rows
        for p in pipes
        if r.get(f"{p}_widened")
    ]
    wide = "Successes with a band the planner widened (PlanConfig.widen): " + (
        "; ".join(widened) if widened else "none"
    )
    return "\n".join(
        ["# Table 1: clamp passing, successes from sampled initial poses", "", "This run:", "",
         head, rule, *ours, "", wide, "", "The paper (Park et al., CoRL 2019, Table 1):", "",
         head, rule, *paper, "", note, ""]
    )  # fmt: skip


def table1_figure(rows: list[dict[str, Any]], pipes: tuple[str, ...]) -> plt.Figure:
    """Success rates per pipe, one bar per method (and eta), the paper's as black ticks."""
    fig, ax = plt.subplots(figsize=(10, 4.5))
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(pipes))
    for i, r in enumerate(rows):
        rate = [r[f"{p}_successes"] / r[f"{p}_n"] if r[f"{p}_n"] else 0.0 for p in pipes]
        label = r["method"] + (f" (eta {r['eta']:g})" if r["eta"] != "" else "")
        pos = x - 0.4 + width * (i + 0.5)
        ax.bar(pos, rate, width, label=label)
        paper = [r[f"{p}_paper"] for p in pipes]
        for xp, text in zip(pos, paper, strict=True):
            if text:
                y = int(text.split("/")[0]) / 100
                ax.plot([xp - width / 2, xp + width / 2], [y, y], color="black", lw=1.5)
    ax.set_xticks(x)
    ax.set_xticklabels(pipes)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("successes / initial poses")
    n = max((r[f"{p}_n"] for r in rows for p in pipes), default=0)
    ax.set_title(f"Table 1: clamp passing from {n} initial poses (black: the paper's)")
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.1))
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def filmstrip(
    pipe: str, q: np.ndarray, title: str, frames: int = 5, size: tuple[int, int] = (480, 360)
) -> plt.Figure:
    """``frames`` renders of the arm along joint path ``q (T, 6)`` on ``pipe``, evenly spaced in
    path index, the clamp's whole path drawn in green in each."""
    from cbnirl.inference.planning import dense_path
    from cbnirl.sim.arm.scene import ArmScene
    from cbnirl.sim.pipe.world import load_pipe_world

    scene = ArmScene(load_pipe_world(pipe).pipe)
    dense = dense_path(np.asarray(q, float))
    points = np.array([scene.clamp_pose(c)[0] for c in dense[:: max(1, len(dense) // 150)]])
    picks = np.linspace(0, len(q) - 1, frames).round().astype(int)
    try:
        images = [scene.render(q[i], size[0], size[1], path_points=points) for i in picks]
    finally:
        scene.close()
    fig, axes = plt.subplots(1, frames, figsize=(3.2 * frames, 3.2 * size[1] / size[0] + 0.6))
    for ax, image, i in zip(np.atleast_1d(axes), images, picks, strict=True):
        ax.imshow(image)
        ax.set_title(f"waypoint {i} of {len(q) - 1}", fontsize=9)
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def first_success(cell: dict[str, Any] | None) -> int:
    """Index of the first successful pose of a (row, pipe) cell (0 if none or no cell)."""
    poses = sorted((cell or {"poses": []})["poses"], key=lambda r: r["index"])
    return next((r["index"] for r in poses if r["success"]), poses[0]["index"] if poses else 0)
