"""Vectorised 2D geometry: distances to polyline walls, nearest wall points, crossings."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree


class Nearest(NamedTuple):
    """Distance from each query point to a set of segments and where it is attained."""

    distance: np.ndarray  # (n,) Euclidean distance to the nearest segment
    point: np.ndarray  # (n, d) nearest point on the segments
    segment: np.ndarray  # (n,) index of the nearest segment


def polyline_segments(polyline: np.ndarray) -> np.ndarray:
    """Segments ``(P-1, 2, d)`` of a ``(P, d)`` polyline."""
    return np.stack([polyline[:-1], polyline[1:]], axis=1)


def nearest_on_segments(points: np.ndarray, segments: np.ndarray, chunk: int = 4096) -> Nearest:
    """Nearest point on any of ``segments (m, 2, d)`` for each of ``points (n, d)`` (any d).

    Chunked over points so memory stays at ``chunk * m`` floats.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    dist = np.empty(len(points))
    near = np.empty((len(points), points.shape[1]))
    seg = np.empty(len(points), dtype=np.int64)
    for lo in range(0, len(points), chunk):
        p = points[lo : lo + chunk, None, :]
        t = np.clip(np.einsum("nmj,mj->nm", p - a[None], ab) / ab2, 0.0, 1.0)
        foot = a[None] + t[..., None] * ab[None]
        d2 = np.sum((p - foot) ** 2, axis=-1)
        j = np.argmin(d2, axis=1)
        rows = np.arange(len(j))
        dist[lo : lo + chunk] = np.sqrt(d2[rows, j])
        near[lo : lo + chunk] = foot[rows, j]
        seg[lo : lo + chunk] = j
    return Nearest(dist, near, seg)


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
        r[..., 0] - p[..., 0]
    )


def cross_pairs(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise: does segment ``p -> q`` touch segment ``a -> b``? (broadcasting ``(..., 2)``).

    Touching counts (collinear overlaps and endpoints on the wall included), so a move can never
    slip through a wall vertex.
    """
    d1, d2 = _orient(a, b, p), _orient(a, b, q)
    d3, d4 = _orient(p, q, a), _orient(p, q, b)
    proper = (d1 * d2 <= 0) & (d3 * d4 <= 0)
    # Collinear pairs pass the sign test even when disjoint: require overlapping bounding boxes.
    box = (np.minimum(p[..., 0], q[..., 0]) <= np.maximum(a[..., 0], b[..., 0])) & (
        np.maximum(p[..., 0], q[..., 0]) >= np.minimum(a[..., 0], b[..., 0])
    )
    box &= (np.minimum(p[..., 1], q[..., 1]) <= np.maximum(a[..., 1], b[..., 1])) & (
        np.maximum(p[..., 1], q[..., 1]) >= np.minimum(a[..., 1], b[..., 1])
    )
    return proper & box


def segments_cross(
    p0: np.ndarray, p1: np.ndarray, segments: np.ndarray, chunk: int = 2048
) -> np.ndarray:
    """Whether each motion segment ``p0[i] -> p1[i]`` touches any of ``segments (m, 2, 2)``.

    Dense reference version (every move against every segment); :class:`SegmentIndex` is the fast
    path for many moves.
    """
    p0, p1 = np.atleast_2d(p0), np.atleast_2d(p1)
    out = np.zeros(len(p0), dtype=bool)
    if len(segments) == 0 or len(p0) == 0:
        return out
    a, b = segments[None, :, 0], segments[None, :, 1]
    for lo in range(0, len(p0), chunk):
        hit = cross_pairs(p0[lo : lo + chunk, None], p1[lo : lo + chunk, None], a, b)
        out[lo : lo + chunk] = hit.any(axis=1)
    return out


class SegmentIndex:
    """A KD-tree over segment midpoints: tests each move only against segments that can touch it."""

    def __init__(self, segments: np.ndarray) -> None:
        self.segments = segments
        self.tree = cKDTree(segments.mean(axis=1))
        self.half = 0.5 * float(np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1).max())

    def crosses(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Whether each move ``p0[i] -> p1[i]`` touches a segment, ``(n,)`` bool."""
        p0, p1 = np.atleast_2d(p0), np.atleast_2d(p1)
        if len(p0) == 0:
            return np.zeros(0, dtype=bool)
        mid = 0.5 * (p0 + p1)
        reach = 0.5 * float(np.linalg.norm(p1 - p0, axis=1).max()) + self.half + 1e-9
        # Candidate (move, segment) pairs; the ball queries run from the smaller side, since
        # turning one Python list per query point into arrays dominates for many moves.
        if len(p0) > len(self.segments):
            lists = cKDTree(mid).query_ball_point(self.tree.data, r=reach)
            outer, inner = "seg", "move"
        else:
            lists = self.tree.query_ball_point(mid, r=reach)
            outer, inner = "move", "seg"
        counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        if counts.sum() == 0:
            return np.zeros(len(p0), dtype=bool)
        pairs = {
            outer: np.repeat(np.arange(len(lists)), counts),
            inner: np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if x]),
        }
        move, seg = pairs["move"], pairs["seg"]
        hit = cross_pairs(p0[move], p1[move], self.segments[seg, 0], self.segments[seg, 1])
        return np.bincount(move[hit], minlength=len(p0)) > 0


def arc_length(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length ``(P,)`` along a ``(P, d)`` path, starting at 0."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def resample_path(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length along ``path``."""
    s = arc_length(path)
    target = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(target, s, path[:, j]) for j in range(path.shape[1])], axis=1)


def point_at_fraction(path: np.ndarray, fraction: float) -> np.ndarray:
    """The point at ``fraction`` of the arc length along ``path``."""
    s = arc_length(path)
    target = fraction * s[-1]
    return np.array([np.interp(target, s, path[:, j]) for j in range(path.shape[1])])
