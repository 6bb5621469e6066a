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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT, HOME_Q
from cbnirl.sim.arm.ur5e import PERIODIC_JOINTS, UR5E_LIMITS

DAMPING = 1e-4  # lambda, in (m or rad)^2: small, the error is clipped instead (MAX_STEP)
MAX_STEP = (0.1, 0.5)  # largest position (m) and angle (rad) error one step aims at
PATIENCE = 25  # iterations without a 1 % improvement before an attempt is given up
POSTURE_GAIN = 1.0  # default share of the (null-space) posture error removed per full step
POSTURE_MAX_STEP = 0.2  # rad: the largest null-space posture move of one step
# Task errors (m, rad) at which the posture move has its full gain; below, it shrinks in
# proportion (see _null_space_step).
POSTURE_FADE = (0.1, 0.5)
_LOWER = torch.tensor([lo for lo, _ in UR5E_LIMITS], dtype=torch.float64)
_UPPER = torch.tensor([hi for _, hi in UR5E_LIMITS], dtype=torch.float64)
_WRAP = torch.tensor(PERIODIC_JOINTS)  # joints turning more than a full turn: posture mod 2 pi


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


def _posture_error(q: torch.Tensor, posture: torch.Tensor) -> torch.Tensor:
    """``posture - q`` (B, 6), the nearest equivalent angle on joints that turn a full turn
    (``q`` and ``q + 2 pi`` are the same arm there; without the wrap a pull across a whole turn
    would be asked for)."""
    diff = posture - q
    wrapped = torch.remainder(diff + np.pi, 2 * np.pi) - np.pi
    return torch.where(_WRAP, wrapped, diff)


def posture_distance(q: np.ndarray, posture: np.ndarray) -> np.ndarray:
    """Joint-space distances ``(B,)`` (rad) from ``q (B, 6)`` to ``posture (6,)`` or ``(B, 6)``,
    modulo 2 pi on joints that turn a full turn: what the posture term of :func:`solve_ik`
    lowers."""
    q, posture = _as_batch(q, 6), _as_batch(posture, 6)
    return torch.linalg.norm(_posture_error(q, posture), dim=1).numpy()


def home_posture(kin: ArmKinematics, u: np.ndarray) -> np.ndarray:
    """Home postures ``(B, 6)`` for clamp axes ``u (B, 3)``: :data:`~cbnirl.sim.arm.scene.HOME_Q`
    with the last joint turned so that the ring axis there points along ``u``'s horizontal part.

    At HOME_Q the tool points down (the handle stands above the ring, the arm above both) and
    the ring axis is horizontal, along -y; the last joint turns it about the vertical tool axis.
    The built-in pipes run along +y from their openings, so a pull towards HOME_Q itself would
    pull the wrist to turn the ring over; turned to ``u``'s azimuth, the posture keeps the
    handle up whichever way the ring faces. For a vertical ``u`` (no azimuth) it is HOME_Q.
    """
    u = np.asarray(u, float).reshape(-1, 3)
    u_home = tool_forward(kin, HOME_Q[None])[1].numpy()[0]
    # A turn of q6 by theta turns the ring axis by -theta about z (the tool axis points down).
    turn = np.arctan2(u_home[1], u_home[0]) - np.arctan2(u[:, 1], u[:, 0])
    turn = np.where(np.hypot(u[:, 0], u[:, 1]) > 1e-9, turn, 0.0)
    out = np.tile(HOME_Q, (len(u), 1))
    out[:, 5] = np.remainder(HOME_Q[5] + turn + np.pi, 2 * np.pi) - np.pi
    return out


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
    tolerance for dozens of steps (measured: attempts stalled at 1e-5 m to 4e-5 m, and a pose
    tracked from the previous one moved its joints by 1 to 2 rad in the null space). Scaled by
    the task error, the move goes with the clamp's motion (a tracked pose drifts in proportion
    to the step to it, whatever the spacing of the path) and vanishes at the target, where the
    steps are plain DLS again; a start already at the target stays where it is.
    """
    a = _perpendicular(axis)
    b = torch.cross(axis, a, dim=1)
    basis = torch.stack([a, b], dim=1)  # (B, 2, 3)
    j5 = torch.cat([jac[:, :3], basis @ jac[:, 3:]], dim=1)  # (B, 5, 6)
    eye = torch.eye(6, dtype=q.dtype)
    null = eye - torch.linalg.pinv(j5) @ j5
    move = (gain * fade)[:, None] * _posture_error(q, posture)
    return _clip_norm((null @ move[:, :, None])[:, :, 0], POSTURE_MAX_STEP)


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
    e_pos, e_ang = p - here, _axis_error(axis, u)
    error = torch.cat([_clip_norm(e_pos, MAX_STEP[0]), _clip_norm(e_ang, MAX_STEP[1])], dim=1)
    # Angular rows projected normal to u: the roll about u is left free.
    proj = torch.eye(3, dtype=q.dtype) - axis[:, :, None] * axis[:, None, :]
    task = torch.cat([jac[:, :3], proj @ jac[:, 3:]], dim=1)
    gram = task @ task.transpose(1, 2) + damping * torch.eye(6, dtype=q.dtype)
    dq = (task.transpose(1, 2) @ torch.linalg.solve(gram, error[:, :, None]))[:, :, 0]
    pos_err, ang_err = torch.linalg.norm(e_pos, dim=1), _angle(axis, u)
    if posture is not None:
        fade = torch.clamp(pos_err / POSTURE_FADE[0] + ang_err / POSTURE_FADE[1], max=1.0)
        dq = dq + _null_space_step(jac, axis, q, posture, gain, fade)
    q_new = torch.clamp(q + dq, _LOWER, _UPPER)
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


def random_configurations(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random joint configurations ``(n, 6)`` within the limits, as IK restarts draw them
    (uniform in +-pi on the joints that turn further)."""
    return _random_q(rng, n).numpy()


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
    p, u = _as_batch(p, 3), _as_batch(u, 3)
    u = u / torch.linalg.norm(u, dim=1, keepdim=True)
    n = max(len(p), len(u))
    p, u = p.expand(n, 3), u.expand(n, 3)
    q = torch.clamp(_as_batch(q0, 6).expand(n, 6).clone(), _LOWER, _UPPER)
    rng = np.random.default_rng(0) if rng is None else rng
    tol = (tol_pos, tol_ang)
    pull = None if posture is None else _as_batch(posture, 6).expand(n, 6)
    q, e_pos, e_ang, iterations = _attempt_with_posture(
        kin, p, u, q, max_iter, damping, tol, pull, posture_gain
    )
    for _ in range(restarts):
        todo = torch.nonzero((e_pos > tol_pos) | (e_ang > tol_ang))[:, 0]
        if len(todo) == 0:
            break
        start = _random_q(rng, len(todo))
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
        arm path continuous. Default: none (plain DLS, as before).
    **options
        Passed to :func:`solve_ik` (e.g. ``posture_gain``); ``restarts`` defaults to 0 here,
        since a random restart would jump to another branch of solutions. Without restarts
        the poses are solved by :func:`cbnirl.sim.arm.ik_single.solve_one`, the same solver in
        numpy on MuJoCo's kinematics (7x faster at batch 1).

    Returns
    -------
    q : array (T, 6)
        Joint angles (the best found where a pose failed).
    ok : array (T,) bool
        Which poses were reached within tolerance.
    """
    # Without restarts each pose is solved in numpy on MuJoCo's kinematics (the same solver,
    # ~7x faster at batch 1: cbnirl.sim.arm.ik_single); restarts need the batched torch solver.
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
