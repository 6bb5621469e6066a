"""Trajectory optimisation of a learned task on a pipe (docs/architecture.md, "SQP planner (arm)").

:func:`plan_task` (TO + a learned task) and :func:`plan_far_end` (TO + Human) are in
:mod:`~cbnirl.inference.planning.task`; their settings and results in
:mod:`~cbnirl.inference.planning.config`; the SQP legs of a replay in
:mod:`~cbnirl.inference.planning.legs`; their initial guesses in
:mod:`~cbnirl.inference.planning.guesses`; planning the legs in turn, with retries, in
:mod:`~cbnirl.inference.planning.solve`; the checks of a planned path in
:mod:`~cbnirl.inference.planning.checks`.
"""

from cbnirl.inference.planning.checks import DENSE_STEP, at_far_end, dense_path, is_threaded
from cbnirl.inference.planning.config import INITS, PlanConfig, PlannedLeg, TaskPlan
from cbnirl.inference.planning.guesses import guesses, is_approach, resample_by_length
from cbnirl.inference.planning.legs import (
    RING_HOLE,
    LegSpec,
    in_pipe,
    leg_constraints,
    leg_specs,
    split_leg,
    waypoints,
)
from cbnirl.inference.planning.solve import plan_specs, widened
from cbnirl.inference.planning.task import plan_far_end, plan_task

__all__ = [
    "DENSE_STEP",
    "INITS",
    "RING_HOLE",
    "LegSpec",
    "PlanConfig",
    "PlannedLeg",
    "TaskPlan",
    "at_far_end",
    "dense_path",
    "guesses",
    "in_pipe",
    "is_approach",
    "is_threaded",
    "leg_constraints",
    "leg_specs",
    "plan_far_end",
    "plan_specs",
    "plan_task",
    "resample_by_length",
    "split_leg",
    "waypoints",
    "widened",
]
