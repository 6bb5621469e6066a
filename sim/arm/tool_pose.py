"""The clamp's 5D pose in torch (float64): forward kinematics, the errors to a target pose,
postures and random configurations within the joint limits (what
:mod:`cbnirl.sim.arm.ik` solves with)."""

from __future__ import annotations

import numpy as np
import torch

from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT, HOME_Q
from cbnirl.sim.arm.ur5e import PERIODIC_JOINTS, UR5E_LIMITS

JOINT_LOWER = torch.tensor([lo for lo, _ in UR5E_LIMITS], dtype=torch.float64)
JOINT_UPPER = torch.tensor([hi for _, hi in UR5E_LIMITS], dtype=torch.float64)
_WRAP = torch.tensor(PERIODIC_JOINTS)  # joints turning more than a full turn: posture mod 2 pi


def as_batch(x: np.ndarray | torch.Tensor, width: int) -> torch.Tensor:
    """``x`` as a float64 tensor of rows of ``width``."""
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


def axis_angle(u: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Angles ``(B,)`` between the axes ``u`` and ``target`` (sign matters)."""
    cross = torch.linalg.norm(torch.cross(u, target, dim=1), dim=1)
    return torch.atan2(cross, (u * target).sum(dim=1))


def perpendicular(u: torch.Tensor) -> torch.Tensor:
    """Unit vectors normal to each ``u (B, 3)``."""
    other = torch.zeros_like(u)
    other[torch.arange(len(u)), torch.argmin(u.abs(), dim=1)] = 1.0
    v = torch.cross(u, other, dim=1)
    return v / torch.linalg.norm(v, dim=1, keepdim=True)


def axis_error(u: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Rotation vector (B, 3) normal to u taking u onto the target (angle times axis)."""
    cross = torch.cross(u, target, dim=1)
    norm = torch.linalg.norm(cross, dim=1, keepdim=True)
    # Opposite axes: the cross product vanishes, but any axis normal to u turns u around.
    axis = torch.where(norm > 1e-9, cross / norm.clamp_min(1e-300), perpendicular(u))
    return axis_angle(u, target)[:, None] * axis


def clip_norm(e: torch.Tensor, limit: float) -> torch.Tensor:
    """The rows of ``e`` scaled down to a norm of at most ``limit``."""
    norm = torch.linalg.norm(e, dim=1, keepdim=True)
    return e * (limit / norm.clamp_min(limit))


def posture_error(q: torch.Tensor, posture: torch.Tensor) -> torch.Tensor:
    """``posture - q`` (B, 6), the nearest equivalent angle on joints that turn a full turn
    (``q`` and ``q + 2 pi`` are the same arm there; without the wrap a pull across a whole turn
    would be asked for)."""
    diff = posture - q
    wrapped = torch.remainder(diff + np.pi, 2 * np.pi) - np.pi
    return torch.where(_WRAP, wrapped, diff)


def posture_distance(q: np.ndarray, posture: np.ndarray) -> np.ndarray:
    """Joint-space distances ``(B,)`` (rad) from ``q (B, 6)`` to ``posture (6,)`` or ``(B, 6)``,
    modulo 2 pi on joints that turn a full turn: what the posture term of
    :func:`~cbnirl.sim.arm.ik.solve_ik` lowers."""
    q, posture = as_batch(q, 6), as_batch(posture, 6)
    return torch.linalg.norm(posture_error(q, posture), dim=1).numpy()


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


def random_configurations(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random joint configurations ``(n, 6)`` within the limits, as IK restarts draw them
    (uniform in +-pi on the joints that turn further)."""
    return random_q(rng, n).numpy()


def random_q(rng: np.random.Generator, n: int) -> torch.Tensor:
    """:func:`random_configurations` as a float64 tensor."""
    # Joints that turn +-2 pi repeat themselves: drawing in +-pi covers every pose.
    lo = np.maximum(JOINT_LOWER.numpy(), -np.pi)
    hi = np.minimum(JOINT_UPPER.numpy(), np.pi)
    return torch.as_tensor(rng.uniform(lo, hi, (n, 6)), dtype=torch.float64)
