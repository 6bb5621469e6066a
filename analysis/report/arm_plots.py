"""3D figures of clamp-passing runs: the pipe, the demonstration and the posterior mode.

The counterparts of :func:`cbnirl.analysis.report.figures.world_figure` and
:func:`cbnirl.analysis.report.world_plots.prediction_figure` for a
:class:`~cbnirl.sim.pipe.world.PipeWorld`, whose states are 6-vector tool poses
(:mod:`cbnirl.sim.tool.space`): the 3D panels draw the clamp centres (the first three
columns); the axis direction shows only at the subgoals, as a short
arrow and the clamp ring about it. Every function returns a new
:class:`matplotlib.figure.Figure` (no pyplot state: nothing to close).
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from cbnirl.analysis.report.figures import part_color  # also selects the Agg backend
from cbnirl.analysis.store.run import Run
from cbnirl.sim.geometry import arc_length
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS
from cbnirl.sim.pipe.world import TOOL_FEATURES, PipeWorld, side_direction
from cbnirl.sim.tool.space import split, unit

PIPE_RINGS = 7  # ring circles drawn along the pipe (ends included)
RING_POINTS = 48  # vertices of one drawn circle
AXIS_ARROW = 0.05  # metres: length of the clamp-axis arrow drawn at a subgoal
# Units of the tool features, for the axis labels (the features mix ratios, metres and radians).
FEATURE_UNITS = {
    "progress": "",
    "distance_from_pipe": "",
    "centre_alignment": " (m)",
    "relative_orientation": " (rad)",
    "collision": " (0/1)",
}
FEATURE_COLORS = {name: f"C{i}" for i, name in enumerate(TOOL_FEATURES)}
TITLE = "Posterior mode: partitions, subgoals and constraint bands"


def circle(centre: np.ndarray, normal: np.ndarray, radius: float, n: int = RING_POINTS):
    """A closed circle ``(n + 1, 3)`` of ``radius`` about ``centre``, normal to ``normal``.

    Parameters
    ----------
    centre : numpy.ndarray
        ``(3,)`` centre of the circle.
    normal : numpy.ndarray
        ``(3,)`` normal of its plane (any length).
    radius : float
        Its radius (metres).
    n : int
        Number of distinct vertices; the first is repeated at the end to close the line.

    Returns
    -------
    numpy.ndarray
        ``(n + 1, 3)`` points on the circle.
    """
    t = unit(np.asarray(normal, float))
    a = side_direction(t)
    b = np.cross(t, a)
    ang = np.linspace(0.0, 2 * np.pi, n + 1)[:, None]
    return np.asarray(centre, float) + radius * (np.cos(ang) * a + np.sin(ang) * b)


def _positions(poses: np.ndarray) -> np.ndarray:
    """Clamp centres ``(n, 3)`` of pose vectors ``(n, 6)`` (or positions ``(n, 3)`` as given)."""
    return np.atleast_2d(np.asarray(poses, float))[:, :3]


def _ring_stations(line: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` centre-line points evenly spread by arc length (ends included)."""
    arc = arc_length(line)
    targets = np.linspace(0.0, arc[-1], count)
    return np.unique(np.clip(np.searchsorted(arc, targets), 0, len(line) - 1))


def _set_equal_box(ax: Axes, points: np.ndarray, pad: float = 0.05) -> np.ndarray:
    """Fit the 3D limits to ``points`` and make one metre as long on every axis.

    Returns the box's extent per axis (metres), which sets the width of the pipe line.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = hi - lo
    # A flat direction (a pipe in a plane, a level approach) would give a degenerate box.
    span = np.maximum(span, 0.15 * span.max())
    mid = 0.5 * (lo + hi)
    half = 0.5 * span * (1 + 2 * pad)
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(2 * half))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        # A short side of the box gets crowded tick labels at the default density.
        axis.set_major_locator(MaxNLocator(4))
    return 2 * half


def _tube_width(fig: Figure, extent: np.ndarray, diameter: float) -> float:
    """Line width (points) that shows the pipe's diameter roughly to scale.

    A 3D line has no width in data units; this scales the pipe's diameter by the box's largest
    extent and the figure's height (the box fills about 70 % of a panel's height at the default
    view), which is close enough to read the clearance against the clamp ring.
    """
    box_points = 0.7 * fig.get_figheight() * 72
    return float(np.clip(diameter / extent.max() * box_points, 2.0, 40.0))


def _draw_pipe(ax: Axes, world: PipeWorld, width: float) -> None:
    """The pipe: a thick translucent grey centre line plus ring circles of its radius."""
    line, tangents = world.pipe.centerline, world.tangents
    ax.plot(*line.T, color="0.55", lw=width, alpha=0.35, solid_capstyle="round", zorder=1)
    ax.plot(*line.T, color="0.35", lw=0.8, zorder=2)
    for i in _ring_stations(line, PIPE_RINGS):
        ax.plot(*circle(line[i], tangents[i], world.pipe.radius).T, color="0.3", lw=0.9)


def _draw_ends(ax: Axes, world: PipeWorld) -> None:
    """Start marker (the clamp's start position) and far-end marker (the goal)."""
    ax.scatter(*world.start_position, marker="o", s=70, color="tab:green", depthshade=False)
    ax.scatter(*world.pipe.centerline[-1], marker="*", s=180, color="tab:red", depthshade=False)


def _draw_subgoal(ax: Axes, pose: np.ndarray, label: str, color, weight: float) -> None:
    """A numbered subgoal: a disc at the clamp centre, its axis arrow and the clamp ring."""
    p, u = split(np.asarray(pose, float)[None], weight)
    p, u = p[0], u[0]
    ax.plot(*circle(p, u, CLAMP_RADIUS).T, color=color, lw=1.2, ls=":")
    ax.quiver(*p, *(AXIS_ARROW * u), color=color, lw=1.5, arrow_length_ratio=0.3)
    ax.scatter(*p, s=170, facecolors=(1, 1, 1, 0.75), edgecolors=[color], lw=2.2, depthshade=False)
    ax.text(*p, label, ha="center", va="center", fontsize=8, weight="bold", zorder=10)


def _runs(assignment: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal stretches ``(part, first, stop)`` of consecutive observations in one partition."""
    a = np.asarray(assignment, int)
    if len(a) == 0:
        return []
    cuts = np.flatnonzero(np.diff(a)) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [len(a)]])
    return [(int(a[s]), int(s), int(e)) for s, e in zip(starts, stops, strict=True)]


def _partition_handles(run: Run) -> list[Patch]:
    """Legend patches of the mode's partitions (as in the 2D world figure)."""
    out = []
    for j, (_, row) in enumerate(run.result.mode.partitions):
        band = " + band" if run.layout.features[row].any() else ", no constraint"
        out.append(Patch(color=part_color(j), label=f"partition {j + 1}{band}"))
    return out


def _end_handles() -> list[Line2D]:
    return [
        Line2D([], [], marker="o", ls="", color="tab:green", label="start"),
        Line2D([], [], marker="*", ls="", ms=10, color="tab:red", label="far end (goal)"),
    ]


def _world_panel(fig: Figure, ax: Axes, run: Run) -> None:
    """The 3D panel of :func:`pipe_world_figure`."""
    world, p = run.world, run.problem
    demo = _positions(run.demo_path)
    path = _positions(p.states[run.visited])
    subgoal_poses = p.states[p.subgoals[[g for g, _ in run.result.mode.partitions]]]
    line = world.pipe.centerline
    rings = [circle(c, t, world.pipe.radius) for c, t in zip(line, world.tangents, strict=True)]
    extent = _set_equal_box(ax, np.vstack([demo, path, *rings, world.start_position[None]]))
    _draw_pipe(ax, world, _tube_width(fig, extent, 2 * world.pipe.radius))
    _draw_ends(ax, world)
    ax.plot(*demo.T, "--", color="0.3", lw=1.2)
    assignment = run.result.mode.assignment
    segments = np.stack([path[:-1], path[1:]], axis=1)
    colors = [part_color(int(part)) for part in assignment]
    ax.add_collection3d(Line3DCollection(segments, colors=colors, linewidths=2.4))
    ax.scatter(*path[:-1].T, s=9, c=colors, edgecolors="black", linewidths=0.3, depthshade=False)
    for j, pose in enumerate(subgoal_poses):
        _draw_subgoal(ax, pose, str(j + 1), part_color(j), world.weight)
    handles = [Line2D([], [], ls="--", color="0.3", label="demonstration"), *_end_handles()]
    handles += [Line2D([], [], color="0.55", lw=6, alpha=0.5, label="pipe")]
    ax.legend(handles=handles + _partition_handles(run), loc="upper left", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("Clamp centres: demonstration and projection by mode partition", fontsize=10)


def _feature_panel(ax: Axes, run: Run) -> None:
    """The right panel of :func:`pipe_world_figure`: features along the projected path."""
    p, lay = run.problem, run.layout
    values = p.features[run.visited]
    x = np.arange(len(run.visited))
    stretches = _runs(run.result.mode.assignment)
    for part, first, stop in stretches:
        # Observation i is the move visited[i] -> visited[i + 1]: it covers [i, i + 1].
        ax.axvspan(first, stop, color=part_color(part), alpha=0.12, lw=0, zorder=0)
    for k, name in enumerate(p.feature_names):
        color = FEATURE_COLORS.get(name, f"C{k}")
        label = name + FEATURE_UNITS.get(name, "")
        ax.plot(x, values[:, k], color=color, lw=1.4, zorder=3, label=label)
    for j, (g, row) in enumerate(run.result.mode.partitions):
        grid = int(lay.grid_index[row])
        for c in np.flatnonzero(lay.features[row]):
            name = p.feature_names[int(p.candidate_features[c])]
            mean, zeta = float(p.feature_grid[grid, c]), float(p.zeta[c])
            for part, first, stop in stretches:
                if part == j:
                    ax.fill_between(
                        [first, stop],
                        mean - zeta,
                        mean + zeta,
                        facecolor=FEATURE_COLORS.get(name, "0.5"),
                        edgecolor=part_color(j),
                        alpha=0.3,
                        lw=1.0,
                        zorder=2,
                    )
        # Where the subgoal is first reached along the path.
        at = np.flatnonzero(run.visited == p.subgoals[g])
        if len(at):
            ax.axvline(at[0], color=part_color(j), ls=":", lw=1.2, zorder=1)
            ax.annotate(
                str(j + 1),
                (at[0], 1.0),
                xycoords=("data", "axes fraction"),
                ha="center",
                va="bottom",
                fontsize=8,
                weight="bold",
                color=part_color(j),
            )
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor="0.7", edgecolor="0.3", alpha=0.5, label="band: mean +- zeta"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
    ax.set_xlim(0, max(len(x) - 1, 1))
    # Limits from the features, not the bands: a wide band (collision's zeta can exceed 0.5)
    # would otherwise squash the lines; bands are clipped at the edges instead.
    lo, hi = float(values.min()), float(values.max())
    margin = 0.08 * max(hi - lo, 1e-3)
    ax.set_ylim(lo - margin, hi + margin)
    ax.set_xlabel("visited index along the projected demonstration (shading: mode partition)")
    ax.set_ylabel("feature value")
    ax.set_title("Features along the projection; bands of the constrained partitions", fontsize=10)


def pipe_world_figure(run: Run) -> Figure:
    """The posterior mode of a pipe run: 3D pipe and paths (left), features and bands (right).

    Left: the pipe (a thick grey line about its centre line, with ring circles of its radius),
    the start and far-end markers, the demonstration's clamp centres (dashed), the projected
    visited states with each move coloured by the mode partition that owns it, and the
    numbered subgoals (with their clamp axis and ring), in an equal-aspect box. Right: every
    tool feature along the projected path (x: visited index), the background shaded by mode
    partition, and each constrained partition's band (mean +- zeta of its active features)
    over its stretches; dotted lines mark where each subgoal is first reached.

    Parameters
    ----------
    run : Run
        A fitted run whose world is a :class:`~cbnirl.sim.pipe.world.PipeWorld`.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: the 3D panel, then the feature panel.
    """
    fig = Figure(figsize=(15, 7), layout="constrained")
    left = fig.add_subplot(1, 2, 1, projection="3d")
    right = fig.add_subplot(1, 2, 2)
    _world_panel(fig, left, run)
    _feature_panel(right, run)
    fig.suptitle(TITLE)
    return fig


def pipe_prediction_figure(
    world: PipeWorld,
    states: np.ndarray,
    subgoals: np.ndarray,
    title: str,
    reference: np.ndarray | None = None,
) -> Figure:
    """One 3D panel: the pipe, a predicted clamp path, its subgoals and a reference path.

    Parameters
    ----------
    world : PipeWorld
        The (new) pipe world the prediction ran in.
    states : numpy.ndarray
        ``(T, 6)`` predicted poses (or ``(T, 3)`` clamp centres), start first.
    subgoals : numpy.ndarray
        ``(k, 6)`` subgoal poses (or ``(k, 3)`` centres; axes and rings are drawn for poses),
        numbered in order.
    title : str
        The figure's title.
    reference : numpy.ndarray, optional
        ``(R, 6)`` or ``(R, 3)`` reference path (e.g. the expert's), drawn dashed.

    Returns
    -------
    matplotlib.figure.Figure
        One 3D axes.
    """
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    path = _positions(states)
    goals = np.asarray(subgoals, float)
    goals = goals.reshape(0, 6) if goals.size == 0 else np.atleast_2d(goals)
    line = world.pipe.centerline
    rings = [circle(c, t, world.pipe.radius) for c, t in zip(line, world.tangents, strict=True)]
    cloud = [path, *rings, world.start_position[None]]
    if reference is not None:
        cloud.append(_positions(reference))
    extent = _set_equal_box(ax, np.vstack(cloud))
    _draw_pipe(ax, world, _tube_width(fig, extent, 2 * world.pipe.radius))
    _draw_ends(ax, world)
    handles = [Line2D([], [], color="0.55", lw=6, alpha=0.5, label="pipe"), *_end_handles()]
    if reference is not None:
        ax.plot(*_positions(reference).T, "--", color="tab:blue", lw=1.5)
        handles.append(Line2D([], [], ls="--", color="tab:blue", label="reference"))
    ax.plot(*path.T, "-", color="tab:red", lw=2.0)
    ax.scatter(*path.T, s=6, color="tab:red", depthshade=False)
    handles.append(Line2D([], [], color="tab:red", lw=2, label="prediction"))
    for j, goal in enumerate(goals):
        if goals.shape[1] == 6:
            _draw_subgoal(ax, goal, str(j + 1), part_color(j), world.weight)
        else:
            ax.scatter(*goal, s=170, facecolors="white", edgecolors=[part_color(j)], lw=2.2)
            ax.text(*goal, str(j + 1), ha="center", va="center", fontsize=8, weight="bold")
    if len(goals):
        handles.append(
            Line2D([], [], marker="o", ls="", mfc="white", mec="0.2", ms=10, label="subgoals")
        )
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    return fig
