"""Random initial clamp poses for testing a learned task (paper Table 1: "uniform-randomly
sampled 100 initial poses"), each with an arm configuration that reaches it.

A pose is drawn uniformly: the clamp centre in a box about the pipe's opening (``half_width``
on every side, clipped above the table), the ring axis uniformly on the hemisphere that faces
along the pipe's first direction (a ring entering the pipe backwards is the same ring, but
the arm would have to turn it over). It is kept when the clamp touches nothing, inverse
kinematics reaches it from the home configuration (or a random restart) and the arm there
touches nothing either (pipe, table, itself).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.sim.arm_scene import HOME_Q, ArmScene
from cbnirl.sim.ik import solve_ik
from cbnirl.sim.kinematics import ArmKinematics
from cbnirl.sim.pipe_world import PipeWorld
from cbnirl.sim.tool_space import embed, unit

MIN_HEIGHT = 0.08  # metres above the table top for a clamp centre


class InitialPoses(NamedTuple):
    """Accepted initial poses and their arm configurations."""

    states: np.ndarray  # (n, 6) pose vectors
    q: np.ndarray  # (n, 6) joint angles reaching them
    drawn: int  # candidates drawn to get them


def _candidates(world: PipeWorld, n: int, half_width: float, rng: np.random.Generator):
    c0, t0 = world.pipe.centerline[0], world.tangents[0]
    lo = c0 - half_width
    lo[2] = max(lo[2], MIN_HEIGHT)
    hi = c0 + half_width
    p = rng.uniform(lo, hi, (n, 3))
    u = unit(rng.normal(size=(n, 3)))
    u = np.where((u @ t0)[:, None] < 0, -u, u)  # the hemisphere facing along the pipe
    return p, u


def sample_initial_poses(
    world: PipeWorld,
    n: int,
    seed: int,
    half_width: float = 0.15,
    max_draws: int = 50,
    kin: ArmKinematics | None = None,
    scene: ArmScene | None = None,
) -> InitialPoses:
    """``n`` reachable, collision-free initial clamp poses about the opening of ``world``.

    Parameters
    ----------
    world : PipeWorld
    n : int
        How many poses.
    seed : int
        Seed of the draws (and of the IK restarts): the same seed gives the same poses.
    half_width : float
        Half the side of the box about the opening that centres are drawn from (m).
    max_draws : int
        Give up after ``max_draws x n`` candidates.

    Raises
    ------
    RuntimeError
        If fewer than ``n`` poses are accepted within ``max_draws x n`` candidates.
    """
    rng = np.random.default_rng(seed)
    kin = kin or ArmKinematics()
    scene = scene or ArmScene(world.pipe)
    states, qs, drawn = [], [], 0
    while len(states) < n and drawn < max_draws * n:
        batch = max(2 * (n - len(states)), 8)
        p, u = _candidates(world, batch, half_width, rng)
        drawn += batch
        free = ~world.scene.in_collision(p, u)
        if not free.any():
            continue
        p, u = p[free], u[free]
        ik = solve_ik(kin, p, u, HOME_Q[None], restarts=3, rng=rng)
        for j in np.flatnonzero(ik.success):
            if not scene.in_collision(ik.q[j]):
                states.append(embed(p[j], u[j], world.weight))
                qs.append(ik.q[j])
    if len(states) < n:
        raise RuntimeError(
            f"{world.name}: only {len(states)} of {n} initial poses found in {drawn} draws "
            "(a larger half_width or max_draws may help)"
        )
    return InitialPoses(np.asarray(states[:n]), np.asarray(qs[:n]), drawn)
