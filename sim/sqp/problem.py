"""The data of one leg's SQP planner (:mod:`cbnirl.sim.sqp.solver`): the problem, the settings, the
result, and their validation.

:class:`LegProblem` normalises and checks its inputs once, at construction (joint angles inside
the UR5e's limits, 3-vectors finite, the goal axis made unit, feature names known, ``zeta >= 0``,
the initial trajectory's shape); :class:`SQPConfig` holds the trust-region, penalty and tolerance
settings (TrajOpt's defaults where it has one); :class:`SQPResult` is what
:func:`~cbnirl.sim.sqp.solver.plan_leg` returns, with its :class:`Violations` and :class:`QPSize`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.arm.ur5e import UR5E_LIMITS
from cbnirl.sim.tool.centerline import PIPE_FEATURES, Pipe

JOINT_LOWER = np.array([lo for lo, _ in UR5E_LIMITS])  # rad, per joint
JOINT_UPPER = np.array([hi for _, hi in UR5E_LIMITS])


class FeatureConstraint(NamedTuple):
    """``|f(q_t) - f_hat| <= zeta`` for a pipe feature ``name``."""

    name: str
    f_hat: float
    zeta: float


class FeatureCost(NamedTuple):
    """A cost ``sum_t sum_k weights[k] * f_k(q_t)`` over waypoints 2..L, linear in the pipe
    features ``names`` (e.g. a learned reward's negative,
    :mod:`cbnirl.inference.baselines.arm_maxent`)."""

    names: tuple[str, ...]
    weights: np.ndarray  # (K,) per unit of each feature


@dataclass(frozen=True, eq=False)
class LegProblem:
    """One leg: from ``q0`` to a clamp pose under active feature constraints.

    Parameters
    ----------
    scene : ArmScene
        The MuJoCo scene (its pipe and the table are the obstacles).
    kin : ArmKinematics
        The differentiable kinematics.
    q0 : array (6,)
        The start configuration (waypoint 1, fixed).
    goal_position, goal_axis : array (3,)
        The clamp pose ``(p*, u*)`` at waypoint L.
    constraints : sequence of FeatureConstraint or (name, f_hat, zeta)
        The active feature constraints, held at waypoints 2..L.
    pipe : Pipe, optional
        The pipe the features refer to (default: the scene's).
    start : array (3,), optional
        The task's start position ``s_0`` for ``distance_from_pipe`` (default: the clamp centre
        at ``q0``).
    n_waypoints : int
        L, at least 2.
    margin : float
        Least signed distance (m) to the environment.
    symmetric : bool
        The ring is symmetric: ``u* `` and ``-u*`` are the same goal (default: the sign matters).
    initial : array (L, 6), optional
        The initial trajectory (default: linear interpolation from ``q0`` to an IK solution of
        the goal from ``q0``); its first row is replaced by ``q0``.
    feature_cost : FeatureCost, optional
        A cost linear in pipe features, added to the displacement cost (default: none).
    goal_posture : array (6,), optional
        A configuration the last waypoint is pulled towards by the cost
        ``posture_weight * ||q_L - goal_posture||^2`` (as given: no angle is wrapped). The
        goal pose leaves the roll about the ring axis free, and the displacement cost alone
        ends a leg at the roll nearest ``q0``; this chooses it (default: none).
    posture_weight : float
        The weight of that cost (per rad^2), >= 0.
    goal_tolerance : (float, float)
        How far the last waypoint may be from the goal: per position component (m) and per
        axis component normal to ``u*`` (about rad). (0, 0), the default, is the exact pose; a
        learned subgoal is a roadmap state, known only to the roadmap's resolution, and where
        it lies within ``margin`` of the pipe an exact goal contradicts the clearance.
    """

    scene: ArmScene
    kin: ArmKinematics
    q0: np.ndarray
    goal_position: np.ndarray
    goal_axis: np.ndarray
    constraints: Sequence[FeatureConstraint | tuple[str, float, float]] = ()
    pipe: Pipe | None = None
    start: np.ndarray | None = None
    n_waypoints: int = 20
    margin: float = 0.01
    symmetric: bool = False
    initial: np.ndarray | None = None
    feature_cost: FeatureCost | None = None
    goal_tolerance: tuple[float, float] = (0.0, 0.0)
    goal_posture: np.ndarray | None = None
    posture_weight: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise once here
        q0 = np.asarray(self.q0, float).reshape(-1)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be 6 finite joint angles, got {self.q0!r}")
        # A previous leg's end may overshoot a limit by the QP's tolerance: clip within 1e-7.
        if np.any(q0 < JOINT_LOWER - 1e-7) or np.any(q0 > JOINT_UPPER + 1e-7):
            raise ValueError(f"q0 {q0} is outside the joint limits")
        set_(self, "q0", np.clip(q0, JOINT_LOWER, JOINT_UPPER))
        tol = tuple(float(t) for t in self.goal_tolerance)
        if len(tol) != 2 or not all(t >= 0 for t in tol):
            raise ValueError(f"goal_tolerance must be two numbers >= 0, got {self.goal_tolerance}")
        set_(self, "goal_tolerance", tol)
        set_(self, "goal_position", _vector3(self.goal_position, "goal_position"))
        axis = _vector3(self.goal_axis, "goal_axis")
        if np.linalg.norm(axis) < 1e-9:
            raise ValueError("goal_axis must be non-zero")
        set_(self, "goal_axis", axis / np.linalg.norm(axis))
        if int(self.n_waypoints) < 2:
            raise ValueError(f"n_waypoints must be at least 2, got {self.n_waypoints}")
        if not self.margin >= 0:
            raise ValueError(f"margin must be >= 0, got {self.margin}")
        cons = tuple(FeatureConstraint(str(n), float(f), float(z)) for n, f, z in self.constraints)
        for c in cons:
            if c.name not in PIPE_FEATURES:
                raise ValueError(f"unknown feature {c.name!r}; choose from {PIPE_FEATURES}")
            if not c.zeta >= 0:
                raise ValueError(f"zeta of {c.name} must be >= 0, got {c.zeta}")
        set_(self, "constraints", cons)
        if self.pipe is None:
            set_(self, "pipe", self.scene.pipe)
        if cons and self.pipe is None:
            raise ValueError("feature constraints need a pipe (none given, none in the scene)")
        if self.initial is not None:
            init = np.array(self.initial, float)
            if init.shape != (self.n_waypoints, 6):
                raise ValueError(f"initial must be ({self.n_waypoints}, 6), got {init.shape}")
            set_(self, "initial", init)
        if self.feature_cost is not None:
            set_(self, "feature_cost", _feature_cost(self.feature_cost, self.pipe))
        if self.goal_posture is not None:
            posture = np.asarray(self.goal_posture, float).reshape(-1)
            if posture.shape != (6,) or not np.all(np.isfinite(posture)):
                raise ValueError(f"goal_posture must be 6 finite joint angles, got {posture}")
            set_(self, "goal_posture", posture)
        if not (np.isfinite(self.posture_weight) and self.posture_weight >= 0):
            raise ValueError(f"posture_weight must be finite and >= 0, got {self.posture_weight}")


def _feature_cost(cost: FeatureCost, pipe: Pipe | None) -> FeatureCost:
    """``cost`` checked (known features, one finite weight each, a pipe to measure them on)."""
    names = tuple(str(n) for n in cost.names)
    weights = np.asarray(cost.weights, float).reshape(-1)
    unknown = [n for n in names if n not in PIPE_FEATURES]
    if unknown:
        raise ValueError(f"feature_cost: unknown features {unknown}; choose from {PIPE_FEATURES}")
    if weights.shape != (len(names),) or not np.all(np.isfinite(weights)):
        raise ValueError(f"feature_cost: expected {len(names)} finite weights, got {cost.weights}")
    if pipe is None:
        raise ValueError("feature_cost needs a pipe (none given, none in the scene)")
    return FeatureCost(names, weights)


def _vector3(x: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(x, float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {x!r}")
    return v


@dataclass(frozen=True)
class SQPConfig:
    """Settings of :func:`~cbnirl.sim.sqp.solver.plan_leg` (TrajOpt's defaults where it has one)."""

    trust_init: float = 0.1  # rad, box half-width per joint and waypoint
    trust_min: float = 1e-4  # below this the model is trusted nowhere: stop
    trust_max: float = 1.0
    improve_ratio: float = 0.25
    shrink: float = 0.1
    expand: float = 1.5
    mu_init: float = 10.0
    mu_factor: float = 10.0
    # Over the whole leg, dense rounds included (mu <= 10 * 10^3). Converged legs do not need
    # mu above 10^3 (TrajOpt allows 5 increases), and QPs at higher mu are ill-conditioned and
    # slow where the leg fails anyway.
    mu_increases: int = 3
    tol: float = 1e-4  # goal (m, and axis components) and features (their units)
    collision_tol: float = 1e-3  # m: a millimetre inside the margin is still clear
    # Converged when the model promises less than this (TrajOpt's min_approx_improve) ...
    # Smaller values let band legs creep on for many accepted steps of negligible improvement.
    min_model_improve: float = 1e-4
    min_model_improve_frac: float = 1e-5  # ... or less than this fraction of the merit
    max_qp_solves: int = 300
    # Linearisations at one mu (TrajOpt's max_iter, 50). A leg that still violates a
    # constraint after them goes on at the next mu; one that satisfies them all ends there.
    max_iterations: int = 50
    cutoff_buffer: float = 0.04  # m: pairs within clearance + buffer are linearised
    max_pairs: int = 4  # collision rows per collision point
    self_margin: float = 0.005  # m: least distance between the arm's own parts
    dense_step: float = 0.02  # rad of the largest joint motion between dense samples
    dense_rounds: int = 5  # times the dense check may add points and re-optimise
    qp_eps: float = 1e-8  # proxsuite's absolute tolerance
    # proxsuite's outer (augmented Lagrangian) iterations per QP, and its inner (semismooth
    # Newton) iterations per outer one. A QP stopped by either counts as failed (the box
    # shrinks). Solved QPs stay well below both caps, which bound a rare ill-conditioned QP at
    # 75,000 inner iterations (proxsuite's default caps allow millions).
    qp_max_iter: int = 500
    qp_max_iter_in: int = 150
    ik_restarts: int = 5  # for the default initial trajectory


class Violations(NamedTuple):
    """Largest constraint violation of each kind (0 when satisfied)."""

    goal: float  # m or axis component
    features: float  # the feature's unit beyond zeta
    collision: float  # m inside the clearance
    limits: float  # rad outside the joint limits


class QPSize(NamedTuple):
    """The QP's dimensions (the last one solved)."""

    variables: int  # joint steps 6 (L - 1) plus slacks
    equality: int
    inequality: int  # linearised constraint rows (padding included)
    box: int  # every variable is boxed (trust region and limits; slacks >= 0)


class SQPResult(NamedTuple):
    """What :func:`~cbnirl.sim.sqp.solver.plan_leg` found. ``q`` is a solution only where
    ``converged``."""

    q: np.ndarray  # (L, 6)
    converged: bool  # all constraints within tolerance at the waypoints (and dense points)
    violations: Violations
    dense_collision_free: bool  # the dense check between waypoints passed
    iterations: int  # linearisations
    qp_solves: int
    seconds: float
    cost: float  # sum ||q_{t+1} - q_t||^2
    reason: str  # why not converged or not collision free ("" if both hold)
    mu: float  # the final penalty weight
    dense_points: int  # collision points added between waypoints
    qp_size: QPSize
    feature_cost: float = 0.0  # the problem's FeatureCost at q (0 without one)
    posture_cost: float = 0.0  # posture_weight ||q_L - goal_posture||^2 (0 without a posture)

    @property
    def success(self) -> bool:
        """Converged and collision free between waypoints."""
        return self.converged and self.dense_collision_free
