"""The centre line a tool-pose task follows, and the paper's pipe features about it (Sec. 4).

A :class:`Pipe` is a tube of a radius about a polyline (metres, robot base frame): the clamp's
pipe itself (:mod:`cbnirl.sim.pipe.tube` reads and validates pipe files), or the axis of a
pegboard's target hole (:mod:`cbnirl.sim.peg.world`). Its tangents, the features of tool poses
about it (:func:`pipe_features`) and the tool-pose worlds' feature names (:data:`TOOL_FEATURES`)
are the same code for both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cbnirl.sim.geometry import nearest_on_segments, polyline_segments
from cbnirl.sim.tool.space import unit


@dataclass(frozen=True, eq=False)
class Pipe:
    """A tube of ``radius`` about ``centerline (n, 3)``; its opening is ``centerline[0]``."""

    centerline: np.ndarray
    radius: float
    name: str = "pipe"
    source: str = "<pipe>"

    @property
    def length(self) -> float:
        """Length of the centre line."""
        return float(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1).sum())

    def to_dict(self) -> dict[str, Any]:
        """The JSON form, readable by :func:`cbnirl.sim.pipe.tube.pipe_from_dict`."""
        return {"name": self.name, "centerline": self.centerline.tolist(), "radius": self.radius}


PIPE_FEATURES = ("progress", "distance_from_pipe", "centre_alignment", "relative_orientation")
# The features of every tool-pose world: the pipe features and the contact flag (the scene's).
TOOL_FEATURES = (*PIPE_FEATURES, "collision")


def centerline_tangents(line: np.ndarray) -> np.ndarray:
    """Unit tangent ``(n, 3)`` at every centre-line point (mean of the adjacent segments)."""
    seg = unit(np.diff(np.asarray(line, float), axis=0))
    return unit(np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]]))


def local_tangents(line: np.ndarray, segment: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The centre line's direction ``(n, 3)`` at fraction ``t`` of ``segment``: its two end
    points' tangents (:func:`centerline_tangents`) blended linearly, normalised.

    Continuous along the line. A segment's own direction is not: the built-in bends sample an
    arc every 8 degrees, so an angle against segment directions jumps by up to 0.14 rad where
    the nearest segment changes, more than a learned band's zeta (0.1 rad), and an SQP waypoint
    across such a switch cannot be linearised."""
    vt = centerline_tangents(line)
    t = np.asarray(t, float)[:, None]
    blend = (1.0 - t) * vt[segment] + t * vt[segment + 1]
    return blend / np.linalg.norm(blend, axis=1, keepdims=True)


def pipe_features(pipe: Pipe, positions: np.ndarray, axes: np.ndarray, start: np.ndarray):
    """The paper's pipe features (Sec. 4) of clamp poses; collision comes from the scene.

    Parameters
    ----------
    pipe : Pipe
    positions : numpy.ndarray
        (n, 3) clamp centres.
    axes : numpy.ndarray
        (n, 3) clamp axes (any length; the ring is symmetric, so u and -u are the same pose).
    start : numpy.ndarray
        (3,) the task's start position ``s_0``.

    Returns
    -------
    numpy.ndarray
        (n, 4): progress (arc length of the nearest centre-line point over the pipe length, 0
        at the opening, 1 at the far end), distance from the pipe (``d(s, s_pipe) / (d(s_pipe,
        s_0) + d(s_pipe, s))`` with ``s_pipe`` the opening), centre alignment (distance to the
        centre line, metres) and relative orientation (angle between the axis and the local
        centre-line direction, radians in [0, pi/2]; the direction is continuous along the
        line: :func:`local_tangents`).
    """
    p = np.atleast_2d(np.asarray(positions, float))
    u = np.atleast_2d(np.asarray(axes, float))
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    segs = polyline_segments(pipe.centerline)
    near = nearest_on_segments(p, segs)
    seg_len = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1)
    before = np.concatenate([[0.0], np.cumsum(seg_len)])[near.segment]
    into = np.linalg.norm(near.point - segs[near.segment, 0], axis=1)  # along the segment
    along = before + into
    t = np.clip(into / np.maximum(seg_len[near.segment], 1e-300), 0.0, 1.0)
    tangent = local_tangents(pipe.centerline, near.segment, t)
    cos = np.clip(np.abs(np.einsum("ij,ij->i", u, tangent)), 0.0, 1.0)
    opening = pipe.centerline[0]
    d_open = np.linalg.norm(p - opening, axis=1)
    d_start = float(np.linalg.norm(opening - np.asarray(start, float)))
    dist = d_open / np.maximum(d_start + d_open, 1e-12)
    return np.stack([along / pipe.length, dist, near.distance, np.arccos(cos)], axis=1)
