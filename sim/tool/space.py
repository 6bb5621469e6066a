"""The 5D tool-pose space of the clamp: a position and an axis direction.

A pose is stored as one 6-vector ``[x, y, z, w ux, w uy, w uz]``: the clamp centre (metres) and
its unit axis scaled by the orientation weight ``w`` (metres per radian). The Euclidean distance
between two such vectors is ``sqrt(|dp|^2 + (w chord)^2)`` with ``chord = 2 sin(angle / 2)``,
a smooth stand-in for the paper's weighted sum of position distance and angular difference
that KD-trees, the projection's Dijkstra and DTW can use as they are. Only the axis direction
matters (the ring is symmetric about it), so the space is five-dimensional.
"""

from __future__ import annotations

import numpy as np

ORIENTATION_WEIGHT = 0.1  # metres per radian: 0.1 rad of tilt weighs like 1 cm of offset
POSE_DIM = 6


def unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` scaled to unit length."""
    v = np.asarray(v, float)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def embed(positions: np.ndarray, axes: np.ndarray, weight: float = ORIENTATION_WEIGHT):
    """Poses ``(n, 6)`` from clamp centres ``(n, 3)`` and axes ``(n, 3)`` (any length).

    Returns
    -------
    numpy.ndarray
        ``(n, 6)`` pose vectors (a single pose gives ``(6,)``).
    """
    p = np.asarray(positions, float)
    out = np.concatenate([p, weight * unit(axes)], axis=-1)
    return out


def split(states: np.ndarray, weight: float = ORIENTATION_WEIGHT):
    """Clamp centres ``(n, 3)`` and unit axes ``(n, 3)`` of pose vectors ``(n, 6)``."""
    s = np.asarray(states, float)
    if s.shape[-1] != POSE_DIM:
        raise ValueError(f"expected pose vectors of width {POSE_DIM}, got shape {s.shape}")
    return s[..., :3], unit(s[..., 3:] / weight)


def axis_angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle (radians) between axes ``u`` and ``v`` (rows; direction counts)."""
    cos = np.einsum("...i,...i->...", unit(u), unit(v))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def pose_distance(a: np.ndarray, b: np.ndarray, weight: float = ORIENTATION_WEIGHT):
    """The paper's pose distance: position distance plus ``weight`` x axis angle."""
    pa, ua = split(a, weight)
    pb, ub = split(b, weight)
    return np.linalg.norm(pa - pb, axis=-1) + weight * axis_angle(ua, ub)


def interpolate(a: np.ndarray, b: np.ndarray, n: int, weight: float = ORIENTATION_WEIGHT):
    """``n`` poses evenly between ``a (m, 6)`` and ``b (m, 6)``, ends excluded: ``(m, n, 6)``.

    Positions move on the segment, axes on the great circle (renormalised chords).
    """
    t = (np.arange(1, n + 1) / (n + 1))[None, :, None]
    mid = np.asarray(a, float)[:, None] * (1 - t) + np.asarray(b, float)[:, None] * t
    p, u = split(mid, weight)
    return embed(p, u, weight)


def polar_axes(polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit axes ``(n, 3)`` from polar angle (from +z) and azimuth (from +x), radians."""
    s = np.sin(polar)
    return np.stack([s * np.cos(azimuth), s * np.sin(azimuth), np.cos(polar)], axis=-1)


def quat_axes(quats: np.ndarray) -> np.ndarray:
    """The clamp axis (the frame's z axis) of unit quaternions ``(n, 4)`` ``(w, x, y, z)``."""
    q = unit(quats)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)
