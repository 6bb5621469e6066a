"""Settings and results of a planned task (docs/architecture.md, "SQP planner (arm)")."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cbnirl.sim.sqp.solver import FeatureConstraint, SQPConfig, SQPResult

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
        margin contradicts the band and its legs fail on the margin alone.
    init : ``"band"``, ``"replay"`` or ``"line"`` (:mod:`cbnirl.inference.planning.guesses`).
    far_end_tolerance : (m, rad): how close to the far end's pose the last waypoint must be.
    subgoal_tolerance : (m, about rad): how close to a learned subgoal's pose a leg that is not
        the last must end (``LegProblem.goal_tolerance``). A subgoal is a roadmap state (5000
        states, neighbours up to 4 cm apart), so its pose is known only to about a centimetre;
        held exactly, a subgoal the replay put 2 mm from the pipe contradicts the margin.
    retry : a leg that fails is planned again from other guesses
        (:func:`~cbnirl.inference.planning.guesses.guesses`: learned legs and the first leg),
        and a task whose band leg still fails is planned again with its approach on the home
        branch (:func:`~cbnirl.inference.planning.solve.plan_specs`).
    max_band_states : banded legs longer than this many replay states are planned in pieces
        (:func:`~cbnirl.inference.planning.legs.split_leg`; 0: never).
    seed : seed of the joint-space RRT's random configurations (the ``"rrt"`` guess).
    widen : a banded leg whose SQP fails from a guess is planned again from that guess with
        every zeta times ``widen`` before the next guess is tried (1: never). The replay
        widens a band the roadmap cannot hold (``PredictConfig.relax``); this is the same for
        the trajectory: a co-axial leg through a turn can stall at the penalty limit just
        outside its orientation band from the band's own replay, and converge with the band
        widened. A plan records each leg's ``zeta_scale``.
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
