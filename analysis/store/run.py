"""A fitted run: what it holds, and its directory (config.json, posterior.nc, mode.json,
metrics.json, report.html), written atomically and read back to the same numbers."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from cbnirl.analysis.diagnostics import diagnose, to_datatree
from cbnirl.analysis.errors import RunError
from cbnirl.analysis.store.io import atomic_dir, atomic_write, atomic_write_json
from cbnirl.inference.sampler.fit import FitConfig, FitResult
from cbnirl.inference.sampler.posterior import derived, posterior_mode
from cbnirl.models.layout import ConstraintLayout
from cbnirl.models.problem import Problem
from cbnirl.sim.registry import World, world_from_dict

FORMAT = "cbnirl-run/1"
# posterior.nc's encoding of every numeric data variable (docs/architecture.md, "File formats"):
# zlib after the byte shuffle: lossless, so the file reads back to the same numbers, and the draws
# (small integers in int32) shrink to a fraction of their size.
COMPRESSION = {"zlib": True, "complevel": 4, "shuffle": True}
PROBLEM_DIMS = {
    "states": ["state", "xy"],
    "neighbors": ["state", "action"],
    "features": ["state", "feature"],
    "obs_states": ["obs"],
    "subgoals": ["subgoal"],
    "candidate_features": ["candidate"],
    "feature_grid": ["grid", "candidate"],
    "zeta": ["candidate"],
    "visited": ["visit"],
    "demo_path": ["demo_point", "xy"],
    "layout_table": ["pattern", "grid_column"],
    "layout_features": ["row", "candidate"],
    "layout_grid_index": ["row"],
    "masks": ["row", "state"],
}


@dataclass(frozen=True, eq=False)
class Run:
    """Everything a report needs: the world, the problem, the posterior and the settings."""

    world: World  # of any kind (cbnirl.sim.registry)
    problem: Problem
    demo_path: np.ndarray  # (T, 2) continuous demonstration
    visited: np.ndarray  # (N + 1,) projected state path
    layout: ConstraintLayout
    masks: np.ndarray  # (R, S) band of every Q-table row's constraint
    result: FitResult
    # Everything that made the run: {"world", "problem", "fit", "kernel" (the kernel that ran),
    # "bands"[, "variant_files" (plugins, with their SHA-256)]}
    config: dict[str, Any]
    provenance: dict[str, Any]
    seconds: dict[str, float]


def _constant(run: Run) -> dict[str, np.ndarray]:
    p, lay = run.problem, run.layout
    return {
        "states": p.states,
        "neighbors": p.neighbors,
        "features": p.features,
        "obs_states": p.obs_states,
        "subgoals": p.subgoals,
        "candidate_features": p.candidate_features,
        "feature_grid": p.feature_grid.reshape(len(p.feature_grid), len(p.candidate_features)),
        "zeta": p.zeta,
        "visited": run.visited,
        "demo_path": run.demo_path,
        "layout_table": lay.table,
        "layout_features": lay.features.astype(np.int8),
        "layout_grid_index": lay.grid_index,
        "masks": run.masks.astype(np.int8),
    }


def mode_dict(run: Run) -> dict[str, Any]:
    """The posterior mode in plain terms: subgoal states and where, each constraint's meaning."""
    p, lay, mode = run.problem, run.layout, run.result.mode
    names = [p.feature_names[i] for i in p.candidate_features]
    parts = []
    for j, (g, row) in enumerate(mode.partitions):
        state = int(p.subgoals[g])
        active = [names[k] for k in np.flatnonzero(lay.features[row])]
        grid = int(lay.grid_index[row])
        part = {
            "subgoal_index": int(g),
            "subgoal_state": state,
            "subgoal_position": p.states[state].tolist(),
            "subgoal_features": dict(zip(p.feature_names, p.features[state].tolist(), strict=True)),
            "constraint_row": int(row),
            "constraint": None,
            "observations": np.flatnonzero(mode.assignment == j).tolist(),
        }
        if active:
            part["constraint"] = {
                "features": active,
                "mean": {n: float(p.feature_grid[grid, names.index(n)]) for n in active},
                "zeta": {n: float(p.zeta[names.index(n)]) for n in active},
                "grid_index": grid,
            }
        parts.append(part)
    return {
        "n_subgoals": len(parts),
        "count_probability": mode.count_probability,
        "sequence_probability": mode.sequence_probability,
        "count_distribution": {str(k): v for k, v in mode.count_distribution.items()},
        "partitions": parts,
        "assignment": mode.assignment.tolist(),
    }


def metrics_dict(run: Run, tree: xr.DataTree) -> dict[str, Any]:
    """Diagnostics and headline numbers of a run."""
    d = run.result.derived
    return {
        "diagnostics": diagnose(tree),
        "n_subgoals_mean": float(d.n_subgoals.mean()),
        "n_subgoals_mode": run.result.mode.partitions.__len__(),
        "truncation_hits": float(np.mean(d.n_partitions >= run.result.config.num_slots)),
        "log_joint_mean": float(run.result.log_joint.mean()),
        "seconds": run.seconds,
    }


def run_tree(run: Run) -> xr.DataTree:
    """The run as the ArviZ DataTree that ``posterior.nc`` stores."""
    p = run.problem
    attrs = {
        "format": FORMAT,
        "config": json.dumps(run.config),
        "provenance": json.dumps(run.provenance),
        "feature_names": json.dumps(list(p.feature_names)),
        "layout_family": run.layout.family,
        "start": int(p.start),
        "goal": int(p.goal),
        "gamma": float(p.gamma),
        "p_success": float(p.p_success),
        "seconds": json.dumps(run.seconds),
    }
    return to_datatree(run.result, _constant(run), {"actions": p.obs_actions}, PROBLEM_DIMS, attrs)


def netcdf_encoding(tree: xr.DataTree) -> dict[str, dict[str, dict[str, Any]]]:
    """The ``encoding`` of ``tree.to_netcdf``: :data:`COMPRESSION` on every numeric, non-scalar
    data variable of every group (HDF5 filters do not apply to scalars or strings)."""
    out = {}
    for node in tree.subtree:
        names = [k for k, v in node.data_vars.items() if v.ndim > 0 and v.dtype.kind in "biuf"]
        if names:
            out[node.path] = {name: dict(COMPRESSION) for name in names}
    return out


def save_run(run: Run, out: str | Path, force: bool = False, report=None) -> Path:
    """Write the run directory as a whole (a temporary folder renamed into place).

    ``report(run, tree, folder)`` (optional) writes ``report.html`` and its figures.
    """
    tree = run_tree(run)
    with atomic_dir(out, force=force) as tmp:
        atomic_write_json(tmp / "config.json", {**run.config, "provenance": run.provenance})
        atomic_write(
            tmp / "posterior.nc",
            lambda path: tree.to_netcdf(path, engine="h5netcdf", encoding=netcdf_encoding(tree)),
        )
        atomic_write_json(tmp / "mode.json", mode_dict(run))
        atomic_write_json(tmp / "metrics.json", metrics_dict(run, tree))
        if report is not None:
            report(run, tree, tmp)
    return Path(out)


def world_from_config(data: dict[str, Any]) -> World:
    """The world of a run's config (its ``to_dict``), of whichever kind its ``"type"`` names:
    2D, pipe or pegboard (:func:`cbnirl.sim.registry.world_from_dict`)."""
    return world_from_dict(data, "run config")


def _const(tree: xr.DataTree, name: str) -> np.ndarray:
    return np.asarray(tree["constant_data"][name].values)


def load_run(path: str | Path) -> tuple[Run, xr.DataTree]:
    """Read a run directory back (same numbers as when it was written).

    Raises
    ------
    RunError
        If the folder is not a complete cbnirl run.
    """
    path = Path(path)
    for name in ("config.json", "posterior.nc"):
        if not (path / name).is_file():
            raise RunError(f"{path}: not a cbnirl run directory ({name} missing)")
    try:
        tree = xr.open_datatree(path / "posterior.nc", engine="h5netcdf").load()
    except (OSError, ValueError) as exc:
        raise RunError(f"{path / 'posterior.nc'}: unreadable posterior file ({exc})") from None
    if tree.attrs.get("format") != FORMAT:
        raise RunError(
            f"{path / 'posterior.nc'}: not a cbnirl posterior (format {FORMAT} expected)"
        )
    try:
        return _rebuild(tree), tree
    except (KeyError, ValueError) as exc:
        raise RunError(f"{path / 'posterior.nc'}: incomplete posterior file ({exc})") from None


def _rebuild(tree: xr.DataTree) -> Run:
    config = json.loads(tree.attrs["config"])
    names = tuple(json.loads(tree.attrs["feature_names"]))
    problem = Problem(
        states=_const(tree, "states"),
        neighbors=_const(tree, "neighbors"),
        features=_const(tree, "features"),
        feature_names=names,
        start=int(tree.attrs["start"]),
        goal=int(tree.attrs["goal"]),
        obs_states=_const(tree, "obs_states"),
        obs_actions=np.asarray(tree["observed_data"]["actions"].values),
        subgoals=_const(tree, "subgoals"),
        candidate_features=_const(tree, "candidate_features"),
        feature_grid=_const(tree, "feature_grid"),
        zeta=_const(tree, "zeta"),
        gamma=float(tree.attrs["gamma"]),
        p_success=float(tree.attrs["p_success"]),
    )
    table = _const(tree, "layout_table")
    layout = ConstraintLayout(
        tree.attrs["layout_family"],
        int(table.shape[0]).bit_length() - 1,
        table,
        _const(tree, "layout_features").astype(bool),
        _const(tree, "layout_grid_index"),
    )
    post = tree["posterior"]
    samples = {k: np.asarray(post[k].values) for k in ("z", "g", "c", "m") if k in post}
    d = derived(samples, table)
    fit_cfg = FitConfig(**config["fit"])
    result = FitResult(
        samples,
        np.asarray(post["log_joint"].values),
        d,
        posterior_mode(d),
        fit_cfg,
        table,
        float(json.loads(tree.attrs["seconds"]).get("sampling", 0.0)),
        config.get("kernel", "fast"),  # a config that names no kernel: the fast one ran
    )
    return Run(
        world=world_from_config(config["world"]),
        problem=problem,
        demo_path=_const(tree, "demo_path"),
        visited=_const(tree, "visited"),
        layout=layout,
        masks=_const(tree, "masks").astype(bool),
        result=result,
        config=config,
        provenance=json.loads(tree.attrs["provenance"]),
        seconds=json.loads(tree.attrs["seconds"]),
    )
