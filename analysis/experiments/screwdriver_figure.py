"""3D figure of the screwdriver-insertion experiment: the training board with the demonstration
and each method's subgoals, and the test board with a few replays of each method.

Paths are drawn as tip positions; the screwdriver's shaft is drawn at the start and at the end
of each path (a line :data:`~cbnirl.sim.peg.screwdriver.SHAFT_LENGTH` back from the tip). Returns a
new :class:`matplotlib.figure.Figure` (no pyplot state).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from cbnirl.analysis.methods import PEG_METHODS, peg_method
from cbnirl.analysis.report.figures import part_color  # also selects the Agg backend
from cbnirl.sim.peg.board import Pegboard
from cbnirl.sim.peg.screwdriver import SHAFT_LENGTH
from cbnirl.sim.tool.space import split

# Each box's 6 faces as corner indices (corners ordered by the signs of x, y, z, z fastest).
FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def draw_board(ax, board: Pegboard) -> None:
    """The board's boxes as shaded faces and the target hole's axis as a dotted line."""
    centres, halves = board.boxes()
    faces = []
    for c, h in zip(centres, halves, strict=True):
        corners = board.to_world(c + SIGNS * h)
        faces += [corners[list(f)] for f in FACES]
    ax.add_collection3d(
        Poly3DCollection(
            faces, facecolor=(0.8, 0.65, 0.45, 0.3), edgecolor=(0.5, 0.4, 0.3, 0.3), zorder=0
        )
    )
    top, n = board.hole_top(), board.normal
    axis = np.stack([top + 0.12 * n, top - board.thickness * n])
    ax.plot(*axis.T, ":", color="0.3", lw=1, zorder=1)


def draw_shaft(ax, pose: np.ndarray, color: str) -> None:
    """The shaft at a pose: a line from the tip back along the axis."""
    p, u = split(pose[None])
    line = np.stack([p[0], p[0] - SHAFT_LENGTH * u[0]])
    ax.plot(*line.T, color=color, lw=3, alpha=0.5, solid_capstyle="round", zorder=3)


def _equal_box(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max() + 0.02
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half))
    ax.set(zlim=(mid[2] - half, mid[2] + half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_box_aspect((1, 1, 1))


def _train_panel(ax, board: Pegboard, fits: dict[str, dict[str, Any]]) -> None:
    draw_board(ax, board)
    demo = np.asarray(next(iter(fits.values()))["demo"])
    ax.plot(*demo[:, :3].T, color="k", lw=2, label="demonstration", zorder=4)
    draw_shaft(ax, demo[0], "0.4")
    for k, (method, fit) in enumerate(fits.items()):
        color = peg_method(method).colour
        marker, size = ("o", 130) if k == 0 else ("s", 45)  # the second inside the first
        for j, part in enumerate(fit["mode"]["partitions"]):
            x = np.asarray(part["subgoal_position"])
            fill = part_color(j) if part["constraint"] else "none"  # see through to the first
            ax.scatter(*x[:3], s=size, marker=marker, color=fill, edgecolor=color, linewidth=2,
                       depthshade=False, zorder=6 + k)  # fmt: skip
        plural = "s" * (fit["n_subgoals"] != 1)
        label = f"{peg_method(method).label}: {fit['n_subgoals']} subgoal{plural}"
        ax.plot([], [], marker, mfc="none", mec=color, mew=2, ls="", label=label)
    ax.set_title("training board: demonstration, subgoals\n(filled: with a constraint)")
    _equal_box(ax, np.vstack([board.corners(), demo[:, :3]]))
    ax.legend(loc="upper left", fontsize=7)


def _test_panel(ax, board: Pegboard, paths: list[dict[str, Any]], counts: dict[str, str]) -> None:
    draw_board(ax, board)
    points = [board.corners()]
    for method in counts:
        entry = peg_method(method)
        color, style = entry.colour, entry.linestyle
        for row in (r for r in paths if r["method"] == method):
            path = np.asarray(row["path"])
            ax.plot(*path[:, :3].T, style, color=color, lw=1.5, zorder=4)
            draw_shaft(ax, path[0], "0.4")  # the start, shared by the methods
            draw_shaft(ax, path[-1], color)
            points.append(path[:, :3])
        ax.plot([], [], style, color=color, label=f"{entry.label}: {counts[method]} successes")
    ax.plot([], [], color="0.4", lw=3, alpha=0.5, label="shaft at the start")
    ax.set_title(f"test board: {len(paths) // max(len(counts), 1)} replays per method")
    _equal_box(ax, np.vstack(points))
    ax.legend(loc="upper left", fontsize=7)


def _orientation_panel(ax, rows: list[dict[str, Any]], threshold: float) -> None:
    """Each replay's largest tilt from the hole's axis once the tip is in the hole."""
    first = next(iter(PEG_METHODS))  # the registry's first (CBN-IRL) first, the others sorted
    methods = sorted({r["method"] for r in rows}, key=lambda m: m != first)
    for k, method in enumerate(methods):
        color = peg_method(method).colour
        tilt = [r["max_relative_orientation_in_hole"] for r in rows if r["method"] == method]
        jitter = np.linspace(-0.25, 0.25, max(len(tilt), 1))[: len(tilt)]
        ax.scatter(k + jitter, tilt, s=12, color=color, alpha=0.7)
    ax.axhline(threshold, color="tab:red", ls=":", label=f"co-axial limit {threshold} rad")
    ax.set_xticks(range(len(methods)), [peg_method(m).label for m in methods])
    ax.set_ylabel("largest tilt in the hole (rad)")
    ax.set_title("every replay on the test board")
    ax.legend(fontsize=7)


def screwdriver_figure(
    train: Pegboard,
    test: Pegboard,
    fits: dict[str, dict[str, Any]],
    rows: list[dict[str, Any]],
    counts: dict[str, str],
    threshold: float,
) -> Figure:
    """Left: the training board, its demonstration and each method's subgoals. Middle: the test
    board with the replays of ``rows`` whose ``path`` is not None; ``counts`` labels each method
    (e.g. ``"97/100"``). Right: every replay's largest tilt in the hole against ``threshold``."""
    fig = Figure(figsize=(16, 6), layout="constrained")
    grid = fig.add_gridspec(1, 3, width_ratios=(1.2, 1.2, 0.7))
    left = fig.add_subplot(grid[0], projection="3d", computed_zorder=False)
    _train_panel(left, train, fits)
    middle = fig.add_subplot(grid[1], projection="3d", computed_zorder=False)
    _test_panel(middle, test, [r for r in rows if r.get("path") is not None], counts)
    for ax in (left, middle):
        ax.view_init(elev=20, azim=-110)  # both boards' planes and holes in view
    _orientation_panel(fig.add_subplot(grid[2]), rows, threshold)
    return fig
