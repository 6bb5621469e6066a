"""Random initial clamp poses for testing a learned task (paper Table 1: "uniform-randomly
sampled 100 initial poses"), each with an arm configuration that reaches it.

A pose is drawn uniformly: the clamp centre in a box about the pipe's opening (``half_width``
on every side, clipped above the table), the ring axis uniformly on the hemisphere that faces
along the pipe's first direction (a ring entering the pipe backwards is the same ring, but
the arm would have to turn it over). It is kept when the clamp touches nothing and is not
already round the pipe (:func:`encircles`), inverse
kinematics reaches it from the home posture or a random start, and the arm there touches
nothing either (pipe, table, itself).

The arm configuration matters beyond the pose: an arm path tracked from it (inverse kinematics
along a clamp path) stays on its IK branch, and one that starts elbow down, wrist up or with the
forearm by the pipe tends to sweep its links through the table or the pipe. So each pose is
solved from several starts (the home posture and :data:`RESTARTS` random ones), each with the
null-space posture term of :func:`~cbnirl.sim.arm.ik.solve_ik` pulling the free roll towards the
home posture (:func:`~cbnirl.sim.arm.ik.home_posture`: HOME_Q, elbow up and tool down, with the
ring axis turned to the pose's), and of the collision-free solutions the one closest to the
home posture is kept among those with at least :data:`MIN_CLEARANCE` between the arm and the
table, the pipe and itself (if none has, the one with the largest clearance). Above that floor
closeness to home decides, because the clearance at the start says little about the tracked
path and the IK branch says much.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.sim.arm.collision import CollisionDistance
from cbnirl.sim.arm.ik import home_posture, posture_distance, random_configurations, solve_ik
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.space import embed, unit

MIN_HEIGHT = 0.08  # metres above the table top for a clamp centre
RESTARTS = 3  # random IK starts per candidate pose, besides the home posture
MIN_CLEARANCE = 0.01  # m: arm solutions at least this clear rank by closeness to home alone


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


def encircles(line: np.ndarray, p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: does the centre line ``line (P, 3)`` pass through the disc of the ring at
    pose ``(p, u) (n, 3)`` (inside its radius), i.e. is the clamp already round the pipe?

    Such a start is not a start of the task (bring the clamp onto the pipe): the ring is round
    the pipe, tilted, and can only leave along it, so its free roadmap states form a small
    pocket.
    """
    a, b = line[:-1], line[1:]  # (S, 3)
    da = np.einsum("nj,sj->ns", u, a) - np.einsum("nj,nj->n", u, p)[:, None]
    db = np.einsum("nj,sj->ns", u, b) - np.einsum("nj,nj->n", u, p)[:, None]
    cross = (da * db <= 0) & (da != db)
    t = np.where(cross, da / np.where(da != db, da - db, 1.0), 0.0)
    x = a[None] + t[..., None] * (b - a)[None]  # (n, S, 3) where each segment meets the plane
    inside = np.linalg.norm(x - p[:, None], axis=2) < CLAMP_RADIUS
    return (cross & inside).any(axis=1)


def _ring_geoms(model) -> np.ndarray:
    """Which geoms make the clamp's ring (on the clamp's body, the handle excepted):
    ``(ngeom,)`` bool."""
    on_clamp = model.geom_bodyid == model.body("clamp").id
    return on_clamp & (np.arange(model.ngeom) != model.geom("handle").id)


def arm_clearance(distance: CollisionDistance, q: np.ndarray) -> float:
    """The smallest signed distance (m) at ``q`` between the arm (links and the clamp's handle)
    and the table, the pipe or itself, capped at ``distance.cutoff``. The ring against table or
    pipe is left out: the pose fixes it (the ring is symmetric about its axis), the same for
    every arm configuration reaching the pose; the handle turns with the free roll."""
    rows = distance.query(q, gradient=False)
    ring, static = _ring_geoms(distance.model), distance.static
    fixed = (ring[rows.geom1] & static[rows.geom2]) | (ring[rows.geom2] & static[rows.geom1])
    return float(min(rows.distance[~fixed].min(initial=distance.cutoff), distance.cutoff))


def _arm_configurations(
    kin: ArmKinematics,
    scene: ArmScene,
    distance: CollisionDistance,
    p: np.ndarray,
    u: np.ndarray,
    rng: np.random.Generator,
) -> list[np.ndarray | None]:
    """For each pose ``(p, u)``, of the collision-free IK solutions from the home posture and
    :data:`RESTARTS` random starts (all with the posture term towards the home posture), the
    one closest to the home posture among those at least ``distance.cutoff`` clear (else the
    clearest); None where no start gives one."""
    m = len(p)
    home = np.tile(home_posture(kin, u), (RESTARTS + 1, 1))
    starts = np.vstack([home[:m], random_configurations(rng, RESTARTS * m)])
    ik = solve_ik(
        kin,
        np.tile(p, (RESTARTS + 1, 1)),
        np.tile(u, (RESTARTS + 1, 1)),
        starts,
        restarts=0,
        posture=home,
    )
    to_home = posture_distance(ik.q, home)
    out: list[np.ndarray | None] = []
    for j in range(m):
        best, best_key = None, None
        for i in range(j, len(starts), m):
            if not ik.success[i] or scene.in_collision(ik.q[i]):
                continue
            key = (arm_clearance(distance, ik.q[i]), -to_home[i])
            if best_key is None or key > best_key:
                best, best_key = ik.q[i], key
        out.append(best)
    return out


def sample_initial_poses(
    world: PipeWorld,
    n: int,
    seed: int,
    half_width: float = 0.15,
    max_draws: int = 50,
    kin: ArmKinematics | None = None,
    scene: ArmScene | None = None,
) -> InitialPoses:
    """``n`` reachable, collision-free initial clamp poses about the opening of ``world``, each
    with the arm configuration chosen as the module docstring says (near the home posture).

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
    kin : ArmKinematics, optional
    scene : ArmScene, optional
        The arm scene of ``world`` (built if not given).

    Raises
    ------
    RuntimeError
        If fewer than ``n`` poses are accepted within ``max_draws x n`` candidates.
    """
    rng = np.random.default_rng(seed)
    kin = kin or ArmKinematics()
    scene = scene or ArmScene(world.pipe)
    distance = CollisionDistance(scene, cutoff=MIN_CLEARANCE)
    states, qs, drawn = [], [], 0
    while len(states) < n and drawn < max_draws * n:
        batch = max(2 * (n - len(states)), 8)
        p, u = _candidates(world, batch, half_width, rng)
        drawn += batch
        free = ~world.scene.in_collision(p, u) & ~encircles(world.pipe.centerline, p, u)
        if not free.any():
            continue
        p, u = p[free], u[free]
        for j, q in enumerate(_arm_configurations(kin, scene, distance, p, u, rng)):
            if q is not None:
                states.append(embed(p[j], u[j], world.weight))
                qs.append(q)
    if len(states) < n:
        raise RuntimeError(
            f"{world.name}: only {len(states)} of {n} initial poses found in {drawn} draws "
            "(a larger half_width or max_draws may help)"
        )
    return InitialPoses(np.asarray(states[:n]), np.asarray(qs[:n]), drawn)
