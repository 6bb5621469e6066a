"""Inverse kinematics of the clamp's 5D pose: its centre p and ring axis u (the roll about u is
free, the ring being symmetric), batched in torch (float64).

Damped least squares: each step solves ``(J J^T + lambda I) y = e``, ``dq = J^T y``, where the
error ``e`` stacks the position error and the axis error ``theta * (u x u_target) / |u x u_target|``
(the cross product's direction with the angle as its length: equal to ``u x u_target`` to first
order, and still pulling when u points away from the target). The angular rows of the Jacobian
are projected onto the plane normal to u, so no step is asked to hold the roll: it stays free for
the joints to use. Joint limits are enforced by clipping; targets not reached from ``q0`` are
retried from random configurations.

A 5D target leaves the arm one redundant DOF (the roll about the ring axis), which plain DLS
resolves by its minimum-norm steps: along a tracked path the roll drifts wherever those take
it, and the links can end up in the table or the pipe though the clamp is clear. The optional
``posture`` of :func:`solve_ik` and :func:`track_poses` adds a move towards a preferred
configuration in the null space of the task Jacobian (invisible to the clamp's pose to first
order), so the roll is chosen, not left to drift; :func:`home_posture` gives an elbow-up,
tool-down posture for a ring axis.

The clamp's pose, its errors, postures and random configurations are in
:mod:`cbnirl.sim.arm.tool_pose` and re-exported here; the settings below are also read by the
one-target numpy solver (:mod:`cbnirl.sim.arm.ik_single`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT
from cbnirl.sim.arm.tool_pose import (
    JOINT_LOWER,
    JOINT_UPPER,
    as_batch,
    axis_angle,
    axis_error,
    clip_norm,
    home_posture,
    perpendicular,
    posture_distance,
    posture_error,
    random_configurations,
    random_q,
    tool_forward,
    tool_jacobian,
)

__all__ = [
    "DAMPING",
    "MAX_STEP",
    "PATIENCE",
    "POSTURE_FADE",
    "POSTURE_GAIN",
    "POSTURE_MAX_STEP",
    "IKResult",
    "home_posture",
    "posture_distance",
    "random_configurations",
    "solve_ik",
    "tool_forward",
    "tool_jacobian",
    "track_poses",
]

DAMPING = 1e-4  # lambda, in (m or rad)^2: small, the error is clipped instead (MAX_STEP)
MAX_STEP = (0.1, 0.5)  # largest position (m) and angle (rad) error one step aims at
PATIENCE = 25  # iterations without a 1 % improvement before an attempt is given up
POSTURE_GAIN = 1.0  # default share of the (null-space) posture error removed per full step
POSTURE_MAX_STEP = 0.2  # rad: the largest null-space posture move of one step
# Task errors (m, rad) at which the posture move has its full gain; below, it shrinks in
# proportion (see _null_space_step).
POSTURE_FADE = (0.1, 0.5)


class IKResult(NamedTuple):
    """Solutions of :func:`solve_ik` for B targets (numpy arrays)."""

    q: np.ndarray  # (B, 6) joint angles, the best found for each target
    success: np.ndarray  # (B,) bool: both errors within tolerance
    position_error: np.ndarray  # (B,) m
    angle_error: np.ndarray  # (B,) rad, between u and the target axis (sign matters)
    iterations: np.ndarray  # (B,) int, over all attempts


def _null_space_step(
    jac: torch.Tensor,
    axis: torch.Tensor,
    q: torch.Tensor,
    posture: torch.Tensor,
    gain: float,
    fade: torch.Tensor,
) -> torch.Tensor:
    """``(I - J^+ J) fade gain (posture - q)`` (B, 6), J the 5-row task Jacobian: the position
    rows and the angular rows along two directions normal to the ring axis ``axis``; ``fade``
    (B,) in [0, 1] scales the move down as the task error vanishes.

    The 6-row Jacobian of :func:`_dls_step` (angular rows projected normal to u) has the same
    row space, so this move is invisible to the task to first order: the task error converges
    as without it, while the free DOF (the roll about the ring axis, which the 5D pose leaves
    to the arm) drifts towards the posture. It cannot change the IK branch (elbow, wrist), only
    move along the self-motion of the branch the solver is on.

    Why the fade: a null-space move changes the pose at second order (the self-motion is
    curved), so a move of constant gain holds the task error near ``c |move|^2``, above a tight
    tolerance for dozens of steps, and a pose tracked from the previous one swings its joints
    far along the self-motion. Scaled by the task error, the move goes with the clamp's motion
    (a tracked pose drifts in proportion to the step to it, whatever the spacing of the path)
    and vanishes at the target, where the steps are plain DLS again; a start already at the
    target stays where it is.
    """
    a = perpendicular(axis)
    b = torch.cross(axis, a, dim=1)
    basis = torch.stack([a, b], dim=1)  # (B, 2, 3)
    j5 = torch.cat([jac[:, :3], basis @ jac[:, 3:]], dim=1)  # (B, 5, 6)
    eye = torch.eye(6, dtype=q.dtype)
    null = eye - torch.linalg.pinv(j5) @ j5
    move = (gain * fade)[:, None] * posture_error(q, posture)
    return clip_norm((null @ move[:, :, None])[:, :, 0], POSTURE_MAX_STEP)


def _dls_step(
    kin: ArmKinematics,
    q: torch.Tensor,
    p: torch.Tensor,
    u: torch.Tensor,
    damping: float,
    posture: torch.Tensor | None = None,
    gain: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One damped least-squares step (plus the null-space posture move, if ``posture`` is
    given): the new q and the errors (position, angle) before it."""
    jac, pose = kin.tool_jacobian(q, CLAMP_MOUNT)
    here, axis = pose[:, :3, 3], pose[:, :3, 2]
    e_pos, e_ang = p - here, axis_error(axis, u)
    error = torch.cat([clip_norm(e_pos, MAX_STEP[0]), clip_norm(e_ang, MAX_STEP[1])], dim=1)
    # Angular rows projected normal to u: the roll about u is left free.
    proj = torch.eye(3, dtype=q.dtype) - axis[:, :, None] * axis[:, None, :]
    task = torch.cat([jac[:, :3], proj @ jac[:, 3:]], dim=1)
    gram = task @ task.transpose(1, 2) + damping * torch.eye(6, dtype=q.dtype)
    dq = (task.transpose(1, 2) @ torch.linalg.solve(gram, error[:, :, None]))[:, :, 0]
    pos_err, ang_err = torch.linalg.norm(e_pos, dim=1), axis_angle(axis, u)
    if posture is not None:
        fade = torch.clamp(pos_err / POSTURE_FADE[0] + ang_err / POSTURE_FADE[1], max=1.0)
        dq = dq + _null_space_step(jac, axis, q, posture, gain, fade)
    q_new = torch.clamp(q + dq, JOINT_LOWER, JOINT_UPPER)
    return q_new, pos_err, ang_err


def _attempt(
    kin: ArmKinematics,
    p: torch.Tensor,
    u: torch.Tensor,
    q: torch.Tensor,
    max_iter: int,
    damping: float,
    tol: tuple[float, float],
    posture: torch.Tensor | None = None,
    gain: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """DLS from ``q`` for all targets at once, each frozen once converged or stalled;
    ``posture (B, 6)``, if given, adds the null-space move of :func:`_null_space_step`.

    Returns the best q of each target, its position and angle errors, and the iterations used.
    """
    n = len(q)
    best_q, best_pos = q.clone(), torch.full((n,), np.inf, dtype=q.dtype)
    best_ang, best_score = best_pos.clone(), best_pos.clone()
    iterations, since = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long)
    active = torch.arange(n)
    for _ in range(max_iter + 1):
        pull = None if posture is None else posture[active]
        q_new, e_pos, e_ang = _dls_step(kin, q[active], p[active], u[active], damping, pull, gain)
        # Errors are those of q[active] (before the step): score and keep that q.
        score = e_pos / tol[0] + e_ang / tol[1]
        reached = (e_pos <= tol[0]) & (e_ang <= tol[1])
        # A q within tolerance is kept even if its score is not the lowest seen (the posture
        # move can trade one error for the other on the way): it ends the attempt.
        better = (score < 0.99 * best_score[active]) | reached
        idx = active[better]
        best_q[idx], best_pos[idx], best_ang[idx] = q[idx], e_pos[better], e_ang[better]
        best_score[idx] = score[better]
        since[active] = torch.where(better, 0, since[active] + 1)
        q[active] = q_new
        done = reached | (since[active] > PATIENCE)
        active = active[~done]
        if len(active) == 0:
            break
        iterations[active] += 1
    return best_q, best_pos, best_ang, iterations


def _better(pos_a, ang_a, pos_b, ang_b, tol: tuple[float, float]) -> torch.Tensor:
    """Where answer a beats answer b: a is within tolerance, or else has the lower score."""
    reached = (pos_a <= tol[0]) & (ang_a <= tol[1])
    return reached | (pos_a / tol[0] + ang_a / tol[1] < pos_b / tol[0] + ang_b / tol[1])


def _attempt_with_posture(
    kin: ArmKinematics,
    p: torch.Tensor,
    u: torch.Tensor,
    q: torch.Tensor,
    max_iter: int,
    damping: float,
    tol: tuple[float, float],
    posture: torch.Tensor | None,
    gain: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`_attempt` with the posture move, then plain DLS from its answer where that is
    not within tolerance: while the posture move is large its second-order effect on the pose
    can hold the task error just above a tight tolerance (the attempt then stalls); without
    it the task converges in a step or two from there."""
    out = _attempt(kin, p, u, q, max_iter, damping, tol, posture, gain)
    if posture is None:
        return out
    q, e_pos, e_ang, iterations = out
    todo = torch.nonzero((e_pos > tol[0]) | (e_ang > tol[1]))[:, 0]
    if len(todo):
        q_r, pos_r, ang_r, it_r = _attempt(kin, p[todo], u[todo], q[todo], max_iter, damping, tol)
        iterations[todo] += it_r
        better = _better(pos_r, ang_r, e_pos[todo], e_ang[todo], tol)
        idx = todo[better]
        q[idx], e_pos[idx], e_ang[idx] = q_r[better], pos_r[better], ang_r[better]
    return q, e_pos, e_ang, iterations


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
    posture: np.ndarray | None = None,
    posture_gain: float = POSTURE_GAIN,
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
    posture : array (B, 6) or (6,), optional
        A preferred configuration (e.g. :func:`home_posture` of the targets, or
        :data:`~cbnirl.sim.arm.scene.HOME_Q`). Each step then adds
        ``(I - J^+ J) f posture_gain (posture - q)``, J the 5-row task Jacobian: a move in its
        null space, so the task error converges as without it (to first order the move does
        not change the clamp's pose) while the one joint-space DOF the 5D pose leaves free,
        the roll about the ring axis, drifts towards the posture. ``f = min(1, |e_p| / 0.1 m +
        angle / 0.5 rad)`` (:data:`POSTURE_FADE`) fades the move out as the task converges
        (see :func:`_null_space_step` for why); the posture error is taken modulo 2 pi on
        joints that turn a full turn, and each move is capped at :data:`POSTURE_MAX_STEP`.
        An attempt still stops at tolerance; one that stalls just above it is finished by
        plain DLS. The posture cannot change the IK branch (elbow, wrist): the start does.
        Default: none (plain DLS, the results as without the argument).
    posture_gain : float
        The share of the projected posture error removed by a step at full fade, in (0, 1].

    Returns
    -------
    IKResult
        The best configuration of each target and its errors; ``success`` is True only where
        both errors are within tolerance.
    """
    p, u = as_batch(p, 3), as_batch(u, 3)
    u = u / torch.linalg.norm(u, dim=1, keepdim=True)
    n = max(len(p), len(u))
    p, u = p.expand(n, 3), u.expand(n, 3)
    q = torch.clamp(as_batch(q0, 6).expand(n, 6).clone(), JOINT_LOWER, JOINT_UPPER)
    rng = np.random.default_rng(0) if rng is None else rng
    tol = (tol_pos, tol_ang)
    pull = None if posture is None else as_batch(posture, 6).expand(n, 6)
    q, e_pos, e_ang, iterations = _attempt_with_posture(
        kin, p, u, q, max_iter, damping, tol, pull, posture_gain
    )
    for _ in range(restarts):
        todo = torch.nonzero((e_pos > tol_pos) | (e_ang > tol_ang))[:, 0]
        if len(todo) == 0:
            break
        start = random_q(rng, len(todo))
        pull_r = None if pull is None else pull[todo]
        q_r, pos_r, ang_r, it_r = _attempt_with_posture(
            kin, p[todo], u[todo], start, max_iter, damping, tol, pull_r, posture_gain
        )
        iterations[todo] += it_r
        # Keep a restart's answer where it is within tolerance (the previous one is not) or
        # else beats the previous one.
        better = _better(pos_r, ang_r, e_pos[todo], e_ang[todo], tol)
        idx = todo[better]
        q[idx], e_pos[idx], e_ang[idx] = q_r[better], pos_r[better], ang_r[better]
    success = (e_pos <= tol_pos) & (e_ang <= tol_ang)
    return IKResult(q.numpy(), success.numpy(), e_pos.numpy(), e_ang.numpy(), iterations.numpy())


def track_poses(
    kin: ArmKinematics,
    p: np.ndarray,
    u: np.ndarray,
    q0: np.ndarray,
    posture: np.ndarray | None = None,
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
    posture : array (6,) or (T, 6), optional
        The preferred configuration (one for all poses, or one per pose), passed to
        :func:`solve_ik`: the free roll drifts towards it along the path, by a share of the
        (null-space) posture error in proportion to each step of the path, which keeps the
        arm path continuous. Default: none (plain DLS).
    **options
        Passed to :func:`solve_ik` (e.g. ``posture_gain``); ``restarts`` defaults to 0 here,
        since a random restart would jump to another branch of solutions. Without restarts
        the poses are solved by :func:`cbnirl.sim.arm.ik_single.solve_one`, the same solver in
        numpy on MuJoCo's kinematics (faster at batch 1 than torch's per-operation overhead
        allows).

    Returns
    -------
    q : array (T, 6)
        Joint angles (the best found where a pose failed).
    ok : array (T,) bool
        Which poses were reached within tolerance.
    """
    # Without restarts each pose is solved in numpy on MuJoCo's kinematics (the same solver,
    # cbnirl.sim.arm.ik_single); restarts need the batched torch solver.
    from cbnirl.sim.arm import ik_single  # it reads this module's settings

    restarts = options.pop("restarts", 0)
    tk = None
    if not restarts:
        tk = ik_single.tool_kinematics(kin.xml)
        options.pop("rng", None)  # draws only restarts
    p, u = np.asarray(p, float).reshape(-1, 3), np.asarray(u, float).reshape(-1, 3)
    q_prev = np.asarray(q0, float).reshape(6)
    out, ok = np.zeros((len(p), 6)), np.zeros(len(p), dtype=bool)
    if posture is not None:
        posture = np.array(np.broadcast_to(np.asarray(posture, float), (len(p), 6)))
    for t in range(len(p)):
        pull = None if posture is None else posture[t]
        if tk is None:
            res = solve_ik(kin, p[t], u[t], q_prev, restarts=restarts, posture=pull, **options)
            out[t], ok[t] = res.q[0], res.success[0]
        else:
            out[t], ok[t] = ik_single.solve_one(tk, p[t], u[t], q_prev, posture=pull, **options)[:2]
        if ok[t]:  # a failed pose is no good start for the next one
            q_prev = out[t]
    return out, ok
