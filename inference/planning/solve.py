"""Planning the SQP legs of a task one after another, with retries from other guesses, widened
bands and the home branch (docs/architecture.md, "SQP planner (arm)")."""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np

from cbnirl.inference.planning.checks import at_far_end, is_threaded
from cbnirl.inference.planning.config import PlanConfig, PlannedLeg, TaskPlan
from cbnirl.inference.planning.guesses import guesses, home_ik, initial_guess, same_guess
from cbnirl.inference.planning.legs import LegSpec, waypoints
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.sqp.solver import FeatureConstraint, LegProblem, plan_leg
from cbnirl.sim.tool.space import split


def _plan_spec(
    spec: LegSpec, world, q_now, cfg: PlanConfig, scene, kin, last: bool, approach: bool,
    first: bool = False,
):  # fmt: skip
    """One leg from ``q_now``, from each of
    :func:`~cbnirl.inference.planning.guesses.guesses` in turn until one converges (a banded
    leg's guess, again with its band widened: ``PlanConfig.widen``). An ``approach`` leg (free,
    before any band) starts from the straight joint line to the home branch instead of the
    replay. Returns the SQP result and the zeta scale it held."""
    p, u = split(spec.goal, world.weight)
    inits = guesses(spec, cfg, first)
    result, tried, scale = None, [], 1.0
    home = functools.cache(lambda: home_ik(kin, world, spec, q_now))  # one IK per leg
    for init in inits:
        initial = initial_guess(kin, world, scene, spec, q_now, cfg, init, approach, home)
        # A guess on the home branch is also the leg's end: the goal pose leaves the roll
        # free, and the displacement cost alone turns it back to the start's.
        on_home = approach or init in ("home", "rrt")
        posture = home() if on_home and cfg.posture_weight else None
        if any(same_guess(initial, t) and same_guess(posture, pt) for t, pt in tried):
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
    the home branch (:mod:`cbnirl.inference.planning.guesses`): the arm configuration they end
    in decides whether the band's legs can follow the pipe, and neither start wins everywhere
    (the home branch rescues some failures and causes others), so the retry is kept only where
    it succeeds.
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
    reached = at_far_end(scene, world, q[-1], cfg.far_end_tolerance)
    threaded = is_threaded(kin, world, q, cfg.far_end_tolerance[0])
    if not reason and not reached:
        reason = "the last leg ends short of the far end"
    if not reason and not threaded:
        reason = "the clamp reaches the far end without the pipe passing through it"
    success = not reason
    seconds = time.perf_counter() - t0
    return TaskPlan(q, tuple(legs), reached, success, reason, seconds, threaded)
