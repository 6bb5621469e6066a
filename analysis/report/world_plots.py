"""Matplotlib figures of worlds, roadmaps, demonstrations and their projections."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from cbnirl.sim.plane.projection import Demonstration  # noqa: E402
from cbnirl.sim.plane.roadmap import Roadmap  # noqa: E402
from cbnirl.sim.plane.worlds import World  # noqa: E402


def draw_world(ax: plt.Axes, world: World) -> None:
    """Walls (with their collision thickness), start, goal and bounds."""
    for wall in world.walls:
        ax.plot(*wall.T, color="black", lw=2.0, solid_capstyle="round", zorder=4)
    ax.plot(*world.start, "o", color="tab:green", ms=9, zorder=6, label="start")
    ax.plot(*world.goal, "*", color="tab:red", ms=14, zorder=6, label="goal")
    x0, y0, x1, y1 = world.bounds
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")


def draw_roadmap(ax: plt.Axes, roadmap: Roadmap, edges: bool = True) -> None:
    """Roadmap states (boundary states in red) and, optionally, its action edges."""
    s, nb = roadmap.states, roadmap.neighbors
    if edges:
        src = np.repeat(np.arange(len(s)), nb.shape[1])
        dst = nb.ravel()
        move = src != dst
        segs = np.stack([s[src[move]], s[dst[move]]], axis=1)
        ax.add_collection(LineCollection(segs, colors="0.8", linewidths=0.2, zorder=1))
    free = ~roadmap.collision
    ax.scatter(*s[free].T, s=1.5, color="0.45", zorder=2, label=f"roadmap ({len(s)} states)")
    ax.scatter(*s[~free].T, s=3, color="tab:red", zorder=2, label="boundary states")


def draw_demo(ax: plt.Axes, roadmap: Roadmap, demo: Demonstration) -> None:
    """The continuous demonstration and its projection onto the roadmap."""
    ax.plot(*demo.path.T, color="tab:blue", lw=2.0, zorder=5, label="demonstration")
    proj = roadmap.states[demo.visited]
    ax.plot(*proj.T, "-o", color="tab:orange", lw=1.2, ms=2.5, zorder=5, label="projection")


def world_figure(
    world: World,
    roadmap: Roadmap | None = None,
    demo: Demonstration | None = None,
    title: str | None = None,
) -> plt.Figure:
    """One panel: world, roadmap, demonstration and projection."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_world(ax, world)
    if roadmap is not None:
        draw_roadmap(ax, roadmap)
        if demo is not None:
            draw_demo(ax, roadmap, demo)
    ax.set_title(title or world.name)
    ax.legend(loc="upper right", fontsize=8, markerscale=2)
    fig.tight_layout()
    return fig


def draw_trajectory(
    ax: plt.Axes, points: np.ndarray, subgoals: np.ndarray | None, label: str, color: str
) -> None:
    """A predicted trajectory and, optionally, the states its subgoals were mapped to."""
    ax.plot(*np.asarray(points).T, "-o", color=color, lw=1.6, ms=2.5, zorder=5, label=label)
    if subgoals is not None and len(subgoals):
        ax.plot(*np.asarray(subgoals).T, "D", color=color, mec="black", ms=8, zorder=7)


def prediction_figure(
    world: World, points: np.ndarray, subgoals: np.ndarray, reference: np.ndarray | None, title
) -> plt.Figure:
    """One panel: the new world, its reference path and the predicted trajectory."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_world(ax, world)
    if reference is not None:
        ax.plot(*reference.T, color="tab:blue", lw=3, alpha=0.4, zorder=3, label="reference")
    draw_trajectory(ax, points, subgoals, "prediction (subgoals: diamonds)", "tab:red")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig
