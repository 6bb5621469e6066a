"""One IK target at a time in numpy, on MuJoCo's kinematics.

This is what :func:`~cbnirl.sim.arm.ik.track_poses` runs, pose after pose along a replay path.
:func:`~cbnirl.sim.arm.ik.solve_ik` is batched in torch, and at batch 1 its damped least-squares
steps are dominated by pytorch-kinematics' Jacobian and torch's per-operation overhead on
6-vectors. Tracking a replay path is sequential (each pose starts from the previous solution),
so it cannot be batched. Here the same algorithm (the same steps, fade, patience and plain-DLS
finish, see :mod:`cbnirl.sim.arm.ik`) runs on numpy arrays with the clamp's Jacobian from
``mj_jacSite``. :func:`solve_one` returns what ``solve_ik`` does for one target without
restarts: the same success and iterations, the answer within 1e-6 rad (MuJoCo's and
pytorch-kinematics' clamp poses, read from the same MJCF, differ by ~1e-8 m;
``tests/sim/arm/test_ik_single.py``).

Written by hand because the solver is this project's own (:mod:`cbnirl.sim.arm.ik`); only the
kinematics come from a library (MuJoCo).
"""

from __future__ import annotations

import math
import threading

import mujoco
import numpy as np

from cbnirl.sim.arm import ik
from cbnirl.sim.arm.kinematics import flange_offset
from cbnirl.sim.arm.scene import CLAMP_MOUNT
from cbnirl.sim.arm.ur5e import PERIODIC_JOINTS, UR5E_LIMITS, ur5e_mjcf

_LOWER = np.array([lo for lo, _ in UR5E_LIMITS])
_UPPER = np.array([hi for _, hi in UR5E_LIMITS])
_WRAP = np.array(PERIODIC_JOINTS)
_EYE3, _EYE6 = np.eye(3), np.eye(6)
# torch.linalg.pinv's default cut-off (eps times the larger dimension, relative to the largest
# singular value), so the null-space move is the torch solver's.
_PINV_RCOND = np.finfo(float).eps * 6


class ToolKinematics:
    """The bare arm in MuJoCo with a site at the clamp frame (flange offset, then
    :data:`~cbnirl.sim.arm.scene.CLAMP_MOUNT`): the clamp's pose and geometric Jacobian at one
    configuration. Mutable (its ``MjData``): one per thread (:func:`tool_kinematics`)."""

    def __init__(self, xml: str | None = None, tool: np.ndarray = CLAMP_MOUNT) -> None:
        xml = xml or ur5e_mjcf()
        spec = mujoco.MjSpec.from_string(xml)
        frame = flange_offset(xml) @ np.asarray(tool, float)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, frame[:3, :3].reshape(-1))
        model = mujoco.MjModel.from_xml_string(xml)
        flange_body = model.body(int(model.site("flange").bodyid[0])).name
        spec.body(flange_body).add_site(name="cbnirl_tool", pos=frame[:3, 3], quat=quat)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site("cbnirl_tool").id
        self._jac = np.zeros((6, self.model.nv))

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The clamp's Jacobian ``(6, 6)`` (rows v, omega; base frame), centre ``(3,)`` and
        ring axis ``(3,)`` at ``q (6,)``."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # mj_jacSite reads the com-based frames
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self.site)
        here = self.data.site_xpos[self.site].copy()
        axis = self.data.site_xmat[self.site].reshape(3, 3)[:, 2].copy()
        return self._jac.copy(), here, axis

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clamp centres and ring axes ``(n, 3)`` at configurations ``q (n, 6)``."""
        q = np.asarray(q, float).reshape(-1, 6)
        p, u = np.empty((len(q), 3)), np.empty((len(q), 3))
        for i, x in enumerate(q):
            self.data.qpos[:] = x
            mujoco.mj_kinematics(self.model, self.data)
            p[i] = self.data.site_xpos[self.site]
            u[i] = self.data.site_xmat[self.site].reshape(3, 3)[:, 2]
        return p, u


_LOCAL = threading.local()


def tool_kinematics(xml: str | None = None) -> ToolKinematics:
    """This thread's :class:`ToolKinematics` for the arm MJCF ``xml`` (default: the UR5e)."""
    cache = _LOCAL.__dict__.setdefault("tools", {})
    if xml not in cache:
        cache[xml] = ToolKinematics(xml)
    return cache[xml]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross spends most of its time on axis handling for single 3-vectors.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def _perpendicular(u: np.ndarray) -> np.ndarray:
    other = np.zeros(3)
    other[np.argmin(np.abs(u))] = 1.0
    v = _cross(u, other)
    return v / _norm(v)


def _angle(u: np.ndarray, target: np.ndarray) -> float:
    return math.atan2(_norm(_cross(u, target)), float(u @ target))


def _axis_error(u: np.ndarray, target: np.ndarray) -> np.ndarray:
    cross = _cross(u, target)
    norm = _norm(cross)
    axis = cross / norm if norm > 1e-9 else _perpendicular(u)
    return _angle(u, target) * axis


def _clip_norm(e: np.ndarray, limit: float) -> np.ndarray:
    return e * (limit / max(_norm(e), limit))


def _posture_error(q: np.ndarray, posture: np.ndarray) -> np.ndarray:
    diff = posture - q
    return np.where(_WRAP, np.remainder(diff + np.pi, 2 * np.pi) - np.pi, diff)


def _null_space_step(jac, axis, q, posture, gain: float, fade: float) -> np.ndarray:
    a = _perpendicular(axis)
    basis = np.stack([a, _cross(axis, a)])
    j5 = np.vstack([jac[:3], basis @ jac[3:]])
    null = _EYE6 - np.linalg.pinv(j5, rcond=_PINV_RCOND) @ j5
    return _clip_norm(null @ (gain * fade * _posture_error(q, posture)), ik.POSTURE_MAX_STEP)


def _dls_step(tk: ToolKinematics, q, p, u, damping: float, posture, gain: float):
    jac, here, axis = tk.jacobian(q)
    e_pos, e_ang = p - here, _axis_error(axis, u)
    error = np.concatenate([_clip_norm(e_pos, ik.MAX_STEP[0]), _clip_norm(e_ang, ik.MAX_STEP[1])])
    task = np.vstack([jac[:3], (_EYE3 - np.outer(axis, axis)) @ jac[3:]])
    gram = task @ task.T + damping * _EYE6
    dq = task.T @ np.linalg.solve(gram, error)
    pos_err, ang_err = _norm(e_pos), _angle(axis, u)
    if posture is not None:
        fade = min(pos_err / ik.POSTURE_FADE[0] + ang_err / ik.POSTURE_FADE[1], 1.0)
        dq = dq + _null_space_step(jac, axis, q, posture, gain, fade)
    return np.clip(q + dq, _LOWER, _UPPER), pos_err, ang_err


def _attempt(tk, p, u, q, max_iter, damping, tol, posture=None, gain=0.0):
    """:func:`cbnirl.sim.arm.ik._attempt` for one target."""
    best_q, best_pos, best_ang, best_score = q.copy(), np.inf, np.inf, np.inf
    iterations = since = 0
    for _ in range(max_iter + 1):
        q_new, e_pos, e_ang = _dls_step(tk, q, p, u, damping, posture, gain)
        score = e_pos / tol[0] + e_ang / tol[1]
        reached = e_pos <= tol[0] and e_ang <= tol[1]
        if score < 0.99 * best_score or reached:
            best_q, best_pos, best_ang, best_score, since = q, e_pos, e_ang, score, 0
        else:
            since += 1
        q = q_new
        if reached or since > ik.PATIENCE:
            break
        iterations += 1
    return best_q, best_pos, best_ang, iterations


def _better(pos_a, ang_a, pos_b, ang_b, tol) -> bool:
    reached = pos_a <= tol[0] and ang_a <= tol[1]
    return reached or pos_a / tol[0] + ang_a / tol[1] < pos_b / tol[0] + ang_b / tol[1]


def solve_one(
    tk: ToolKinematics,
    p: np.ndarray,
    u: np.ndarray,
    q0: np.ndarray,
    max_iter: int = 200,
    damping: float = ik.DAMPING,
    tol_pos: float = 1e-5,
    tol_ang: float = 1e-4,
    posture: np.ndarray | None = None,
    posture_gain: float = ik.POSTURE_GAIN,
) -> tuple[np.ndarray, bool, float, float, int]:
    """:func:`~cbnirl.sim.arm.ik.solve_ik` for one target ``p, u (3,)`` from ``q0 (6,)`` with no
    restarts (the same arguments). Returns ``q (6,)``, success, the position and angle
    errors, and the iterations."""
    p, u = np.asarray(p, float), np.asarray(u, float)
    u = u / _norm(u)
    q = np.clip(np.asarray(q0, float), _LOWER, _UPPER)
    tol = (tol_pos, tol_ang)
    pull = None if posture is None else np.asarray(posture, float)
    q, e_pos, e_ang, iterations = _attempt(tk, p, u, q, max_iter, damping, tol, pull, posture_gain)
    if pull is not None and not (e_pos <= tol_pos and e_ang <= tol_ang):
        # As ik._attempt_with_posture: plain DLS finishes where the posture move stalled.
        q_r, pos_r, ang_r, it_r = _attempt(tk, p, u, q.copy(), max_iter, damping, tol)
        iterations += it_r
        if _better(pos_r, ang_r, e_pos, e_ang, tol):
            q, e_pos, e_ang = q_r, pos_r, ang_r
    return q, bool(e_pos <= tol_pos and e_ang <= tol_ang), e_pos, e_ang, iterations
