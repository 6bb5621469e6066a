"""Differentiable pipe features of clamp poses (torch, float64) and their joint-angle Jacobians.

The features are those of :func:`cbnirl.sim.tool.centerline.pipe_features` (same names and
values):

* ``progress``: arc length of the nearest centre-line point (the foot) over the pipe length;
* ``distance_from_pipe``: ``d(s, s_pipe) / (d(s_pipe, s_0) + d(s_pipe, s))``, ``s_pipe`` the
  opening;
* ``centre_alignment``: distance from the clamp centre to the centre line (m);
* ``relative_orientation``: angle between the ring axis and the centre line's direction at the
  foot, in ``[0, pi/2]`` (the ring is symmetric, so u and -u are the same pose). The direction
  is continuous along the line: the unit tangents at the nearest segment's two end points
  (:func:`~cbnirl.sim.tool.centerline.centerline_tangents`) blended linearly by the foot's
  fraction ``t`` along the segment and normalised, as
  :func:`~cbnirl.sim.tool.centerline.local_tangents` does.

The nearest segment is chosen by argmin, as the numpy version does (the same
:func:`~cbnirl.sim.geometry.nearest_on_segments` on detached positions); given the segment,
every feature is a differentiable function of the pose. Two forms are chosen for conditioning:

* the angle is ``atan2(|u x t|, |u . t|)`` rather than ``acos(|u . t|)``: equal in exact
  arithmetic, but acos has an infinite slope at 0 and loses half the digits there, whereas
  atan2 keeps full precision and a bounded gradient (numpy's ``arccos`` itself is off by up to
  ``sqrt(2 eps) ~ 2e-8`` rad near 0, which is the only place the two versions differ by more
  than 1e-9);
* norms are ``sqrt(max(|v|^2, 1e-30))``: their gradient at ``v = 0`` (a clamp exactly on the
  centre line, or exactly aligned) is 0 instead of NaN, and values move by at most 1e-15.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import torch

from cbnirl.sim.arm.ik import tool_forward
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.geometry import nearest_on_segments, polyline_segments
from cbnirl.sim.tool.centerline import PIPE_FEATURES, Pipe, centerline_tangents

# The range each feature can take: a bound outside it can never be active (sqp drops it).
FEATURE_RANGES = {
    "progress": (0.0, 1.0),
    "distance_from_pipe": (0.0, 1.0),
    "centre_alignment": (0.0, math.inf),
    "relative_orientation": (0.0, math.pi / 2),
}
_TINY = 1e-30  # squared-norm floor: see the module docstring


class PipeGeometry(NamedTuple):
    """The pipe's centre-line segments as tensors (built once per pipe)."""

    segments: np.ndarray  # (m, 2, 3) for the argmin, numpy
    start: torch.Tensor  # (m, 3) segment start points a
    step: torch.Tensor  # (m, 3) b - a
    step2: torch.Tensor  # (m,) |b - a|^2
    before: torch.Tensor  # (m,) arc length up to each segment's start
    tangent: torch.Tensor  # (m + 1, 3) unit tangents at the points (centerline.centerline_tangents)
    length: float  # centre-line length
    opening: torch.Tensor  # (3,) centre-line point 0


@functools.lru_cache(maxsize=32)
def pipe_geometry(pipe: Pipe) -> PipeGeometry:
    """Segment tensors of ``pipe`` (cached: a Pipe is immutable and hashed by identity)."""
    segs = polyline_segments(pipe.centerline)
    step = segs[:, 1] - segs[:, 0]
    seg_len = np.linalg.norm(step, axis=1)
    before = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])

    def as_t(x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(x), dtype=torch.float64)

    return PipeGeometry(
        segments=segs,
        start=as_t(segs[:, 0]),
        step=as_t(step),
        step2=as_t(np.maximum(seg_len**2, 1e-300)),
        before=as_t(before),
        tangent=as_t(centerline_tangents(pipe.centerline)),
        length=float(seg_len.sum()),
        opening=as_t(pipe.centerline[0]),
    )


def _safe_norm(v: torch.Tensor) -> torch.Tensor:
    return torch.sqrt(torch.clamp_min((v * v).sum(dim=-1), _TINY))


def _check_names(names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    names = tuple(names)
    unknown = [n for n in names if n not in PIPE_FEATURES]
    if unknown:
        raise ValueError(f"unknown pipe features {unknown}; choose from {PIPE_FEATURES}")
    return names


def pipe_features_torch(
    pipe: Pipe,
    p: torch.Tensor,
    u: torch.Tensor,
    start: np.ndarray | torch.Tensor,
    names: tuple[str, ...] | list[str] = PIPE_FEATURES,
) -> torch.Tensor:
    """The pipe features of clamp poses, differentiable in ``p`` and ``u``.

    Parameters
    ----------
    pipe : Pipe
        The pipe.
    p : tensor (B, 3)
        Clamp centres (float64).
    u : tensor (B, 3)
        Ring axes (any non-zero length).
    start : array (3,)
        The task's start position ``s_0`` (for ``distance_from_pipe``).
    names : sequence of str
        Which features, in which order (default: all of
        :data:`~cbnirl.sim.tool.centerline.PIPE_FEATURES`).

    Returns
    -------
    tensor (B, K)
        The features named, in order; equal to :func:`~cbnirl.sim.tool.centerline.pipe_features`.
    """
    names = _check_names(names)
    geo = pipe_geometry(pipe)
    p, u = p.reshape(-1, 3), u.reshape(-1, 3)
    seg = torch.as_tensor(nearest_on_segments(p.detach().numpy(), geo.segments).segment)
    a, ab = geo.start[seg], geo.step[seg]
    t = torch.clamp(((p - a) * ab).sum(dim=1) / geo.step2[seg], 0.0, 1.0)
    out = {}
    if "progress" in names:
        # |foot - a| = t |b - a|: the same arc length as the numpy version, differentiable.
        out["progress"] = (geo.before[seg] + t * torch.sqrt(geo.step2[seg])) / geo.length
    if "distance_from_pipe" in names:
        d_open = _safe_norm(p - geo.opening)
        s0 = torch.as_tensor(np.asarray(start, float), dtype=torch.float64)
        d_start = torch.linalg.norm(geo.opening - s0)
        out["distance_from_pipe"] = d_open / torch.clamp_min(d_start + d_open, 1e-12)
    if "centre_alignment" in names:
        out["centre_alignment"] = _safe_norm(p - (a + t[:, None] * ab))
    if "relative_orientation" in names:
        unit = u / _safe_norm(u)[:, None]
        # The direction at the foot, continuous along the line (centerline.local_tangents).
        blend = (1.0 - t)[:, None] * geo.tangent[seg] + t[:, None] * geo.tangent[seg + 1]
        tangent = blend / _safe_norm(blend)[:, None]
        cos = torch.abs((unit * tangent).sum(dim=1))
        sin = _safe_norm(torch.cross(unit, tangent, dim=1))
        out["relative_orientation"] = torch.atan2(sin, cos)
    return torch.stack([out[n] for n in names], dim=1)


def feature_values(
    kin: ArmKinematics,
    pipe: Pipe,
    start: np.ndarray,
    q: np.ndarray,
    names: tuple[str, ...] | list[str],
) -> np.ndarray:
    """The features ``(L, K)`` of the clamp at joint angles ``q (L, 6)`` (no gradients)."""
    with torch.no_grad():
        p, u = tool_forward(kin, np.asarray(q, float).reshape(-1, 6))
        return pipe_features_torch(pipe, p, u, start, names).numpy()


def feature_jacobian(
    kin: ArmKinematics,
    pipe: Pipe,
    start: np.ndarray,
    q: np.ndarray,
    names: tuple[str, ...] | list[str],
) -> tuple[np.ndarray, np.ndarray]:
    """Features of the clamp at each of ``L`` configurations and their joint-angle Jacobians.

    One batched forward-kinematics pass (:func:`~cbnirl.sim.arm.ik.tool_forward`) and one backward
    pass per feature: waypoint l's features depend on ``q_l`` only, so the gradient of the
    feature summed over waypoints is, row by row, each waypoint's own gradient.

    Parameters
    ----------
    kin : ArmKinematics
        The arm's kinematics.
    pipe : Pipe
        The pipe.
    start : array (3,)
        The task's start position ``s_0``.
    q : array (L, 6)
        Joint angles.
    names : sequence of str
        The K features.

    Returns
    -------
    values : array (L, K)
        The features.
    jacobian : array (L, K, 6)
        ``d values[l, k] / d q[l]``.
    """
    names = _check_names(names)
    qt = torch.as_tensor(np.asarray(q, float).reshape(-1, 6), dtype=torch.float64)
    qt = qt.clone().requires_grad_(True)
    p, u = tool_forward(kin, qt)
    f = pipe_features_torch(pipe, p, u, start, names)
    grads = [
        torch.autograd.grad(f[:, k].sum(), qt, retain_graph=k < len(names) - 1)[0]
        for k in range(len(names))
    ]
    jac = torch.stack(grads, dim=1) if grads else torch.zeros(len(qt), 0, 6, dtype=qt.dtype)
    return f.detach().numpy(), jac.numpy()
