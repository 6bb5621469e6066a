"""Fig. 4 left: CBN-IRL, BN-IRL and the MaxEnt baselines learning in the semicircle and
replaying in it, over a grid of eta: the sweep task, the table rows and the figure.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cbnirl.analysis.experiments.scripts import stats  # noqa: E402
from cbnirl.analysis.methods import PLANE_METHODS, plane_method  # noqa: E402
from cbnirl.analysis.metrics import dtw_scores  # noqa: E402
from cbnirl.sim.plane.builtins import semicircle  # noqa: E402
from cbnirl.sim.plane.demos import reference_path  # noqa: E402


def semicircle_trial(
    method: str, eta: float | None, seed: int, n_states: int = 5000,
    chains: int = 4, warmup: int = 500, samples: int = 3000, truncation: int = 10,
) -> dict[str, Any]:  # fmt: skip
    """Fig. 4 left, one point: learn in the semicircle and replay in it (same roadmap).

    Returns the number of subgoals, the trajectory, its DTW to the demonstration, and the
    floor: the DTW of the demonstration's own projection onto the roadmap.
    """
    world = semicircle()
    sampler = {"n_states": n_states, "chains": chains, "warmup": warmup, "samples": samples}
    sampler["truncation"] = truncation
    entry = plane_method(method)  # the registry's (cbnirl.analysis.methods.PLANE_METHODS)
    out = entry.resolve()(world, entry, eta, seed, sampler)
    ref = reference_path(world)
    out.update(dtw_scores(np.asarray(out["path"]), ref))
    out.update(dtw_scores(np.asarray(out["floor_path"]), ref, prefix="floor_"))
    return {"method": method, "eta": eta, "seed": seed, **out}


def fig4_left_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (method, eta): subgoal counts, DTW (total) and its ratio to the floor."""
    groups: dict[tuple, list] = defaultdict(list)
    for r in records:
        groups[(r["method"], r["eta"])].append(r)
    rows = []
    for (method, eta), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1] or 0)):
        d = stats([r["dtw"] for r in rs])
        k = [r["n_subgoals"] for r in rs if r["n_subgoals"] is not None]
        ks = stats(k) if k else {"mean": float("nan"), "std": float("nan")}
        rows.append(
            {
                "method": method,
                "eta": eta if eta is not None else "",
                "trials": len(rs),
                "subgoals_mean": ks["mean"],
                "subgoals_std": ks["std"],
                "subgoals_min": min(k) if k else "",
                "subgoals_max": max(k) if k else "",
                "dtw_total_mean": d["mean"],
                "dtw_total_std": d["std"],
                "dtw_total_median": d["median"],
                "dtw_total_min": d["min"],
                "dtw_total_max": d["max"],
                "dtw_per_point_mean": float(np.mean([r["dtw_per_point"] for r in rs])),
                "floor_dtw_mean": float(np.mean([r["floor_dtw"] for r in rs])),
                "ratio_to_floor_mean": float(np.mean([r["dtw"] / r["floor_dtw"] for r in rs])),
                "dtw_resampled_mean": float(np.mean([r["dtw_resampled"] for r in rs])),
                "floor_dtw_resampled_mean": float(np.mean([r["floor_dtw_resampled"] for r in rs])),
                "reached_goal": float(np.mean([r["reached_goal"] for r in rs])),
                "collisions": int(sum(r["collisions"] for r in rs)),
            }
        )
    return rows


def fig4_left_figure(rows: list[dict[str, Any]]) -> plt.Figure:
    """DTW against the number of subgoals (mean +- std over seeds), baselines as bands."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    floor = np.mean([r["floor_dtw_mean"] for r in rows])
    for method, entry in PLANE_METHODS.items():
        rs = [r for r in rows if r["method"] == method]
        if not rs:
            continue
        y = np.array([r["dtw_total_mean"] for r in rs])
        e = np.array([r["dtw_total_std"] for r in rs])
        c, label = entry.colour, entry.label
        if rs[0]["eta"] == "":
            # No eta: a line at the mean, the band from the best to the worst seed (a mean -
            # std band would dip below zero on the log axis).
            lo, hi = rs[0]["dtw_total_min"], rs[0]["dtw_total_max"]
            for a in (ax, bx):
                a.axhspan(lo, hi, color=c, alpha=0.12)
                a.axhline(y[0], color=c, lw=1.5, label=f"{label} (band: min-max)")
            continue
        x = np.array([r["subgoals_mean"] for r in rs])
        ax.errorbar(x, y, yerr=e, xerr=[r["subgoals_std"] for r in rs], fmt="o-", color=c,
                    capsize=3, label=label)  # fmt: skip
        bx.errorbar([r["eta"] for r in rs], y, yerr=e, fmt="o-", color=c, capsize=3, label=label)
    for a in (ax, bx):
        a.axhline(floor, color="black", ls="--", lw=1, label="projected demonstration (floor)")
        a.set_yscale("log")
        a.set_ylabel("DTW to the demonstration (total)")
        a.grid(alpha=0.3)
    ax.set_xlabel("number of subgoals (posterior mode)")
    bx.set_xlabel("eta (CRP concentration)")
    bx.set_xscale("log")
    ax.legend(fontsize=8)
    fig.suptitle("Fig. 4 left: semicircle, training world = test world (mean +- std over seeds)")
    fig.tight_layout()
    return fig
