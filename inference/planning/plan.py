"""Trajectory optimisation of a learned task on a pipe (DESIGN.md: "For the arm, the sequence of
subgoals and active constraints feeds the SQP planner").

A task's subgoals are first mapped into the new pipe world by the discrete replay
(:mod:`cbnirl.inference.replay.tool`): each partition's subgoal goes to the reachable state with
the nearest features inside its band. Each replayed leg becomes one SQP leg
(:func:`cbnirl.sim.sqp.solver.plan_leg`) from where the previous one ended to the mapped subgoal's
pose, with the partition's constraint (band centre +- zeta, widened as the replay widened it)
at every waypoint. A constrained leg whose replay starts outside its band is planned in two: an
entry leg to the replay's first state in the band, then the banded leg; an SQP leg cannot hold
a constraint its fixed first waypoint violates.

Initial guesses. ``init="band"`` (the default) starts a leg that holds a learned constraint from
the replay's own path there (inverse kinematics along it, resampled to the leg's waypoints), and
any other leg from the replay while the pipe is not through the ring, then the straight joint
line to the goal's IK solution (:func:`in_pipe`; a leg that starts in the pipe: the line
throughout, TrajOpt's usual start). ``init="line"``: the line everywhere; ``init="replay"``: the
replay everywhere. Inside a learned band the replay is the learned constraint carried out on the
new pipe; outside the pipe it is a collision-free way to the opening, which any motion planner
could give TrajOpt. Along the pipe without a band it is the roadmap's shortest collision-free
path: the task's own work, done by a global planner the paper's TO does not have. With the
replay everywhere, TO+BN-IRL inherited that planner and threaded the bent pipes (measured, 10
poses each: 9/10 bend90, 10/10 multibend), unlike the paper's 0/100; with ``"band"`` it fails
there as in the paper (0/5 bend90) while TO+CBN-IRL succeeds (5/5). The replay up to the pipe
rescued approach legs the line ran into the pipe (bend180, initial pose 3 of seed 0).

The arm's configuration. A clamp pose leaves the arm one free DOF (the roll about the ring
axis) and several IK branches, and the branch an approach ends on decides whether the band's
legs can follow the pipe: of the bend180 failures on 100 poses (seed 0), 7 of 8 started more
than 2.5 rad from the home posture. So the first leg's last guesses (:func:`guesses`) and the
approach of the home-branch retry (:func:`plan_specs`) aim for the IK solution nearest the home
posture (:func:`_home_ik`): by the straight joint line, or where that runs into the pipe, by a
joint-space RRT's path (:mod:`cbnirl.sim.arm.joint_rrt`); and they are pulled to end there by the
SQP's posture cost (``PlanConfig.posture_weight``), since its displacement cost alone returns
the roll to the start's (measured: the home-branch retry then ended where the first try had).
With both, 7 of the 8 failures planned (the RRT alone: 5).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from cbnirl.inference.replay.predict import PredictConfig, Prediction, band_mask
from cbnirl.inference.replay.task import LearnedPartition, LearnedTask
from cbnirl.inference.replay.tool import leg_of_step, predict_pipe
from cbnirl.sim.arm.ik import home_posture, solve_ik, tool_forward, track_poses
from cbnirl.sim.arm.joint_rrt import connect, nearest_turn
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE
from cbnirl.sim.pipe.tube import pipe_features
from cbnirl.sim.pipe.world import TOOL_FEATURES, PipeWorld
from cbnirl.sim.sqp.solver import (
    FeatureConstraint,
    FeatureCost,
    LegProblem,
    SQPConfig,
    SQPResult,
    plan_leg,
)
from cbnirl.sim.tool.roadmap import RoadmapBuilder, build_tool_roadmap
from cbnirl.sim.tool.space import interpolate, split

INITS = ("band", "replay", "line")


@dataclass(frozen=True)
class PlanConfig:
    """Settings of a planned task.

    Attributes
    ----------
    n_waypoints : L of every SQP leg; 0: one waypoint per replay state of the leg, between
        ``min_waypoints`` and ``max_waypoints`` (long legs round bends need more).
    margin : least clearance (m) to pipe and table. 4 mm: the ring clears the pipe by 2 cm when
        centred, and a learned co-axial band lets its centre stray about 1.2 cm, so a 1 cm
        margin contradicts the band (measured: the band legs then fail on the margin alone).
    init : ``"band"``, ``"replay"`` or ``"line"`` (module docstring).
    far_end_tolerance : (m, rad): how close to the far end's pose the last waypoint must be.
    subgoal_tolerance : (m, about rad): how close to a learned subgoal's pose a leg that is not
        the last must end (``LegProblem.goal_tolerance``). A subgoal is a roadmap state (5000
        states, neighbours up to 4 cm apart), so its pose is known only to about a centimetre;
        held exactly, a subgoal the replay put 2 mm from the pipe contradicts the margin
        (measured: most bend180 failures were such last legs).
    retry : a leg that fails is planned again from other guesses (:func:`guesses`: learned
        legs and the first leg), and a task whose band leg still fails is planned again with
        its approach on the home branch (:func:`plan_specs`).
    max_band_states : banded legs longer than this many replay states are planned in pieces
        (:func:`split_leg`; 0: never).
    seed : seed of the joint-space RRT's random configurations (:func:`_rrt_guess`).
    widen : a banded leg whose SQP fails from a guess is planned again from that guess with
        every zeta times ``widen`` before the next guess is tried (1: never). The replay
        widens a band the roadmap cannot hold (``PredictConfig.relax``); this is the same for
        the trajectory (measured, bend180 at eta 10: a co-axial leg through the turn stalls at
        the penalty limit 0.08 rad outside its orientation band from the band's own replay, and
        converges at 1.5). A plan records each leg's ``zeta_scale``.
    posture_weight : a leg started on the home branch (the ``"home"`` and ``"rrt"`` guesses, and
        the approach of the home-branch retry) is also pulled to end there, by the SQP's cost
        ``posture_weight * ||q_L - q_home||^2`` (``LegProblem.goal_posture``; 0: not pulled).
    sqp : the SQP settings.
    """

    n_waypoints: int = 0
    min_waypoints: int = 8
    max_waypoints: int = 40
    margin: float = 0.004
    init: str = "band"
    far_end_tolerance: tuple[float, float] = (0.01, 0.1)
    subgoal_tolerance: tuple[float, float] = (0.01, 0.1)
    retry: bool = True
    max_band_states: int = 20
    seed: int = 0
    posture_weight: float = 1.0
    widen: float = 1.5
    sqp: SQPConfig = field(default_factory=SQPConfig)

    def validate(self) -> None:
        """Raise ValueError naming a bad field."""
        if self.init not in INITS:
            raise ValueError(f"init: expected one of {INITS}, got {self.init!r}")
        if self.n_waypoints != 0 and self.n_waypoints < 2:
            raise ValueError(f"n_waypoints: expected 0 or >= 2, got {self.n_waypoints}")
        if not self.widen >= 1.0:
            raise ValueError(f"widen: expected a factor >= 1 (1: never widen), got {self.widen}")


class PlannedLeg(NamedTuple):
    """One SQP leg of a planned task."""

    kind: str  # "entry", "band" or "goal"
    goal: np.ndarray  # (6,) the target pose vector
    constraints: tuple[FeatureConstraint, ...]  # as held: zetas times zeta_scale
    result: SQPResult
    zeta_scale: float = 1.0  # the planner's widening of the band (``PlanConfig.widen``)


class TaskPlan(NamedTuple):
    """A planned task: the joint trajectory of every leg, and whether it succeeded."""

    q: np.ndarray  # (T, 6) all legs' waypoints, end to end
    legs: tuple[PlannedLeg, ...]
    reached_far_end: bool
    success: bool  # every leg converged and collision free (dense), far end reached, threaded
    reason: str
    seconds: float
    threaded: bool = False  # from the opening on, the pipe passes through the ring


class LegSpec(NamedTuple):
    """What one SQP leg is asked to do, before it is planned."""

    kind: str
    goal: np.ndarray  # (6,)
    constraints: tuple[FeatureConstraint, ...]
    path: np.ndarray  # (n, 6) the replay's poses for this leg (the initial guess)
    learned: bool = False  # the replay held a learned constraint here (collision alone counts)
    cost: FeatureCost | None = None  # a cost linear in pipe features (TO+MaxEnt's reward)
    outside: int = 0  # leading replay states with the pipe not through the ring (:func:`in_pipe`)


def leg_constraints(part: LearnedPartition, scale: float | None) -> tuple[FeatureConstraint, ...]:
    """The partition's band as SQP constraints (``scale``: the replay's widening; None: dropped)."""
    if part.columns.size == 0 or scale is None:
        return ()
    centre = part.band_centre
    return tuple(
        FeatureConstraint(TOOL_FEATURES[c], float(centre[k]), float(part.zeta[k] * scale))
        for k, c in enumerate(part.columns)
        if TOOL_FEATURES[c] != "collision"  # contact is the SQP's own clearance constraint
    )


def _partition(task: LearnedTask, j: int, finish: bool) -> LearnedPartition:
    return task.finish if finish else task.partitions[j]


RING_HOLE = CLAMP_RADIUS - CLAMP_TUBE  # m: the ring's inner radius


def in_pipe(features: np.ndarray) -> np.ndarray:
    """Which poses of raw tool features ``(n, >= 3)`` have the pipe through the ring: along the
    pipe (progress in (0, 1)) with the clamp's centre inside the ring's hole."""
    f = np.atleast_2d(features)
    return (f[:, 0] > 0.0) & (f[:, 0] < 1.0) & (f[:, 2] < RING_HOLE)


def _outside(features: np.ndarray) -> int:
    """How many leading poses have the pipe not through the ring."""
    inside = np.flatnonzero(in_pipe(features))
    return int(inside[0]) if len(inside) else len(features)


def leg_specs(task: LearnedTask, pred: Prediction, max_states: int = 0) -> list[LegSpec]:
    """The SQP legs of a replay: one per replayed leg, two where it enters its band late, and
    banded legs longer than ``max_states`` replay states split (:func:`split_leg`; 0: never)."""
    states = pred.roadmap.states[pred.visited]
    feats = pred.roadmap.features[pred.visited]
    owner = leg_of_step(pred)
    specs = []
    for j, leg in enumerate(pred.legs):
        steps = np.flatnonzero(owner == j) + 1  # visited indices this leg moved to
        if len(steps) == 0:
            continue
        first = steps[0] - 1
        part = _partition(task, j, leg.finish)
        cons = leg_constraints(part, leg.band_scale)
        path = states[first : steps[-1] + 1]
        if cons and not band_mask(feats[first : first + 1], part, leg.band_scale)[0]:
            inside = np.flatnonzero(band_mask(feats[steps], part, leg.band_scale))
            if len(inside) == 0:
                cons = ()  # the replay never entered the band: plan it unconstrained
            else:
                cut = int(inside[0]) + 1
                outside = _outside(feats[first : first + cut + 1])
                specs.append(LegSpec("entry", path[cut], (), path[: cut + 1], outside=outside))
                path, first = path[cut:], first + cut
        learned = part.columns.size > 0 and leg.band_scale is not None
        kind = "band" if cons else "goal"
        outside = _outside(feats[first : first + len(path)])
        spec = LegSpec(kind, path[-1], cons, path, learned, outside=outside)
        specs.extend(split_leg(spec, max_states))
    return specs


def split_leg(spec: LegSpec, max_states: int) -> list[LegSpec]:
    """A banded leg whose replay has more than ``max_states`` states, cut into equal pieces
    that end on replay states (inside the band), each held to the same band.

    One SQP leg along a whole bent pipe from a straight-line or resampled guess has to bend
    every waypoint at once, and stalls on its feature rows (measured on multibend: penalty
    limit at 0.4 rad off the band, 18 s); pieces of a few centimetres converge in a few
    iterations each.
    """
    n = len(spec.path)
    if spec.kind != "band" or max_states < 2 or n <= max_states:
        return [spec]
    pieces = int(np.ceil((n - 1) / (max_states - 1)))
    cuts = np.linspace(0, n - 1, pieces + 1).round().astype(int)
    return [
        spec._replace(goal=spec.path[b], path=spec.path[a : b + 1])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
    ]


def _resample(q: np.ndarray, n: int) -> np.ndarray:
    """``n`` configurations evenly spaced by index along ``q`` (linear interpolation)."""
    t = np.linspace(0.0, len(q) - 1, n)
    i = np.minimum(t.astype(int), len(q) - 2) if len(q) > 1 else np.zeros(n, int)
    if len(q) == 1:
        return np.repeat(q, n, axis=0)
    w = (t - i)[:, None]
    return (1 - w) * q[i] + w * q[i + 1]


def waypoints(spec: LegSpec, cfg: PlanConfig) -> int:
    """L of a leg: fixed, or one per replay state within bounds."""
    if cfg.n_waypoints:
        return cfg.n_waypoints
    return int(np.clip(len(spec.path), cfg.min_waypoints, cfg.max_waypoints))


TRACK_STEP = 0.01  # m (pose metric) between poses when a replay path is tracked densely


def _track(kin, world: PipeWorld, path: np.ndarray, q_start) -> tuple[np.ndarray, np.ndarray]:
    """IK along a replay path (one solution per state, from the previous one); where it loses
    the path, again along the path interpolated every ``TRACK_STEP``: roadmap moves of up to
    4 cm and 0.4 rad are long steps for damped least squares near a wrist limit (measured: 5
    of 20 poses of a straight-pipe band lost, none densely)."""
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


def _home_ik(kin, world: PipeWorld, spec: LegSpec, q_start) -> np.ndarray | None:
    """The IK solution of the leg's goal nearest the home posture (elbow up, tool down), its
    full-turn joints turned to the angles nearest ``q_start`` (:func:`nearest_turn`); None
    where IK misses it."""
    p, u = split(spec.goal, world.weight)
    home = home_posture(kin, u[None])
    res = solve_ik(kin, p, u, home[0], restarts=0, posture=home[0])
    return nearest_turn(res.q[0], q_start) if res.success[0] else None


def _posture_line(spec: LegSpec, q_start, cfg: PlanConfig, q_goal):
    """The straight joint line to ``q_goal`` (:func:`_home_ik`), or None where IK missed it.
    For free legs: the replay, tracked from where the arm is, keeps the arm on its branch, and
    an entry leg may end with the elbow at its limit, from where the band's legs cannot follow
    the pipe (measured: 2 of 3 failures on bend180, seed 2, began so)."""
    return None if q_goal is None else np.linspace(q_start, q_goal, waypoints(spec, cfg))


def _rrt_guess(scene, q_start, cfg: PlanConfig, q_goal):
    """A collision-free joint path to ``q_goal`` (:func:`_home_ik`) from the joint-space RRT
    (:func:`cbnirl.sim.arm.joint_rrt.connect`), resampled by length to ``cfg.max_waypoints``;
    None where IK or the RRT finds none. For a first leg that must change IK branch next to
    the pipe (module docstring of :mod:`cbnirl.sim.arm.joint_rrt`)."""
    if q_goal is None:
        return None
    path = connect(scene, q_start, q_goal, seed=cfg.seed)
    return None if path is None else resample_by_length(path, cfg.max_waypoints)


def resample_by_length(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` configurations evenly spaced by joint-space length along the polyline ``path``."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, path[:, j]) for j in range(path.shape[1])])


def _initial(
    kin, world, scene, spec: LegSpec, q_start, cfg: PlanConfig, init: str, approach, home=None
):  # fmt: skip
    """The initial guess of ``init`` (None: the SQP's straight line); ``home``, a function
    giving :func:`_home_ik` (computed at most once per leg by :func:`_plan_spec`)."""
    if home is None:
        home = lambda: _home_ik(kin, world, spec, q_start)  # noqa: E731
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


def _tracked(kin, world: PipeWorld, path: np.ndarray, q_start) -> np.ndarray | None:
    """IK along a replay path from ``q_start`` (:func:`_track`), with the poses IK missed
    filled in from their tracked neighbours; None where it lost half the path."""
    q, ok = _track(kin, world, path, q_start)
    ok[0] = True  # the leg's first pose is where the arm is
    q[0] = q_start
    if ok.mean() < 0.5:
        return None  # IK lost the path: let the planner start from its straight line
    # A pose IK missed (a wrist limit round a tight bend, say) is filled in from its tracked
    # neighbours: a guess the SQP repairs beats the straight line (measured: such legs failed
    # on the band from the line, and converged from the filled-in replay).
    idx = np.arange(len(q))
    return np.column_stack([np.interp(idx, idx[ok], q[ok, j]) for j in range(6)])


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


def _same_guess(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def guesses(spec: LegSpec, cfg: PlanConfig, first: bool) -> tuple[str, ...]:
    """The initial guesses a leg is planned from, in turn, until one succeeds: ``cfg.init``'s;
    with ``cfg.retry``, then the line for a learned leg (or with ``init="replay"``), and the
    line, the home branch (:func:`_posture_line`) and the joint-space RRT's path to it
    (:func:`_rrt_guess`) for the ``first`` leg, the one from the initial pose, and for any
    other approach (a free leg mostly outside the pipe: :func:`is_approach`).

    The retry of learned legs: the tracked replay and the line each won on some poses. The
    first leg's: from a random initial pose beside or below the pipe, the replay up to the pipe,
    the line and the home branch each were the one that converged on some bend180 poses (seed
    0: poses 4 and 5 of 100, one each); the RRT, where the arm starts on an IK branch far from
    the home posture (bend180, seed 0: 4 of 5 such first legs that failed from the others
    converged from it), for a first leg whose replay runs mostly outside the pipe (the RRT plans
    round the pipe, not through it: along it, it would only add a failing SQP run to a baseline
    such as TO+BN-IRL at eta 1e-3, one leg through the whole pipe). A task with several
    subgoals before the pipe (CBN-IRL at eta 10) has approaches after the first leg, and they
    fail as first legs do (measured, 100 poses each: 4 bend90, 4 bend180 and 3 multibend
    failures were the second or third leg, colliding or short of its goal; the retries planned
    10 of them). Free legs along the pipe are planned once: a retry there doubled the cost of
    every failing baseline leg (multibend TO+BN-IRL: 16 s a pose).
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
    """A free leg whose replay runs mostly outside the pipe (:func:`in_pipe`)."""
    return not spec.constraints and 2 * spec.outside >= len(spec.path)


def _plan_spec(
    spec: LegSpec, world, q_now, cfg: PlanConfig, scene, kin, last: bool, approach: bool,
    first: bool = False,
):  # fmt: skip
    """One leg from ``q_now``, from each of :func:`guesses` in turn until one converges (a
    banded leg's guess, again with its band widened: ``PlanConfig.widen``). An ``approach``
    leg (free, before any band) starts from :func:`_posture_line` instead of the replay.
    Returns the SQP result and the zeta scale it held."""
    p, u = split(spec.goal, world.weight)
    inits = guesses(spec, cfg, first)
    result, tried, scale = None, [], 1.0
    home = functools.cache(lambda: _home_ik(kin, world, spec, q_now))  # one IK per leg
    for init in inits:
        initial = _initial(kin, world, scene, spec, q_now, cfg, init, approach, home)
        # A guess on the home branch is also the leg's end: the goal pose leaves the roll
        # free, and the displacement cost alone turns it back to the start's.
        on_home = approach or init in ("home", "rrt")
        posture = home() if on_home and cfg.posture_weight else None
        if any(_same_guess(initial, t) and _same_guess(posture, pt) for t, pt in tried):
            continue  # the same guess again (the replay fell back to the line)
        tried.append((initial, posture))
        problem = LegProblem(
            scene=scene,
            kin=kin,
            q0=q_now,
            goal_position=p,
            goal_axis=u,
            constraints=spec.constraints,
            pipe=world.pipe,
            start=world.start_position,
            n_waypoints=waypoints(spec, cfg) if initial is None else len(initial),
            margin=cfg.margin,
            initial=initial,
            goal_tolerance=(0.0, 0.0) if last else cfg.subgoal_tolerance,
            feature_cost=spec.cost,
            goal_posture=posture,
            posture_weight=cfg.posture_weight,
        )
        result = plan_leg(problem, cfg.sqp)
        if result.success or result.reason.startswith("infeasible"):
            break
        if spec.constraints and cfg.widen > 1.0:
            wide = replace(problem, constraints=widened(spec.constraints, cfg.widen))
            wide_result = plan_leg(wide, cfg.sqp)
            if wide_result.success:
                result, scale = wide_result, cfg.widen
                break
    return result, scale


def widened(constraints: tuple[FeatureConstraint, ...], factor: float):
    """The constraints with every zeta times ``factor``."""
    return tuple(c._replace(zeta=c.zeta * factor) for c in constraints)


def plan_specs(
    specs: list[LegSpec],
    world: PipeWorld,
    q0: np.ndarray,
    cfg: PlanConfig,
    scene: ArmScene,
    kin: ArmKinematics,
) -> TaskPlan:
    """Plan legs one after another from ``q0``; stop at the first that fails. If a band leg fails
    and ``cfg.retry``, plan them all again with the free legs before the first band started on
    the home branch (:func:`_posture_line`): the arm configuration they end in decides whether
    the band's legs can follow the pipe, and neither start wins everywhere (measured, 16 poses each:
    the home branch rescued 1 of 3 bend180 failures at seed 2 and caused 2 on bend90 at seed 3).
    """
    t0 = time.perf_counter()
    plan = _plan_chain(specs, world, q0, cfg, scene, kin, False)
    # The home branch is for band legs that cannot follow the pipe from the arm configuration
    # the approach left: after any other failure (and without a band: BN-IRL, the baselines)
    # there is nothing for it to rescue, and a failing chain would cost twice.
    has_approach = len(specs) > 1 and not specs[0].constraints
    band_failed = any(not leg.result.success and leg.kind == "band" for leg in plan.legs)
    if band_failed and cfg.retry and has_approach:
        again = _plan_chain(specs, world, q0, cfg, scene, kin, True)
        if again.success:
            plan = again
    return plan._replace(seconds=time.perf_counter() - t0)


def _plan_chain(specs, world, q0, cfg: PlanConfig, scene, kin, home_branch: bool) -> TaskPlan:
    t0 = time.perf_counter()
    q_now, qs, legs, reason = np.asarray(q0, float), [np.asarray(q0, float)[None]], [], ""
    for i, spec in enumerate(specs):
        last = i == len(specs) - 1
        approach = home_branch and not last and not any(s.constraints for s in specs[: i + 1])
        result, scale = _plan_spec(spec, world, q_now, cfg, scene, kin, last, approach, i == 0)
        held = widened(spec.constraints, scale) if scale != 1.0 else spec.constraints
        legs.append(PlannedLeg(spec.kind, spec.goal, held, result, scale))
        if not result.success:
            reason = (
                f"leg {len(legs)} ({spec.kind}): {result.reason or 'collision between waypoints'}"
            )
            break
        qs.append(result.q[1:])
        q_now = result.q[-1]
    q = np.vstack(qs)
    reached = _at_far_end(scene, world, q[-1], cfg.far_end_tolerance)
    threaded = is_threaded(kin, world, q, cfg.far_end_tolerance[0])
    if not reason and not reached:
        reason = "the last leg ends short of the far end"
    if not reason and not threaded:
        reason = "the clamp reaches the far end without the pipe passing through it"
    success = not reason
    seconds = time.perf_counter() - t0
    return TaskPlan(q, tuple(legs), reached, success, reason, seconds, threaded)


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
    tolerance, not exactly (measured: a multibend pass that ended 1.4 um short failed a test of
    progress >= 1 - 1e-6).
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


def _at_far_end(scene: ArmScene, world: PipeWorld, q, tolerance) -> bool:
    p, u = scene.clamp_pose(q)
    goal_p, goal_u = split(world.goal, world.weight)
    angle = float(np.arccos(np.clip(np.dot(u, goal_u), -1.0, 1.0)))
    return bool(np.linalg.norm(p - goal_p) <= tolerance[0] and angle <= tolerance[1])


def plan_task(
    task: LearnedTask,
    world: PipeWorld,
    q0: np.ndarray,
    predict_cfg: PredictConfig,
    cfg: PlanConfig | None = None,
    scene: ArmScene | None = None,
    kin: ArmKinematics | None = None,
    build_roadmap: RoadmapBuilder = build_tool_roadmap,
) -> tuple[TaskPlan, Prediction]:
    """TO + a learned task (CBN-IRL with its constraints, BN-IRL without) from arm pose ``q0``.

    ``world`` must start at the clamp pose of ``q0``; the replay maps the subgoals, the SQP
    plans each leg. Returns the plan and the replay it came from. ``build_roadmap`` builds the
    replay's roadmap (:func:`~cbnirl.inference.replay.tool.predict_pipe`'s ``build``).
    """
    cfg = cfg or PlanConfig()
    cfg.validate()
    scene = scene or ArmScene(world.pipe)
    kin = kin or ArmKinematics()
    pred = predict_pipe(task, world, predict_cfg, build=build_roadmap)
    if not pred.reached_goal:
        plan = TaskPlan(np.asarray(q0)[None], (), False, False, "the replay did not reach", 0.0)
        return plan, pred
    specs = leg_specs(task, pred, cfg.max_band_states)
    return plan_specs(specs, world, q0, cfg, scene, kin), pred


def plan_far_end(
    world: PipeWorld,
    q0: np.ndarray,
    cfg: PlanConfig | None = None,
    scene: ArmScene | None = None,
    kin: ArmKinematics | None = None,
) -> TaskPlan:
    """TO + Human (the paper's hand-written baseline): one leg to the far end, aligned, with
    clearance from pipe and table and nothing else."""
    cfg = cfg or PlanConfig()
    cfg.validate()
    scene = scene or ArmScene(world.pipe)
    kin = kin or ArmKinematics()
    spec = LegSpec("goal", world.goal, (), np.vstack([world.start, world.goal]))
    # One guess, TrajOpt's straight line: the hand-written baseline has no replay to start from.
    line = replace(cfg, init="line", retry=False)
    return plan_specs([spec], world, q0, line, scene, kin)
