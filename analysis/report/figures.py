"""The figures of the posterior report: traces, rank plots, the subgoal count, the co-assignment
matrix and the world with the posterior mode's partitions.

Every function takes a :class:`~cbnirl.analysis.store.run.Run` and returns a new
:class:`matplotlib.figure.Figure` (no pyplot state: nothing to close).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from scipy.stats import rankdata

from cbnirl.analysis.report.world_plots import draw_world  # also selects the Agg backend
from cbnirl.analysis.store.run import Run
from cbnirl.inference.sampler.posterior import coassignment
from cbnirl.sim.tool.world import ToolWorld

TRACED = (("n_subgoals", "number of subgoals"), ("log_joint", "log joint"))


def chain_color(chain: int) -> tuple:
    """The colour of a chain (tab10, cycling)."""
    from matplotlib import colormaps

    return colormaps["tab10"](chain % 10)


def part_color(part: int) -> tuple:
    """The colour of the mode's partition ``part`` (Dark2 then Set1, cycling)."""
    from matplotlib import colormaps

    palette = list(colormaps["Dark2"].colors) + list(colormaps["Set1"].colors)
    return palette[part % len(palette)]


def traced(run: Run) -> dict[str, np.ndarray]:
    """The traced quantities, each ``(chain, draw)``."""
    return {"n_subgoals": run.result.derived.n_subgoals, "log_joint": run.result.log_joint}


def trace_figure(run: Run) -> Figure:
    """Trace of the number of subgoals and of the log joint, one colour per chain."""
    fig = Figure(figsize=(9, 5), layout="constrained")
    axes = fig.subplots(len(TRACED), 1, sharex=True)
    values = traced(run)
    for ax, (name, label) in zip(axes, TRACED, strict=True):
        x = values[name]
        for c in range(x.shape[0]):
            step = "steps-mid" if name == "n_subgoals" else "default"
            ax.plot(x[c], color=chain_color(c), lw=0.8, alpha=0.8, drawstyle=step, label=f"{c}")
        ax.set_ylabel(label)
        if name == "n_subgoals":
            ax.yaxis.get_major_locator().set_params(integer=True)
    axes[-1].set_xlabel("draw (after warm-up)")
    axes[0].legend(
        title="chain", loc="upper right", fontsize=7, ncols=min(values["log_joint"].shape[0], 8)
    )
    fig.suptitle("Trace plots")
    return fig


def rank_bins(draws: int) -> int:
    """Number of rank-histogram bins: twice Sturges' rule, as ArviZ's legacy ``plot_rank``."""
    return max(2, min(2 * (math.ceil(math.log2(max(draws, 1))) + 1), 40))


def chain_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks of ``(chain, draw)`` values pooled over all chains (ties get their average rank)."""
    return rankdata(x.ravel(), method="average").reshape(x.shape)


def _rank_panel(ax, x: np.ndarray, label: str) -> None:
    chains, draws = x.shape
    ranks = chain_ranks(x)
    edges = np.linspace(0.5, x.size + 0.5, rank_bins(draws) + 1)
    counts = np.stack([np.histogram(ranks[c], bins=edges)[0] for c in range(chains)])
    gap = 1.1 * max(int(counts.max()), 1)
    expected = draws / (len(edges) - 1)
    for c in range(chains):
        ax.bar(
            edges[:-1],
            counts[c],
            width=np.diff(edges),
            bottom=c * gap,
            align="edge",
            color=chain_color(c),
            edgecolor="white",
            lw=0.3,
            alpha=0.85,
        )
        ax.axhline(c * gap + expected, color="black", ls="--", lw=0.8)
    ax.set_yticks([c * gap + expected for c in range(chains)], [str(c) for c in range(chains)])
    ax.set_ylabel("chain")
    ax.set_xlabel("rank (all chains pooled)")
    ax.set_title(label)


def rank_figure(run: Run) -> Figure:
    """Rank plots: for each chain a histogram of its draws' ranks among all chains' draws.

    The classic ArviZ rank plot (Vehtari et al. 2021): a mixed chain's histogram is flat (dashed
    line: the uniform expectation). Drawn here with NumPy and SciPy: ``arviz_plots.plot_rank``
    draws ECDF differences instead, styled its own way.
    """
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    axes = fig.subplots(1, len(TRACED))
    values = traced(run)
    for ax, (name, label) in zip(axes, TRACED, strict=True):
        _rank_panel(ax, values[name], label)
    one = values["log_joint"].shape[0] == 1
    fig.suptitle("Rank plots" + (" (one chain: nothing to compare)" if one else ""))
    return fig


def subgoal_count_figure(run: Run) -> Figure:
    """Posterior of the number of subgoals, the mode's count highlighted."""
    dist = run.result.mode.count_distribution
    best = len(run.result.mode.partitions)
    ks = sorted(dist)
    fig = Figure(figsize=(6, 3.5), layout="constrained")
    ax = fig.subplots()
    colors = ["tab:orange" if k == best else "0.65" for k in ks]
    bars = ax.bar(ks, [dist[k] for k in ks], color=colors, edgecolor="black", lw=0.5)
    ax.bar_label(bars, labels=[f"{dist[k]:.2g}" for k in ks], fontsize=8, padding=2)
    ax.set_xticks(ks)
    ax.set_xlabel("number of subgoals")
    ax.set_ylabel("posterior probability")
    ax.set_ylim(0, 1.12 * max(dist.values()))
    ax.legend(handles=[Patch(color="tab:orange", label=f"mode ({best})")], loc="upper right")
    ax.set_title("Posterior over the number of subgoals")
    return fig


def coassignment_figure(run: Run) -> Figure:
    """``P(z_i = z_j)`` over all draws, observations in time order; strips: mode partitions."""
    same = coassignment(run.result.samples)
    fig = Figure(figsize=(5.8, 5.2), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(same, vmin=0, vmax=1, cmap="viridis", interpolation="nearest", origin="upper")
    colors = np.array([part_color(int(p)) for p in run.result.mode.assignment])
    top = ax.inset_axes((0, 1.01, 1, 0.035), sharex=ax)
    top.imshow(colors[None], aspect="auto", interpolation="nearest")
    side = ax.inset_axes((-0.045, 0, 0.035, 1), sharey=ax)
    side.imshow(colors[:, None], aspect="auto", interpolation="nearest")
    for strip in (top, side):
        strip.set_axis_off()
    ax.set_xlabel("observation j (time order)")
    ax.tick_params(axis="y", pad=16)
    ax.set_ylabel("observation i (time order)")
    ax.set_title("Co-assignment P(z_i = z_j); strips: mode partition", pad=18)
    fig.colorbar(im, ax=ax, shrink=0.85, label="probability")
    return fig


def _draw_bands(ax, run: Run) -> None:
    """States of each mode partition's constraint band, in the partition's colour."""
    states = run.problem.states
    for j, (_, row) in enumerate(run.result.mode.partitions):
        if run.layout.features[row].any():
            band = states[run.masks[row]]
            ax.scatter(*band.T, s=5, color=part_color(j), alpha=0.18, lw=0, zorder=1)


def _draw_projection(ax, run: Run) -> None:
    """The projected path, observation i's move coloured by its mode partition."""
    path = run.problem.states[run.visited]
    for i, part in enumerate(run.result.mode.assignment):
        ax.plot(
            *path[i : i + 2].T,
            "-",
            color=part_color(int(part)),
            lw=2.4,
            zorder=5,
            solid_capstyle="round",
        )
    ax.scatter(
        *path[:-1].T,
        s=9,
        c=[part_color(int(p)) for p in run.result.mode.assignment],
        edgecolors="black",
        linewidths=0.3,
        zorder=6,
    )


def _draw_subgoals(ax, run: Run) -> None:
    """Each mode subgoal as a numbered disc."""
    p = run.problem
    for j, (g, _) in enumerate(run.result.mode.partitions):
        x, y = p.states[p.subgoals[g]]
        ax.plot(x, y, "o", ms=16, mfc=(1, 1, 1, 0.7), mec=part_color(j), mew=2.5, zorder=8)
        ax.text(x, y, str(j + 1), ha="center", va="center", fontsize=9, weight="bold", zorder=9)


def world_figure(run: Run) -> Figure:
    """Walls, demonstration, projection by mode partition, numbered subgoals, constraint bands.

    A tool-pose run (pipe or pegboard) gets its 3D counterpart,
    :func:`cbnirl.analysis.report.arm_plots.pipe_world_figure`.
    """
    if isinstance(run.world, ToolWorld):
        # Imported here: arm_plots imports this module (part_color).
        from cbnirl.analysis.report.arm_plots import pipe_world_figure

        return pipe_world_figure(run)
    fig = Figure(figsize=(7.5, 7), layout="constrained")
    ax = fig.subplots()
    ax.scatter(*run.problem.states.T, s=0.6, color="0.82", lw=0, zorder=0)
    _draw_bands(ax, run)
    draw_world(ax, run.world)
    ax.plot(*run.demo_path.T, "--", color="0.3", lw=1.2, zorder=4)
    _draw_projection(ax, run)
    _draw_subgoals(ax, run)
    handles = [
        Line2D([], [], ls="--", color="0.3", label="demonstration"),
        Line2D([], [], marker="o", ls="", color="tab:green", label="start"),
        Line2D([], [], marker="*", ls="", ms=10, color="tab:red", label="goal"),
    ]
    for j, (_, row) in enumerate(run.result.mode.partitions):
        band = " + band" if run.layout.features[row].any() else ", no constraint"
        handles.append(Patch(color=part_color(j), label=f"partition {j + 1}{band}"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
    ax.set_title("Posterior mode: partitions, subgoals and constraint bands")
    return fig


FIGURES = {
    "trace": (trace_figure, "Trace plots of the number of subgoals and the log joint, per chain."),
    "rank": (rank_figure, "Rank plots (pooled ranks, one histogram per chain; flat is good)."),
    "n_subgoals": (subgoal_count_figure, "Posterior over the number of subgoals."),
    "coassignment": (
        coassignment_figure,
        "Co-assignment P(z_i = z_j); colour strips: mode partition.",
    ),
    "world": (world_figure, "The world with the posterior mode's partitions and bands."),
}
