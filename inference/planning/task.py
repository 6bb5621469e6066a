"""Trajectory optimisation of a learned task on a pipe, and TO + Human (docs/architecture.md,
"SQP planner (arm)": the sequence of subgoals and active constraints feeds the SQP planner).

A task's subgoals are first mapped into the new pipe world by the discrete replay
(:mod:`cbnirl.inference.replay.tool`): each partition's subgoal goes to the reachable state with
the nearest features inside its band. Each replayed leg becomes one or more SQP legs
(:mod:`cbnirl.inference.planning.legs`), started from initial guesses
(:mod:`cbnirl.inference.planning.guesses`) and planned one after another by
:func:`cbnirl.sim.sqp.solver.plan_leg` (:mod:`cbnirl.inference.planning.solve`); the plan
succeeds where every leg converges, the clamp ends at the far end and the pipe passes through
the ring (:mod:`cbnirl.inference.planning.checks`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from cbnirl.inference.planning.config import PlanConfig, TaskPlan
from cbnirl.inference.planning.legs import LegSpec, leg_specs
from cbnirl.inference.planning.solve import plan_specs
from cbnirl.inference.replay.predict import PredictConfig, Prediction
from cbnirl.inference.replay.task import LearnedTask
from cbnirl.inference.replay.tool import predict_pipe
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import RoadmapBuilder, build_tool_roadmap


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
