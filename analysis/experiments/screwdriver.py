"""The screwdriver-insertion experiment (paper Sec. 4-5, Fig. 5 left) as sweep tasks.

Training (:func:`peg_fit`): CBN-IRL or BN-IRL on the expert demonstration of a pegboard, with the
clamp task's sampler settings (eta 0.001, K = 10, parallel tempering 1, 0.5, 0.25, 0.1) but
alpha 100, at which the screwdriver's results are reported (the clamp's alpha is
``cbnirl.analysis.jobs.arm_fit.ARM_ALPHA``), and the insertion task's tool roadmap
(:func:`~cbnirl.sim.peg.world.peg_roadmap_config`).
Testing (:func:`peg_test`): from initial tool poses on a (new) pegboard, every learned task is
replayed as :func:`~cbnirl.inference.replay.tool.predict_pipe` replays it, and scored by
:func:`peg_metrics`. Plain JSON-able arguments in, a JSON-able dict out, everything seeded; the
paper_repro script only lists tasks and summarises their results.

The figure (:func:`screwdriver_figure`, 3D): the training board with the demonstration and each
method's subgoals, and the test board with a few replays of each method. Paths are drawn as tip
positions; the shaft is drawn at the start and end of each path (a line
:data:`~cbnirl.sim.peg.screwdriver.SHAFT_LENGTH` back from the tip). It returns a new
:class:`matplotlib.figure.Figure` (no pyplot state).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from cbnirl.analysis.jobs.arm_fit import ARM_BETAS, ARM_ETA, ARM_TRUNCATION
from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.methods import PEG_METHODS, peg_method
from cbnirl.analysis.report.figures import part_color  # also selects the Agg backend
from cbnirl.analysis.store.io import file_sha256
from cbnirl.analysis.store.run import Run, mode_dict
from cbnirl.inference.problem import ProblemConfig
from cbnirl.inference.replay.predict import PredictConfig, Prediction, leg_counts, legs_to_dicts
from cbnirl.inference.replay.task import LearnedTask, task_from_dict, task_from_mode, task_to_dict
from cbnirl.inference.replay.tool import constraint_violations, lazy_rollout
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.inference.tool_problem import arm_problem_config
from cbnirl.sim.peg.board import Pegboard, load_pegboard
from cbnirl.sim.peg.demo import expert_peg_demo
from cbnirl.sim.peg.screwdriver import SHAFT_LENGTH
from cbnirl.sim.peg.world import EDGE_STEP, INSERT_DEPTH, PegWorld, peg_roadmap_config, peg_world
from cbnirl.sim.tool.roadmap import build_tool_roadmap
from cbnirl.sim.tool.space import interpolate, split

# Success asks the tool to stay co-axial once its tip is in the hole: the axis within this
# angle of the hole's (about 8.6 degrees; at the insertion depth the walls alone allow up to 36,
# tilting across a side) and the tip within the hole's half-side of its axis.
COAXIAL_ANGLE = 0.15
DEPTH_TOLERANCE = 0.003  # metres short of the insertion depth that still count as inserted
# The replayed task: each partition's subgoal under its own constraint, entered freely where the
# demonstration entered the band late (cbnirl.inference.replay.task.task_from_mode; the paper's
# "we hold z_i until reaching g_zi"). The default rule, "majority", gives a leg the constraint
# most of its stretch of demonstration had: the co-axial partition owns the insertion, but the
# approach before it is the larger part of that stretch, so no leg would keep the constraint.
LEG_RULE = "own+entry"


def peg_problem_config(n_states: int = 5000, seed: int = 0) -> ProblemConfig:
    """The problem settings of the insertion task: the clamp task's, on the peg roadmap."""
    return arm_problem_config(roadmap=peg_roadmap_config(n_states=n_states, seed=seed))


def fit_peg(board: str, fit_cfg: FitConfig, n_states: int = 5000, progress: bool = False) -> Run:
    """Fit ``fit_cfg.method`` on the expert demonstration of ``board`` (default start)."""
    world = peg_world(load_pegboard(board))
    cfg = peg_problem_config(n_states, fit_cfg.seed)
    return fit_world(world, expert_peg_demo(world), cfg, fit_cfg, progress=progress)


def peg_fit(
    method: str, board: str = "train", seed: int = 0, n_states: int = 5000, chains: int = 4,
    warmup: int = 500, samples: int = 3000, truncation: int = ARM_TRUNCATION, eta: float = ARM_ETA,
    alpha: float = 100.0, tempering: list[float] | None = None, leg_rule: str = LEG_RULE,
) -> dict[str, Any]:  # fmt: skip
    """Training task: fit one method; the learned task (legs by ``leg_rule``, see
    :func:`~cbnirl.inference.replay.task.task_from_mode`), the posterior mode, the demonstration.
    ``tempering`` None: the clamp's (:data:`~cbnirl.analysis.jobs.arm_fit.ARM_BETAS`)."""
    betas = ARM_BETAS if tempering is None else tuple(tempering)
    fit_cfg = FitConfig(
        method=method, alpha=alpha, eta=eta, num_slots=truncation, chains=chains,
        warmup=warmup, samples=samples, seed=seed, tempering=betas or None,
    )  # fmt: skip
    t0 = time.perf_counter()
    run = fit_peg(board, fit_cfg, n_states)
    mode = mode_dict(run)
    for part in mode["partitions"]:
        part.pop("observations")  # the assignment below says the same
    p = run.problem
    return {
        "method": method,
        "n_subgoals": mode["n_subgoals"],
        "count_distribution": mode["count_distribution"],
        "mode": mode,
        "candidate_features": [p.feature_names[i] for i in p.candidate_features],
        "zeta": np.asarray(p.zeta).tolist(),
        "leg_rule": leg_rule,
        "task": task_to_dict(task_from_mode(p, run.layout, run.result.mode, leg_rule)),
        "demo": run.demo_path.tolist(),
        "projection": p.states[run.visited].tolist(),
        "seconds": {**run.seconds, "total": time.perf_counter() - t0},
    }


def densify(states: np.ndarray, weight: float, step: float = EDGE_STEP) -> np.ndarray:
    """A path of poses ``(T, 6)`` with every move interpolated every ``step`` (pose metric)."""
    out = [states[:1]]
    for a, b in zip(states[:-1], states[1:], strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        if n > 1:
            out.append(interpolate(a[None], b[None], n - 1, weight)[0])
        out.append(b[None])
    return np.vstack(out)


def peg_metrics(world: PegWorld, task: LearnedTask, pred: Prediction) -> dict[str, Any]:
    """Success and its parts: inserted to depth, no contact, co-axial inside the hole.

    Co-axiality is measured on the densely interpolated path, from the first pose whose tip is
    below the hole's mouth (the board's top surface) to the end; a path that never gets there
    is not inserted.
    """
    states = pred.roadmap.states[pred.visited]
    dense = densify(states, world.weight)
    tips = split(dense, world.weight)[0]
    depth = world.tip_depth(tips)
    geo = world.features(dense, collision=np.zeros(len(dense), bool))
    below = np.flatnonzero(depth > 0.0)
    inside = slice(int(below[0]) if below.size else len(dense), None)
    max_align = float(geo[inside, 2].max(initial=0.0))
    max_orient = float(geo[inside, 3].max(initial=0.0))
    half = 0.5 * world.board.hole_size
    coaxial = bool(max_align < half and max_orient < COAXIAL_ANGLE)
    inserted = bool(depth[-1] >= INSERT_DEPTH - DEPTH_TOLERANCE and geo[-1, 2] < half)
    return {
        "steps": int(len(pred.visited) - 1),
        "reached_goal": bool(pred.reached_goal),
        "inserted": inserted,
        "final_depth": float(depth[-1]),
        "collisions": int(pred.collisions),
        "entered_hole": bool(below.size),
        "coaxial": coaxial,
        "max_centre_alignment_in_hole": max_align,
        "max_relative_orientation_in_hole": max_orient,
        "constraint_violations": constraint_violations(task, pred),
        "success": bool(inserted and coaxial and pred.collisions == 0),
        "n_subgoals": len(task.partitions),
        **leg_counts(pred),
    }


def replay_on_roadmap(
    tasks: dict[str, LearnedTask], world: PegWorld, cfg: PredictConfig
) -> dict[str, tuple[Prediction, dict[str, Any]]]:
    """Each task replayed on one roadmap of ``world``: what
    :func:`~cbnirl.inference.replay.tool.predict_pipe` does (a roadmap seeded by ``cfg.seed``,
    then the lazy rollout), with the roadmap built once for all tasks."""
    cfg.validate()
    t0 = time.perf_counter()
    roadmap = build_tool_roadmap(
        world, dataclasses.replace(cfg.roadmap, seed=cfg.seed), progress=False
    )
    built = time.perf_counter() - t0
    out = {}
    for label, task in tasks.items():
        pred, repaired = lazy_rollout(task, world, roadmap, cfg)
        seconds = {"roadmap": built, **pred.seconds, "repaired_edges": repaired}
        pred = pred._replace(seconds=seconds)
        out[label] = (pred, peg_metrics(world, task, pred))
    return out


def peg_test(
    board: str, poses: list[list[float]], first_index: int, tasks_file: str, tasks_sha256: str,
    seed: int = 0, n_states: int = 5000, keep_paths: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Testing task: replay every learned task from each initial pose on ``board``.

    ``poses`` are ``[x, y, z, ux, uy, uz]`` (tip, axis); pose ``i`` of the list is pose
    ``first_index + i`` of the experiment, and its roadmap is seeded ``seed + first_index + i``.
    ``tasks_file`` holds ``{label: task dict}``; its digest must match ``tasks_sha256``.
    ``keep_paths`` adds each trajectory (visited poses) for figures.
    """
    if file_sha256(tasks_file) != tasks_sha256:
        raise ValueError(f"{tasks_file}: changed since the sweep was planned (digest differs)")
    tasks = {k: task_from_dict(v) for k, v in json.loads(Path(tasks_file).read_text()).items()}
    pegboard = load_pegboard(board)
    rows = []
    for i, pose in enumerate(poses):
        index = first_index + i
        world = peg_world(pegboard, np.asarray(pose, float))
        rm_cfg = peg_roadmap_config(n_states=n_states)
        cfg = PredictConfig(seed=seed + index, roadmap=rm_cfg)
        for label, (pred, metrics) in replay_on_roadmap(tasks, world, cfg).items():
            row = {"pose": index, "method": label, **metrics, "seconds": pred.seconds}
            if keep_paths:
                row["path"] = pred.positions.tolist()
                row["legs"] = legs_to_dicts(pred)
            rows.append(row)
    return {"board": board, "rows": rows}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per method: successes and why the others failed, and the co-axiality reached."""
    out = {}
    for method in sorted({r["method"] for r in rows}):
        mine = [r for r in rows if r["method"] == method]
        orient = np.asarray([r["max_relative_orientation_in_hole"] for r in mine])
        out[method] = {
            "poses": len(mine),
            "successes": sum(r["success"] for r in mine),
            "inserted": sum(r["inserted"] for r in mine),
            "collision_free": sum(r["collisions"] == 0 for r in mine),
            "coaxial": sum(r["coaxial"] and r["entered_hole"] for r in mine),
            "median_max_relative_orientation_in_hole": float(np.median(orient)),
            "median_max_centre_alignment_in_hole": float(
                np.median([r["max_centre_alignment_in_hole"] for r in mine])
            ),
            "relaxed_legs": sum(r["relaxed_legs"] for r in mine),
            "dropped_constraints": sum(r["dropped_constraints"] for r in mine),
        }
    return out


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
