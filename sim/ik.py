"""Inverse kinematics of the clamp's 5D pose: its centre p and ring axis u (the roll about u is
free, the ring being symmetric), batched in torch (float64).

Damped least squares: each step solves ``(J J^T + lambda I) y = e``, ``dq = J^T y``, where the
error ``e`` stacks the position error and the axis error ``theta * (u x u_target) / |u x u_target|``
(the cross product's direction with the angle as its length: equal to ``u x u_target`` to first
order, and still pulling when u points away from the target). The angular rows of the Jacobian
are projected onto the plane normal to u, so no step is asked to hold the roll: it stays free for
the joints to use. Joint limits are enforced by clipping; targets not reached from ``q0`` are
retried from random configurations.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cbnirl.sim.arm_scene import CLAMP_MOUNT
from cbnirl.sim.kinematics import ArmKinematics
from cbnirl.sim.ur5e import UR5E_LIMITS

DAMPING = 1e-4  # lambda, in (m or rad)^2: small, the error is clipped instead (MAX_STEP)
MAX_STEP = (0.1, 0.5)  # largest position (m) and angle (rad) error one step aims at
PATIENCE = 25  # iterations without a 1 % improvement before an attempt is given up
_LOWER = torch.tensor([lo for lo, _ in UR5E_LIMITS], dtype=torch.float64)
_UPPER = torch.tensor([hi for _, hi in UR5E_LIMITS], dtype=torch.float64)


class IKResult(NamedTuple):
    """Solutions of :func:`solve_ik` for B targets (numpy arrays)."""

    q: np.ndarray  # (B, 6) joint angles, the best found for each target
    success: np.ndarray  # (B,) bool: both errors within tolerance
    position_error: np.ndarray  # (B,) m
    angle_error: np.ndarray  # (B,) rad, between u and the target axis (sign matters)
    iterations: np.ndarray  # (B,) int, over all attempts


def _as_batch(x: np.ndarray | torch.Tensor, width: int) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64).reshape(-1, width)


def tool_forward(kin: ArmKinematics, q: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Clamp centres and ring axes at joint angles ``q (B, 6)``.

    Returns
    -------
    p : tensor (B, 3)
        Clamp centres, base frame.
    u : tensor (B, 3)
        Ring axes (unit), base frame.
    """
    pose = kin.forward(q) @ torch.as_tensor(CLAMP_MOUNT, dtype=torch.float64)
    return pose[:, :3, 3], pose[:, :3, 2]


def tool_jacobian(kin: ArmKinematics, q: np.ndarray | torch.Tensor) -> torch.Tensor:
    """Geometric Jacobians ``(B, 6, 6)`` of the clamp: rows (velocity of the clamp centre,
    angular velocity), base frame."""
    return kin.tool_jacobian(q, CLAMP_MOUNT)[0]


def _angle(u: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    cross = torch.linalg.norm(torch.cross(u, target, dim=1), dim=1)
    return torch.atan2(cross, (u * target).sum(dim=1))


def _perpendicular(u: torch.Tensor) -> torch.Tensor:
    """Unit vectors normal to each ``u (B, 3)``."""
    other = torch.zeros_like(u)
    other[torch.arange(len(u)), torch.argmin(u.abs(), dim=1)] = 1.0
    v = torch.cross(u, other, dim=1)
    return v / torch.linalg.norm(v, dim=1, keepdim=True)


def _axis_error(u: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Rotation vector (B, 3) normal to u taking u onto the target (angle times axis)."""
    cross = torch.cross(u, target, dim=1)
    norm = torch.linalg.norm(cross, dim=1, keepdim=True)
    # Opposite axes: the cross product vanishes, but any axis normal to u turns u around.
    axis = torch.where(norm > 1e-9, cross / norm.clamp_min(1e-300), _perpendicular(u))
    return _angle(u, target)[:, None] * axis


def _clip_norm(e: torch.Tensor, limit: float) -> torch.Tensor:
    norm = torch.linalg.norm(e, dim=1, keepdim=True)
    return e * (limit / norm.clamp_min(limit))


def _dls_step(
    kin: ArmKinematics, q: torch.Tensor, p: torch.Tensor, u: torch.Tensor, damping: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One damped least-squares step: the new q and the errors (position, angle) before it."""
    jac, pose = kin.tool_jacobian(q, CLAMP_MOUNT)
    here, axis = pose[:, :3, 3], pose[:, :3, 2]
    e_pos, e_ang = p - here, _axis_error(axis, u)
    error = torch.cat([_clip_norm(e_pos, MAX_STEP[0]), _clip_norm(e_ang, MAX_STEP[1])], dim=1)
    # Angular rows projected normal to u: the roll about u is left free.
    proj = torch.eye(3, dtype=q.dtype) - axis[:, :, None] * axis[:, None, :]
    jac = torch.cat([jac[:, :3], proj @ jac[:, 3:]], dim=1)
    gram = jac @ jac.transpose(1, 2) + damping * torch.eye(6, dtype=q.dtype)
    dq = (jac.transpose(1, 2) @ torch.linalg.solve(gram, error[:, :, None]))[:, :, 0]
    q_new = torch.clamp(q + dq, _LOWER, _UPPER)
    return q_new, torch.linalg.norm(e_pos, dim=1), _angle(axis, u)


def _attempt(
    kin: ArmKinematics,
    p: torch.Tensor,
    u: torch.Tensor,
    q: torch.Tensor,
    max_iter: int,
    damping: float,
    tol: tuple[float, float],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """DLS from ``q`` for all targets at once, each frozen once converged or stalled.

    Returns the best q of each target, its position and angle errors, and the iterations used.
    """
    n = len(q)
    best_q, best_pos = q.clone(), torch.full((n,), np.inf, dtype=q.dtype)
    best_ang, best_score = best_pos.clone(), best_pos.clone()
    iterations, since = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long)
    active = torch.arange(n)
    for _ in range(max_iter + 1):
        q_new, e_pos, e_ang = _dls_step(kin, q[active], p[active], u[active], damping)
        # Errors are those of q[active] (before the step): score and keep that q.
        score = e_pos / tol[0] + e_ang / tol[1]
        better = score < 0.99 * best_score[active]
        idx = active[better]
        best_q[idx], best_pos[idx], best_ang[idx] = q[idx], e_pos[better], e_ang[better]
        best_score[idx] = score[better]
        since[active] = torch.where(better, 0, since[active] + 1)
        q[active] = q_new
        done = ((e_pos <= tol[0]) & (e_ang <= tol[1])) | (since[active] > PATIENCE)
        active = active[~done]
        if len(active) == 0:
            break
        iterations[active] += 1
    return best_q, best_pos, best_ang, iterations


def _random_q(rng: np.random.Generator, n: int) -> torch.Tensor:
    # Joints that turn +-2 pi repeat themselves: drawing in +-pi covers every pose.
    lo = np.maximum(_LOWER.numpy(), -np.pi)
    hi = np.minimum(_UPPER.numpy(), np.pi)
    return torch.as_tensor(rng.uniform(lo, hi, (n, 6)), dtype=torch.float64)


def solve_ik(
    kin: ArmKinematics,
    p: np.ndarray,
    u: np.ndarray,
    q0: np.ndarray,
    max_iter: int = 200,
    damping: float = DAMPING,
    tol_pos: float = 1e-5,
    tol_ang: float = 1e-4,
    restarts: int = 5,
    rng: np.random.Generator | None = None,
) -> IKResult:
    """Joint angles putting the clamp centre at ``p`` with its ring axis along ``u``.

    Parameters
    ----------
    kin : ArmKinematics
        The arm's kinematics.
    p : array (B, 3) or (3,)
        Target clamp centres (m, base frame).
    u : array (B, 3) or (3,)
        Target ring axes (normalised here); ``u`` and ``-u`` are different targets.
    q0 : array (B, 6) or (6,)
        Starting configurations (one is shared by all targets).
    max_iter : int
        Iterations per attempt.
    damping : float
        The damping lambda of the least-squares steps.
    tol_pos, tol_ang : float
        Success: position error <= tol_pos (m) and angle error <= tol_ang (rad).
    restarts : int
        Further attempts, from random configurations, for the targets not reached.
    rng : numpy.random.Generator, optional
        Draws the restarts (default: seeded with 0, so results repeat).

    Returns
    -------
    IKResult
        The best configuration of each target and its errors; ``success`` is True only where
        both errors are within tolerance.
    """
    p, u = _as_batch(p, 3), _as_batch(u, 3)
    u = u / torch.linalg.norm(u, dim=1, keepdim=True)
    n = max(len(p), len(u))
    p, u = p.expand(n, 3), u.expand(n, 3)
    q = torch.clamp(_as_batch(q0, 6).expand(n, 6).clone(), _LOWER, _UPPER)
    rng = np.random.default_rng(0) if rng is None else rng
    tol = (tol_pos, tol_ang)
    q, e_pos, e_ang, iterations = _attempt(kin, p, u, q, max_iter, damping, tol)
    for _ in range(restarts):
        todo = torch.nonzero((e_pos > tol_pos) | (e_ang > tol_ang))[:, 0]
        if len(todo) == 0:
            break
        start = _random_q(rng, len(todo))
        q_r, pos_r, ang_r, it_r = _attempt(kin, p[todo], u[todo], start, max_iter, damping, tol)
        iterations[todo] += it_r
        # Keep a restart's answer only where it beats the previous one.
        better = pos_r / tol_pos + ang_r / tol_ang < e_pos[todo] / tol_pos + e_ang[todo] / tol_ang
        idx = todo[better]
        q[idx], e_pos[idx], e_ang[idx] = q_r[better], pos_r[better], ang_r[better]
    success = (e_pos <= tol_pos) & (e_ang <= tol_ang)
    return IKResult(q.numpy(), success.numpy(), e_pos.numpy(), e_ang.numpy(), iterations.numpy())


def track_poses(
    kin: ArmKinematics,
    p: np.ndarray,
    u: np.ndarray,
    q0: np.ndarray,
    **options,
) -> tuple[np.ndarray, np.ndarray]:
    """An arm path for a tool path: each pose solved from the previous solution.

    Parameters
    ----------
    kin : ArmKinematics
        The arm's kinematics.
    p, u : array (T, 3)
        Clamp centres and ring axes along the path.
    q0 : array (6,)
        The configuration before the first pose.
    **options
        Passed to :func:`solve_ik`; ``restarts`` defaults to 0 here, since a random restart
        would jump to another branch of solutions.

    Returns
    -------
    q : array (T, 6)
        Joint angles (the best found where a pose failed).
    ok : array (T,) bool
        Which poses were reached within tolerance.
    """
    options.setdefault("restarts", 0)
    p, u = np.asarray(p, float).reshape(-1, 3), np.asarray(u, float).reshape(-1, 3)
    q_prev = np.asarray(q0, float).reshape(6)
    out, ok = np.zeros((len(p), 6)), np.zeros(len(p), dtype=bool)
    for t in range(len(p)):
        res = solve_ik(kin, p[t], u[t], q_prev, **options)
        out[t], ok[t] = res.q[0], res.success[0]
        if ok[t]:  # a failed pose is no good start for the next one
            q_prev = out[t]
    return out, ok
