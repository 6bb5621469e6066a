"""Posterior as an ArviZ ``xarray.DataTree``, and convergence diagnostics of label-invariant
quantities (raw slot labels switch between chains, so their R-hat means nothing)."""

from __future__ import annotations

import warnings
from typing import Any

# numpyro before arviz: with arviz's lazy loading, the other order breaks from_numpyro.
import numpyro  # noqa: F401

# isort: split
import arviz_base as azb
import arviz_stats as azs
import numpy as np
import xarray as xr

from cbnirl.inference.sampler.fit import FitResult

DIAGNOSED = ("n_subgoals", "n_partitions", "log_joint", "obs_subgoal")
DIMS = {
    "z": ["obs"],
    "g": ["slot"],
    "c": ["slot", "switch"],
    "m": ["slot"],
    "obs_subgoal": ["obs"],
    "obs_constraint": ["obs"],
}


def posterior_dict(result: FitResult) -> dict[str, np.ndarray]:
    """Raw draws and label-invariant quantities, each ``(chain, draw, ...)``."""
    d = result.derived
    return {
        **result.samples,
        "n_partitions": d.n_partitions,
        "n_subgoals": d.n_subgoals,
        "log_joint": result.log_joint,
        "obs_subgoal": d.obs_subgoal,
        "obs_constraint": d.obs_constraint,
    }


def to_datatree(
    result: FitResult,
    constant: dict[str, np.ndarray],
    observed: dict[str, np.ndarray],
    const_dims: dict[str, list[str]],
    attrs: dict[str, Any],
) -> xr.DataTree:
    """The run's posterior as an ArviZ DataTree (posterior, observed_data, constant_data)."""
    tree = azb.from_dict(
        {"posterior": posterior_dict(result), "observed_data": observed, "constant_data": constant},
        dims={**DIMS, **const_dims, "actions": ["obs"]},
    )
    tree.attrs.update(attrs)
    return tree


def diagnose(tree: xr.DataTree) -> dict[str, Any]:
    """R-hat and bulk/tail ESS of the label-invariant quantities.

    With a single chain R-hat is undefined: it is reported as ``None`` with a note instead of NaN.
    """
    post = tree["posterior"]
    n_chains, n_draws = post.sizes["chain"], post.sizes["draw"]
    out: dict[str, Any] = {"chains": int(n_chains), "draws": int(n_draws), "quantities": {}}
    enough = n_chains >= 2 and n_draws >= 4
    if not enough:
        out["note"] = "R-hat needs at least 2 chains with 4 draws each; run with --chains 2 or more"
    # Constant draws (e.g. one partition throughout) make arviz divide 0 by 0: the NaN it
    # returns is reported as None below, so its warning is noise.
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rhat = azs.rhat(tree, var_names=list(DIAGNOSED)) if enough else None
        bulk = azs.ess(tree, var_names=list(DIAGNOSED), method="bulk")
        tail = azs.ess(tree, var_names=list(DIAGNOSED), method="tail")
    for name in DIAGNOSED:
        entry = {
            "ess_bulk": _reduce(bulk[name], min),
            "ess_tail": _reduce(tail[name], min),
            "rhat": None if rhat is None else _reduce(rhat[name], max),
        }
        if "obs" in post[name].dims:
            entry["reduction"] = "worst over observations (max R-hat, min ESS)"
        out["quantities"][name] = entry
    return out


def _reduce(values: xr.DataArray, pick) -> float | None:
    """A finite summary of one quantity (constant draws give NaN: reported as None)."""
    arr = np.asarray(values, dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    return float(pick(arr)) if arr.size else None
