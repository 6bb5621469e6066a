"""Initial guesses of the SQP legs of a planned task (docs/architecture.md, "SQP planner (arm)").

``init="band"`` (the default) starts a leg that holds a learned constraint from the replay's
own path there (inverse kinematics along it, resampled to the leg's waypoints), and any other
leg from the replay while the pipe is not through the ring, then the straight joint line to the
goal's IK solution (:func:`~cbnirl.inference.planning.legs.in_pipe`; a leg that starts in the
pipe: the line throughout, TrajOpt's usual start). ``init="line"``: the line everywhere;
``init="replay"``: the replay everywhere. Inside a learned band the replay is the learned
constraint carried out on the new pipe; outside the pipe it is a collision-free way to the
opening, which any motion planner could give TrajOpt. Along the pipe without a band it is the
roadmap's shortest collision-free path: the task's own work, done by a global planner the
paper's TO does not have. With the replay everywhere, TO+BN-IRL inherits that planner and
threads the bent pipes, unlike the paper's; with ``"band"`` it fails there as in the paper,
while TO+CBN-IRL succeeds. The replay up to the pipe also keeps approach legs from running the
straight line into the pipe.

The arm's configuration. A clamp pose leaves the arm one free DOF (the roll about the ring
axis) and several IK branches, and the branch an approach ends on decides whether the band's
legs can follow the pipe: the approaches that fail mostly start far from the home posture. So
the first leg's last guesses (:func:`guesses`) and the approach of the home-branch retry
(:func:`~cbnirl.inference.planning.solve.plan_specs`) aim for the IK solution nearest the home
posture (:func:`home_ik`): by the straight joint line, or where that runs into the pipe, by a
joint-space RRT's path (:mod:`cbnirl.sim.arm.joint_rrt`); and the SQP's posture cost
(``PlanConfig.posture_weight``) pulls them to end there, since its displacement cost alone
turns the roll back to the start's.
"""

from __future__ import annotations

import numpy as np

from cbnirl.inference.planning.config import PlanConfig
from cbnirl.inference.planning.legs import LegSpec, waypoints
from cbnirl.sim.arm.ik import home_posture, solve_ik, track_poses
from cbnirl.sim.arm.joint_rrt import connect, nearest_turn
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.space import interpolate, split

TRACK_STEP = 0.01  # m (pose metric) between poses when a replay path is tracked densely


def _resample(q: np.ndarray, n: int) -> np.ndarray:
    """``n`` configurations evenly spaced by index along ``q`` (linear interpolation)."""
    t = np.linspace(0.0, len(q) - 1, n)
    i = np.minimum(t.astype(int), len(q) - 2) if len(q) > 1 else np.zeros(n, int)
    if len(q) == 1:
        return np.repeat(q, n, axis=0)
    w = (t - i)[:, None]
    return (1 - w) * q[i] + w * q[i + 1]


def resample_by_length(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` configurations evenly spaced by joint-space length along the polyline ``path``."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, path[:, j]) for j in range(path.shape[1])])


def _track(kin, world: PipeWorld, path: np.ndarray, q_start) -> tuple[np.ndarray, np.ndarray]:
    """IK along a replay path (one solution per state, from the previous one); where it loses
    the path, again along the path interpolated every ``TRACK_STEP``: roadmap moves of up to
    4 cm and 0.4 rad are long steps for damped least squares near a wrist limit, and IK that
    loses such a path from its states alone keeps it densely."""
    p, u = split(path, world.weight)
    q, ok = track_poses(kin, p, u, q_start, posture=home_posture(kin, u))
    if ok.all() or len(path) < 2:
        return q, ok
    n = np.ceil(np.linalg.norm(np.diff(path, axis=0), axis=1) / TRACK_STEP).astype(int) - 1
    n = np.maximum(n, 0)
    dense, keep = [path[:1]], [0]
    for a, b, m in zip(path[:-1], path[1:], n, strict=True):
        if m:
            dense.append(interpolate(a[None], b[None], int(m), world.weight)[0])
        dense.append(b[None])
        keep.append(keep[-1] + int(m) + 1)
    p, u = split(np.vstack(dense), world.weight)
    q_dense, ok_dense = track_poses(kin, p, u, q_start, posture=home_posture(kin, u))
    return q_dense[keep], ok_dense[keep]


def _tracked(kin, world: PipeWorld, path: np.ndarray, q_start) -> np.ndarray | None:
    """IK along a replay path from ``q_start`` (:func:`_track`), with the poses IK missed
    filled in from their tracked neighbours; None where it lost half the path."""
    q, ok = _track(kin, world, path, q_start)
    ok[0] = True  # the leg's first pose is where the arm is
    q[0] = q_start
    if ok.mean() < 0.5:
        return None  # IK lost the path: let the planner start from its straight line
    # A pose IK missed (a wrist limit round a tight bend, say) is filled in from its tracked
    # neighbours: a guess the SQP repairs beats the straight line, from which such legs can
    # fail on the band.
    idx = np.arange(len(q))
    return np.column_stack([np.interp(idx, idx[ok], q[ok, j]) for j in range(6)])


def home_ik(kin, world: PipeWorld, spec: LegSpec, q_start) -> np.ndarray | None:
    """The IK solution of the leg's goal nearest the home posture (elbow up, tool down), its
    full-turn joints turned to the angles nearest ``q_start``
    (:func:`~cbnirl.sim.arm.joint_rrt.nearest_turn`); None where IK misses it."""
    p, u = split(spec.goal, world.weight)
    home = home_posture(kin, u[None])
    res = solve_ik(kin, p, u, home[0], restarts=0, posture=home[0])
    return nearest_turn(res.q[0], q_start) if res.success[0] else None


def _posture_line(spec: LegSpec, q_start, cfg: PlanConfig, q_goal):
    """The straight joint line to ``q_goal`` (:func:`home_ik`), or None where IK missed it.
    For free legs: the replay, tracked from where the arm is, keeps the arm on its branch, and
    an entry leg may end with the elbow at its limit, from where the band's legs cannot follow
    the pipe."""
    return None if q_goal is None else np.linspace(q_start, q_goal, waypoints(spec, cfg))


def _rrt_guess(scene, q_start, cfg: PlanConfig, q_goal):
    """A collision-free joint path to ``q_goal`` (:func:`home_ik`) from the joint-space RRT
    (:func:`cbnirl.sim.arm.joint_rrt.connect`), resampled by length to ``cfg.max_waypoints``;
    None where IK or the RRT finds none. For a first leg that must change IK branch next to
    the pipe (module docstring of :mod:`cbnirl.sim.arm.joint_rrt`)."""
    if q_goal is None:
        return None
    path = connect(scene, q_start, q_goal, seed=cfg.seed)
    return None if path is None else resample_by_length(path, cfg.max_waypoints)


def _outside_guess(kin, world: PipeWorld, spec: LegSpec, q_start, cfg: PlanConfig):
    """A free leg's guess: the replay while the pipe is not through the ring, then the straight
    joint line to the goal's IK solution; None (the line throughout) for a leg that starts in
    the pipe. The roadmap may show the way to the pipe, not along it (module docstring)."""
    n = spec.outside
    if n < 2:
        return None
    q = _tracked(kin, world, spec.path[:n], q_start)
    if q is None:
        return None
    if n < len(spec.path):
        p, u = split(spec.goal, world.weight)
        res = solve_ik(kin, p, u, q[-1], restarts=0)
        if not res.success[0]:
            return None
        lam = np.linspace(0.0, 1.0, len(spec.path) - n + 1)[1:, None]
        q = np.vstack([q, (1 - lam) * q[-1] + lam * res.q[0]])
    return _resample(q, waypoints(spec, cfg))


def initial_guess(
    kin, world, scene, spec: LegSpec, q_start, cfg: PlanConfig, init: str, approach, home=None
):  # fmt: skip
    """The initial guess of ``init`` (None: the SQP's straight line); ``home``, a function
    giving :func:`home_ik` (computed at most once per leg by
    :func:`~cbnirl.inference.planning.solve._plan_spec`)."""
    if home is None:
        home = lambda: home_ik(kin, world, spec, q_start)  # noqa: E731
    if init == "rrt":
        return _rrt_guess(scene, q_start, cfg, home())
    if approach:  # a free leg before any band: end it on the home branch
        guess = _posture_line(spec, q_start, cfg, home())
        if guess is not None:
            return guess
    if init == "line":
        return None
    if init == "home":
        return _posture_line(spec, q_start, cfg, home())
    if init == "band" and not spec.learned:
        return _outside_guess(kin, world, spec, q_start, cfg)
    q = _tracked(kin, world, spec.path, q_start)
    return None if q is None else _resample(q, waypoints(spec, cfg))


def same_guess(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two guesses are the same (None: the SQP's straight line)."""
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def guesses(spec: LegSpec, cfg: PlanConfig, first: bool) -> tuple[str, ...]:
    """The initial guesses a leg is planned from, in turn, until one succeeds: ``cfg.init``'s;
    with ``cfg.retry``, then the line for a learned leg (or with ``init="replay"``), and the
    line, the home branch (:func:`_posture_line`) and the joint-space RRT's path to it
    (:func:`_rrt_guess`) for the ``first`` leg, the one from the initial pose, and for any
    other approach (a free leg mostly outside the pipe: :func:`is_approach`).

    Why these: on learned legs the tracked replay and the line each converge where the other
    fails on some poses. On a first leg from a random initial pose beside or below the pipe,
    the replay up to the pipe, the line and the home branch each are the one that converges on
    some poses; the RRT helps where the arm starts on an IK branch far from the home posture,
    and only for a leg whose replay runs mostly outside the pipe (the RRT plans round the pipe,
    not through it: along it, it would only add a failing SQP run to a baseline such as
    TO+BN-IRL at a small eta, one leg through the whole pipe). A task with several subgoals
    before the pipe (CBN-IRL at a large eta) has approaches after the first leg, and they fail
    as first legs do, so they are retried alike. Free legs along the pipe are planned once: a
    retry there would double the cost of every failing baseline leg.
    """
    out = [cfg.init]
    approach = is_approach(spec)
    retry_first = first or approach
    if cfg.retry and cfg.init != "line" and (spec.learned or cfg.init == "replay" or retry_first):
        out.append("line")
    if cfg.retry and retry_first:
        out.append("home")
        if approach:  # the RRT knows nothing of the pipe: only round it
            out.append("rrt")
    return tuple(out)


def is_approach(spec: LegSpec) -> bool:
    """A free leg whose replay runs mostly outside the pipe
    (:func:`~cbnirl.inference.planning.legs.in_pipe`)."""
    return not spec.constraints and 2 * spec.outside >= len(spec.path)
