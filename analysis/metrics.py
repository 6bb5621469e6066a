"""Trajectory metrics: exact dynamic time warping (DTW) and success.

Convention, used in every table of the project: the DTW *total* is the sum, along the optimal
warping path, of the Euclidean distances between matched points (dtaidistance's exact C
``dtw_ndim.distance`` with ``inner_dist="euclidean"``, no window; its default, "squared
euclidean", would return the square root of summed *squared* distances, a different quantity);
*per point* divides the total by the number of points of the reference path. A test checks the
library against a brute-force recursion and tslearn's ``dtw_path_from_metric``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

DTW_CONVENTION = "sum of Euclidean point distances along the optimal warping path (exact)"


class DTW(NamedTuple):
    """DTW of a path against a reference."""

    total: float
    per_point: float  # total / number of reference points
    n_reference: int

    def to_dict(self) -> dict[str, float | int | str]:
        """Plain-dict form, with the convention spelled out."""
        return {**self._asdict(), "convention": DTW_CONVENTION}


def _as_path(name: str, value: np.ndarray) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or len(arr) == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite (T, d) array with T >= 1, got {arr.shape}")
    return arr


def dtw(path: np.ndarray, reference: np.ndarray) -> DTW:
    """Exact DTW of ``path (T, d)`` against ``reference (R, d)`` with Euclidean point cost.

    Parameters
    ----------
    path, reference : numpy.ndarray
        Point sequences of the same dimension.

    Returns
    -------
    DTW
        The total and the total per reference point.
    """
    from dtaidistance import dtw_ndim

    a, b = _as_path("path", path), _as_path("reference", reference)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"path has dimension {a.shape[1]}, reference {b.shape[1]}")
    total = dtw_ndim.distance(a, b, inner_dist="euclidean", use_c=True)
    return DTW(float(total), float(total) / len(b), len(b))


def reached(path: np.ndarray, goal: np.ndarray, tolerance: float) -> bool:
    """Success in 2D: the path ends within ``tolerance`` of ``goal``."""
    end = _as_path("path", path)[-1]
    return bool(np.linalg.norm(end - np.asarray(goal, dtype=float)) <= tolerance)


def resampled(path: np.ndarray, spacing: float) -> np.ndarray:
    """``path`` resampled at equal arc-length steps of about ``spacing`` (ends kept)."""
    from cbnirl.sim.geometry import arc_length, resample_path

    a = _as_path("path", path)
    length = float(arc_length(a)[-1]) if len(a) > 1 else 0.0
    if length == 0.0:
        return a[:1]
    return resample_path(a, max(2, int(np.ceil(length / spacing)) + 1))


def dtw_resampled(path: np.ndarray, reference: np.ndarray) -> DTW:
    """DTW after resampling ``path`` at the reference's mean point spacing.

    A secondary measure of shape: raw DTW also charges a path for taking longer steps than the
    reference (each reference point is matched to a vertex, up to half a step away), so a
    roadmap path of long edges scores worse than a dense one of the same shape.
    """
    b = _as_path("reference", reference)
    from cbnirl.sim.geometry import arc_length

    spacing = float(arc_length(b)[-1]) / max(len(b) - 1, 1)
    return dtw(resampled(path, spacing) if spacing > 0 else path, b)


def dtw_scores(path: np.ndarray, reference: np.ndarray, prefix: str = "") -> dict[str, float]:
    """``{prefix}dtw``, ``{prefix}dtw_per_point`` and ``{prefix}dtw_resampled`` of a path."""
    d = dtw(path, reference)
    return {
        f"{prefix}dtw": d.total,
        f"{prefix}dtw_per_point": d.per_point,
        f"{prefix}dtw_resampled": dtw_resampled(path, reference).total,
    }
