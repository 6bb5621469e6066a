"""Tables and figures of Fig. 4 (left: semicircle; right: random passages) from sweep results."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cbnirl.analysis.experiments.scripts import stats  # noqa: E402
from cbnirl.analysis.methods import PLANE_METHODS  # noqa: E402  labels and colours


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


def fig4_right_rows(records: list[dict[str, Any]], fits: dict[str, dict]) -> list[dict[str, Any]]:
    """One row per learned task (method, eta) over all test passages."""
    rows = []
    for label, fit in sorted(fits.items(), key=lambda kv: (kv[1]["method"], kv[1]["eta"])):
        rs = [r["results"][label] for r in records if label in r["results"]]
        d = stats([r["dtw"] for r in rs])
        rows.append(
            {
                "method": fit["method"],
                "eta": fit["eta"],
                "subgoals": fit["n_subgoals"],
                "passages": len(rs),
                "dtw_total_mean": d["mean"],
                "dtw_total_std": d["std"],
                "dtw_total_median": d["median"],
                "dtw_per_point_mean": float(np.mean([r["dtw_per_point"] for r in rs])),
                "dtw_resampled_mean": float(np.mean([r["dtw_resampled"] for r in rs])),
                "reached_goal": float(np.mean([r["reached_goal"] for r in rs])),
                "collisions": int(sum(r["collisions"] for r in rs)),
                "relaxed_legs": int(sum(r["relaxed_legs"] for r in rs)),
                "dropped_constraints": int(sum(r["dropped_constraints"] for r in rs)),
            }
        )
    return rows


def fig4_right_figure(rows: list[dict[str, Any]], records: list[dict], fits: dict) -> plt.Figure:
    """DTW distributions per (method, eta) over the test passages, subgoal counts annotated."""
    fig, ax = plt.subplots(figsize=(9, 4.8))
    labels = [k for k, _ in sorted(fits.items(), key=lambda kv: (kv[1]["eta"], kv[1]["method"]))]
    data = [[r["results"][k]["dtw"] for r in records if k in r["results"]] for k in labels]
    parts = ax.boxplot(data, showfliers=False, patch_artist=True)
    for patch, k in zip(parts["boxes"], labels, strict=True):
        patch.set_facecolor(PLANE_METHODS[fits[k]["method"]].colour)
        patch.set_alpha(0.5)
    ax.set_xticks(range(1, len(labels) + 1))
    ticks = [
        f"{PLANE_METHODS[fits[k]['method']].label}\neta={fits[k]['eta']:g}\n"
        f"{fits[k]['n_subgoals']} subgoals"
        for k in labels
    ]
    ax.set_xticklabels(ticks, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("DTW to the reference path (total)")
    n = max((len(d) for d in data), default=0)
    ax.set_title(f"Fig. 4 right: {n} random sinusoidal passages, trained on one")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def fig3_figure(panels: list[dict[str, Any]]) -> plt.Figure:
    """Fig. 3: rows of (BN-IRL, CBN-IRL) trajectories; each panel a dict with ``world``,
    ``reference`` (T, 2), ``path`` (n, 2), ``subgoals`` (k, 2) and ``title``."""
    from cbnirl.analysis.report.world_plots import draw_trajectory, draw_world

    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(11, 5.2 * rows), squeeze=False)
    for ax, panel in zip(axes.ravel(), panels, strict=False):
        draw_world(ax, panel["world"])
        ax.plot(*np.asarray(panel["reference"]).T, color="tab:blue", lw=3, alpha=0.35,
                label="demonstration / reference")  # fmt: skip
        method = PLANE_METHODS[panel["method"]]
        draw_trajectory(ax, panel["path"], panel["subgoals"], method.label, method.colour)
        ax.set_title(panel["title"], fontsize=10)
        ax.legend(loc="lower center", fontsize=8)
    fig.tight_layout()
    return fig
