"""Checks of a planned joint path: dense interpolation, threading, the far end
(docs/architecture.md, "SQP planner (arm)")."""

from __future__ import annotations

import numpy as np

from cbnirl.sim.arm.ik import tool_forward
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.centerline import pipe_features
from cbnirl.sim.tool.space import split

DENSE_STEP = 0.02  # rad of the largest joint motion between checked configurations


def dense_path(q: np.ndarray, step: float = DENSE_STEP) -> np.ndarray:
    """The joint path ``q (T, 6)`` interpolated so no joint moves more than ``step``."""
    out = [q[:1]]
    for a, b in zip(q[:-1], q[1:], strict=True):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        t = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + t * (b - a))
    return np.vstack(out)


def is_threaded(kin: ArmKinematics, world: PipeWorld, q: np.ndarray, reach: float) -> bool:
    """From the last dense pose before the opening (progress 0) on, while the clamp is along the
    pipe, its centre stays within the ring's inner radius of the centre line (the pipe passes
    through the ring); a path whose last pose is more than ``reach`` (m, along the centre line)
    short of the far end is not threaded.

    ``reach`` is the far end's position tolerance: a leg converges to its goal within the SQP's
    tolerance, not exactly, so a last pose micrometres short of the far end still counts.
    """
    p, u = tool_forward(kin, dense_path(q))
    f = pipe_features(world.pipe, p.numpy(), u.numpy(), world.start_position)
    if (1.0 - f[-1, 0]) * world.pipe.length > reach:
        return False
    before = np.flatnonzero(f[:, 0] <= 0.0)
    along = np.zeros(len(f), bool)
    along[(before[-1] if len(before) else 0) :] = True
    along &= f[:, 0] < 1.0
    return bool((f[along, 2] < CLAMP_RADIUS - CLAMP_TUBE).all())


def at_far_end(scene: ArmScene, world: PipeWorld, q, tolerance) -> bool:
    """Whether the clamp at ``q`` is within ``tolerance`` (m, rad) of the far end's pose."""
    p, u = scene.clamp_pose(q)
    goal_p, goal_u = split(world.goal, world.weight)
    angle = float(np.arccos(np.clip(np.dot(u, goal_u), -1.0, 1.0)))
    return bool(np.linalg.norm(p - goal_p) <= tolerance[0] and angle <= tolerance[1])
