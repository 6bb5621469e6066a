"""The UR5e arm written from Universal Robots' published DH parameters, as MJCF.

No mesh is needed: the links are capsules (collision and visual), which keeps collision checks
fast and the kinematics exact. Standard DH convention, link i: ``Rz(q_i) Tz(d_i) Tx(a_i)
Rx(alpha_i)``. In MJCF each joint is a hinge about its body's z axis and the next body sits at
``(a_i, 0, d_i)`` rotated by ``Rx(alpha_i)``, so MuJoCo's forward kinematics are the DH ones.
The flange frame is the site ``flange`` (UR's ``tool0``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class DH(NamedTuple):
    """Standard DH parameters of a serial arm (metres, radians)."""

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]


# Universal Robots, "DH parameters for calculations of kinematics and dynamics", UR5e.
UR5E_DH = DH(
    d=(0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
    a=(0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
    alpha=(np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
)
# Joint ranges of the UR5e (all joints +-360 degrees; the elbow is limited by self-collision
# to about +-180 degrees in practice, which is what we allow).
UR5E_LIMITS = ((-2 * np.pi, 2 * np.pi),) * 2 + ((-np.pi, np.pi),) + ((-2 * np.pi, 2 * np.pi),) * 3
# Joints whose range is wider than one turn: q and q + 2 pi are the same arm, reachable both
# ways, so distances and posture pulls take such a joint the short way round.  The elbow's
# range is exactly one turn between hard stops: -pi and pi are the same angle but the arm
# cannot pass from one to the other, so it is not periodic.
PERIODIC_JOINTS = tuple(hi - lo > 2 * np.pi + 1e-9 for lo, hi in UR5E_LIMITS)
LINK_RADIUS = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)
JOINT_NAMES = tuple(f"joint{i + 1}" for i in range(6))


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """4 x 4 homogeneous transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_forward(q: np.ndarray, dh: DH = UR5E_DH) -> np.ndarray:
    """Flange pose ``(4, 4)`` in the base frame for joint angles ``q (6,)`` (DH, independent of
    MuJoCo: the reference the MJCF model and the differentiable chain are tested against)."""
    out = np.eye(4)
    for theta, d, a, alpha in zip(np.asarray(q, float), dh.d, dh.a, dh.alpha, strict=True):
        out = out @ dh_transform(theta, d, a, alpha)
    return out


def _quat_x(angle: float) -> str:
    return f"{np.cos(angle / 2):.12g} {np.sin(angle / 2):.12g} 0 0"


def _link_geom(i: int, a: float, d: float, radius: float) -> str:
    """A capsule from the body origin to the next joint's origin (a, 0, d), if they differ."""
    if abs(a) < 1e-9 and abs(d) < 1e-9:
        return ""
    return (
        f'<geom name="link{i + 1}" type="capsule" size="{radius}" '
        f'fromto="0 0 0 {a:.12g} 0 {d:.12g}" rgba="0.6 0.65 0.7 1"/>'
    )


def ur5e_bodies(dh: DH = UR5E_DH, limits=UR5E_LIMITS) -> str:
    """The arm's nested ``<body>`` elements (no ``<mujoco>`` wrapper), base at the origin."""
    closing, parts = [], []
    pos, quat = "0 0 0", "1 0 0 0"
    for i, (d, a, alpha) in enumerate(zip(dh.d, dh.a, dh.alpha, strict=True)):
        lo, hi = limits[i]
        parts.append(
            f'<body name="link{i + 1}" pos="{pos}" quat="{quat}">'
            f'<joint name="{JOINT_NAMES[i]}" type="hinge" axis="0 0 1" range="{lo:.12g} {hi:.12g}"'
            ' limited="true"/>'
            '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
            + _link_geom(i, a, d, LINK_RADIUS[i])
        )
        closing.append("</body>")
        pos, quat = f"{a:.12g} 0 {d:.12g}", _quat_x(alpha)
    parts.append(f'<site name="flange" pos="{pos}" quat="{quat}" size="0.01"/>')
    return "".join(parts) + "".join(closing)


def ur5e_mjcf(dh: DH = UR5E_DH) -> str:
    """A complete MJCF model of the bare arm (the scene with table, clamp and pipe builds on
    :func:`ur5e_bodies`)."""
    return (
        '<mujoco model="ur5e"><compiler angle="radian"/><worldbody>'
        + ur5e_bodies(dh)
        + "</worldbody></mujoco>"
    )
