"""The precomputation job: world -> roadmap -> projected demonstration -> Q* tables, summarised."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np

from cbnirl.analysis.report.world_plots import draw_demo, draw_roadmap, draw_world
from cbnirl.analysis.store.io import atomic_dir, atomic_savefig, atomic_write, atomic_write_json
from cbnirl.analysis.store.provenance import provenance
from cbnirl.inference.problem import Prepared, ProblemConfig, prepare
from cbnirl.models.qtables import QTables, precompute_qtables
from cbnirl.sim.geometry import nearest_on_segments, polyline_segments
from cbnirl.sim.plane.worlds import World


class Precomputed(NamedTuple):
    """A prepared problem with its Q* tables and a JSON-ready summary."""

    prepared: Prepared
    qtables: QTables
    summary: dict[str, Any]


def _deviation(prepared: Prepared) -> np.ndarray:
    visited = prepared.roadmap.states[prepared.demo.visited]
    return nearest_on_segments(visited, polyline_segments(prepared.demo.path)).distance


def summarise(prepared: Prepared, qt: QTables) -> dict[str, Any]:
    """Numbers a user checks before fitting: roadmap, projection, constraints, Q* cost."""
    rm, demo, pr = prepared.roadmap, prepared.demo, prepared.problem
    n_states, n_actions = rm.neighbors.shape
    solves = int(qt.q_obs.shape[0] * qt.q_obs.shape[1])
    dev = _deviation(prepared)
    backups = None
    if qt.solver == "vi":
        backups = float(np.sum(qt.iterations)) * qt.q_obs.shape[1] * n_states * n_actions
    return {
        "world": {"name": prepared.world.name, "type": prepared.world.kind},
        "roadmap": {
            "states": int(n_states),
            "actions": int(n_actions),
            "boundary_states": int(rm.collision.sum()),
            "seconds": prepared.seconds["roadmap"],
        },
        "demonstration": {
            "points": int(len(demo.path)),
            "observations": int(len(demo.states)),
            "subgoal_candidates": int(len(pr.subgoals)),
            "max_deviation": float(dev.max()),
            "mean_deviation": float(dev.mean()),
            "corridor_radius": float(demo.radius),
            "seconds": prepared.seconds["projection"],
        },
        "constraints": {
            "features": list(pr.feature_names),
            "candidates": [pr.feature_names[i] for i in pr.candidate_features],
            "zeta": pr.zeta.tolist(),
            "grid_size": int(len(pr.feature_grid)),
            **prepared.bands,
        },
        "qstar": {
            "solver": qt.solver,
            "constraints": int(qt.q_obs.shape[0]),
            "subgoals": int(qt.q_obs.shape[1]),
            "solves": solves,
            "seconds": float(qt.seconds),
            "solves_per_second": solves / max(qt.seconds, 1e-12),
            "iterations": qt.iterations.tolist(),
            "backups_per_second": None if backups is None else backups / max(qt.seconds, 1e-12),
        },
    }


def run_precompute(
    world: World,
    demo_path: np.ndarray | None = None,
    config: ProblemConfig | None = None,
    solver: str = "auto",
    progress: bool = True,
) -> Precomputed:
    """Prepare the problem of ``world`` and precompute every Q* table the model needs."""
    prepared = prepare(world, demo_path, config, progress=progress)
    qt = precompute_qtables(prepared.problem, solver=solver, progress=progress)
    summary = summarise(prepared, qt)
    summary["provenance"] = provenance(
        {"world": world.to_dict(), "problem": prepared.config.to_dict(), "solver": solver},
        prepared.config.seed,
    )
    return Precomputed(prepared, qt, summary)


def overview_figure(result: Precomputed) -> plt.Figure:
    """Left: roadmap, demonstration and projection. Right: a constraint band and its V*."""
    prep, qt = result.prepared, result.qtables
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 7))
    draw_world(left, prep.world)
    draw_roadmap(left, prep.roadmap)
    draw_demo(left, prep.roadmap, prep.demo)
    left.set_title(f"{prep.world.name}: roadmap, demonstration, projection")
    left.legend(loc="upper right", fontsize=8)
    c = (qt.masks.shape[0] - 1) // 2 + 1 if qt.masks.shape[0] > 1 else 0
    g = len(qt.subgoals) - 1
    values = qt.values[c, g]
    states = prep.roadmap.states
    draw_world(right, prep.world)
    order = np.argsort(values)
    sc = right.scatter(*states[order].T, c=values[order], s=4, cmap="viridis", zorder=2)
    band = qt.masks[c] if c else np.zeros(len(states), dtype=bool)
    right.scatter(*states[band].T, s=14, facecolors="none", edgecolors="tab:red", lw=0.6, zorder=3)
    right.plot(*states[qt.subgoals[g]], "P", color="white", mec="black", ms=12, zorder=7)
    fig.colorbar(sc, ax=right, shrink=0.8, label="V* (last subgoal)")
    q = result.summary["qstar"]
    cons = result.summary["constraints"]["candidates"] or ["none"]
    right.set_title(
        f"V* of the last subgoal in band {c} of {', '.join(cons)} (red)\n"
        f"Q*: {q['solves']} solves ({q['constraints']} constraints x {q['subgoals']} subgoals) "
        f"in {q['seconds']:.2f} s [{q['solver']}]",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def write_precompute(
    result: Precomputed, out: str | Path, force: bool = False, tables: bool = False
):
    """Write ``summary.json``, ``overview.png`` (and the tables) into ``out`` as a whole."""
    with atomic_dir(out, force=force) as tmp:
        atomic_write_json(tmp / "summary.json", result.summary)
        fig = overview_figure(result)
        atomic_savefig(tmp / "overview.png", fig, dpi=110)
        plt.close(fig)
        if tables:
            qt, pr = result.qtables, result.prepared.problem
            atomic_write(tmp / "qtables.npz", lambda p: _savez(p, qt._asdict()))
            atomic_write(tmp / "problem.npz", lambda p: _savez(p, pr._asdict()))
    return Path(out)


def _savez(path: Path, arrays: dict[str, Any]) -> None:
    """NumPy archive of a NamedTuple's fields; nested NamedTuples are flattened as a_b."""
    flat: dict[str, np.ndarray] = {}
    for key, value in arrays.items():
        if hasattr(value, "_asdict"):
            flat.update({f"{key}_{k}": np.asarray(v) for k, v in value._asdict().items()})
        elif value is not None:
            flat[key] = np.asarray(value)
    with path.open("wb") as fh:
        np.savez(fh, **flat)
