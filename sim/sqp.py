"""SQP trajectory optimisation of one leg of the arm task (DESIGN.md, "SQP planner (arm)").

A joint-space trajectory ``q_1 .. q_L`` of the UR5e, ``q_1`` fixed at the start, minimises
``sum ||q_{t+1} - q_t||^2`` subject to

* the clamp pose at ``q_L`` equal to the goal: 3 position rows, and 2 axis rows ``u . e_1 = 0``,
  ``u . e_2 = 0`` with ``e_1, e_2`` a basis normal to ``u*`` (the components of ``u x u*``), plus,
  unless the caller says the ring is symmetric, ``u . u* >= 0`` (which of ``+-u*``);
* ``|f_k(q_t) - f_hat_k| <= zeta_k`` for every active feature constraint and ``t = 2..L`` (a
  side that lies outside the feature's range, e.g. ``f >= -0.1`` for a distance, is dropped);
* signed distance ``>= margin`` for every environment pair (pipe, table) and ``>= self_margin``
  for the arm's and tool's self pairs, at each waypoint and at extra points added between
  waypoints by the dense check;
* joint limits.

TrajOpt's scheme (Schulman et al. 2014), with its defaults: linearise the constraints (features
through pytorch-kinematics by autograd, :mod:`cbnirl.sim.tool_features_torch`; distances through
MuJoCo, :mod:`cbnirl.sim.collision_distance`), solve one QP in a box trust region, accept the
step if the true improvement of the l1 merit ``cost + mu * sum(violations)`` is at least 0.25 of
the model's (then the box grows x1.5) and shrink the box x0.1 otherwise; when the model promises
no more improvement and constraints are still violated, multiply mu by 10, at most 5 times.

Slacks. The nonlinear constraints enter the QP as l1 penalties: each row asks
``g_i + G_i dq <= s_k``, ``s_k >= 0``, and the QP minimises ``cost + mu * sum_k s_k``, so it is
feasible whatever the linearisation says. Rows share a slack per *group*: one per goal component
(its ``+`` and ``-`` rows), one per waypoint for all its feature rows, one per collision point
for all its pair rows. A group's violation is its largest row's (``max(0, max_i g_i)``); the
merit sums groups. Sharing keeps the QP small (proxsuite's dense solve grows with the variable
count) at the price of an l-infinity penalty within a group, which is still exact for a large
enough mu (mu above the sum of the group's multipliers instead of the largest).

Second-order correction. Stepping along the goal manifold leaves a second-order goal residual
that the l1 merit (weighted by mu) punishes more than the step saves (the Maratos effect): the
trust region then shrinks and grows in cycles, about 60 linearisations on the straight-pipe
leg. A rejected step is retried once with its last waypoint corrected back onto the linearised
goal (:func:`goal_correction`), which brings that leg to ~14 linearisations.

Tolerances: 1e-4 for the goal (m, and axis components) and the features; 1e-3 m for collision
rows (a millimetre inside a 1 cm margin is still clear, and the closest pair can switch between
iterations, which makes the last fraction of a millimetre slow; the converged straight-pipe
legs measured no collision violation at all).

Collision rows. At each collision point the pairs closer than ``clearance + cutoff_buffer`` are
measured, and the ``max_pairs`` most critical (largest ``clearance - d``) get rows; the rest are
padded with inactive rows so the QP keeps its shape between iterations (then proxsuite is
updated and warm-started rather than rebuilt). The true merit uses every pair, so a pair left
out that the step pushes into the margin shows up in the ratio test and the step is rejected.

Between waypoints. After convergence the trajectory is checked densely (every ``dense_step``
rad of the largest joint motion) with :meth:`ArmScene.in_collision`. Each segment with a
colliding sample gets a collision point at its worst sample, at the configuration
``(1 - s) q_t + s q_{t+1}``: its rows' gradient splits between the two waypoints as ``1 - s``
and ``s``; then the optimisation continues (at most ``dense_rounds`` times).

Threads: proxsuite's dense solver uses OpenMP; with two busy cores its default of one thread
per core made each QP 3-4 times slower. ``torch.set_num_threads(1)`` (the tests and benchmark
call it) sets the OpenMP runtime proxsuite shares with torch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import proxsuite
import torch

from cbnirl.sim.arm_scene import CLAMP_MOUNT, ArmScene
from cbnirl.sim.collision_distance import CollisionDistance
from cbnirl.sim.ik import solve_ik, tool_forward
from cbnirl.sim.kinematics import ArmKinematics
from cbnirl.sim.pipes import PIPE_FEATURES, Pipe
from cbnirl.sim.tool_features_torch import (
    FEATURE_RANGES,
    feature_jacobian,
    pipe_features_torch,
)
from cbnirl.sim.ur5e import UR5E_LIMITS

GOAL, FEATURES, COLLISION = 0, 1, 2  # constraint kinds
KINDS = ("goal", "features", "collision")
_LOWER = np.array([lo for lo, _ in UR5E_LIMITS])
_UPPER = np.array([hi for _, hi in UR5E_LIMITS])
_INF = 1e20  # proxsuite's "no bound"
_INACTIVE = -1.0  # value of a padding row: never binding (g <= s with s >= 0)


class FeatureConstraint(NamedTuple):
    """``|f(q_t) - f_hat| <= zeta`` for a pipe feature ``name``."""

    name: str
    f_hat: float
    zeta: float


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

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise once here
        q0 = np.asarray(self.q0, float).reshape(-1)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be 6 finite joint angles, got {self.q0!r}")
        if np.any(q0 < _LOWER) or np.any(q0 > _UPPER):
            raise ValueError(f"q0 {q0} is outside the joint limits")
        set_(self, "q0", q0)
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


def _vector3(x: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(x, float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {x!r}")
    return v


@dataclass(frozen=True)
class SQPConfig:
    """Settings of :func:`plan_leg` (TrajOpt's defaults where it has one)."""

    trust_init: float = 0.1  # rad, box half-width per joint and waypoint
    trust_min: float = 1e-4  # below this the model is trusted nowhere: stop
    trust_max: float = 1.0
    improve_ratio: float = 0.25
    shrink: float = 0.1
    expand: float = 1.5
    mu_init: float = 10.0
    mu_factor: float = 10.0
    mu_increases: int = 5
    tol: float = 1e-4  # goal (m, and axis components) and features (their units)
    collision_tol: float = 1e-3  # m: a millimetre inside the margin is still clear
    min_model_improve: float = 1e-6  # converged when the model promises less (absolute) ...
    min_model_improve_frac: float = 1e-5  # ... or less than this fraction of the merit
    max_qp_solves: int = 300
    cutoff_buffer: float = 0.04  # m: pairs within clearance + buffer are linearised
    max_pairs: int = 4  # collision rows per collision point
    self_margin: float = 0.005  # m: least distance between the arm's own parts
    dense_step: float = 0.02  # rad of the largest joint motion between dense samples
    dense_rounds: int = 5  # times the dense check may add points and re-optimise
    qp_eps: float = 1e-8  # proxsuite's absolute tolerance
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
    """What :func:`plan_leg` found. ``q`` is a solution only where ``converged``."""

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

    @property
    def success(self) -> bool:
        """Converged and collision free between waypoints."""
        return self.converged and self.dense_collision_free


# --- the numeric core: rows g(x) <= 0 and their Jacobians ----------------------------------


class Rows(NamedTuple):
    """Constraint rows ``g(x) <= 0`` of a trajectory, grouped for the slacks."""

    value: np.ndarray  # (m,)
    jacobian: np.ndarray | None  # (m, 6 (L - 1)) d g / d (q_2..q_L), or None
    group: np.ndarray  # (m,) int, the slack group of each row
    kind: np.ndarray  # (n_groups,) int, GOAL / FEATURES / COLLISION


class FeatureRow(NamedTuple):
    """One side of a feature constraint: ``sign * (f_k - bound) <= 0``."""

    k: int  # index into the problem's constraints
    sign: float  # +1 upper side, -1 lower side
    bound: float


class Context(NamedTuple):
    """What the row builders need, fixed for one :func:`plan_leg` call."""

    problem: LegProblem
    config: SQPConfig
    names: tuple[str, ...]  # distinct constrained features, in the rows' order
    feature_rows: tuple[FeatureRow, ...]
    axis_basis: np.ndarray  # (2, 3) normal to u*
    start: np.ndarray  # s_0
    distance: CollisionDistance
    hessian: np.ndarray  # of the cost, in the free waypoints


def feature_rows(constraints: tuple[FeatureConstraint, ...]) -> tuple[FeatureRow, ...]:
    """The sides of the constraints that can bind (a side beyond the feature's range can't)."""
    rows = []
    for k, c in enumerate(constraints):
        lo, hi = FEATURE_RANGES[c.name]
        if c.f_hat + c.zeta < hi:
            rows.append(FeatureRow(k, 1.0, c.f_hat + c.zeta))
        if c.f_hat - c.zeta > lo:
            rows.append(FeatureRow(k, -1.0, c.f_hat - c.zeta))
    return tuple(rows)


def axis_basis(u: np.ndarray) -> np.ndarray:
    """Two unit vectors ``(2, 3)`` normal to ``u`` and to each other."""
    other = np.eye(3)[np.argmin(np.abs(u))]
    e1 = np.cross(u, other)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1)])


def trajectory_cost(q: np.ndarray) -> float:
    """``sum_t ||q_{t+1} - q_t||^2`` of ``q (L, 6)``."""
    return float(np.sum(np.diff(q, axis=0) ** 2))


def group_violation(value: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    """``max(0, max_{i in k} g_i)`` for each group k."""
    out = np.zeros(n_groups)
    np.maximum.at(out, group, value)
    return out


class Block(NamedTuple):
    """Rows of one constraint kind, their slack groups numbered from 0 within the block."""

    value: np.ndarray  # (r,)
    jacobian: np.ndarray | None  # (r, 6 (L - 1))
    group: np.ndarray  # (r,) int, local
    n_groups: int
    kind: int


def _goal_block(ctx: Context, p: np.ndarray, u: np.ndarray, jac: np.ndarray | None) -> Block:
    """Goal rows at the last waypoint from its clamp pose ``(p, u)`` and the clamp's geometric
    Jacobian ``jac (6, 6)`` (rows v, omega) there, or None.

    Rows 0..4 are ``h``: position error, then ``u . e_1``, ``u . e_2``; rows 5..9 are ``-h``
    (so ``|h_i|`` is the violation of group i); then, if the sign matters, ``-u . u*``.
    """
    prob, e = ctx.problem, ctx.axis_basis
    h = np.concatenate([p - prob.goal_position, e @ u])
    value, group = np.concatenate([h, -h]), np.tile(np.arange(5), 2)
    dh = None
    if jac is not None:
        du = _cross_columns(jac[3:], u)  # d u / d q_j = omega_j x u
        dh = np.vstack([jac[:3], e @ du])
        dh = np.vstack([dh, -dh])
    if not prob.symmetric:
        value, group = np.append(value, -u @ prob.goal_axis), np.append(group, 5)
        if jac is not None:
            dh = np.vstack([dh, -(prob.goal_axis @ du)])
    n_free = ctx.hessian.shape[0] // 6
    full = None
    if dh is not None:  # only the last waypoint's columns
        full = np.zeros((len(value), n_free, 6))
        full[:, -1] = dh
        full = full.reshape(len(value), -1)
    return Block(value, full, group, int(group.max()) + 1, GOAL)


def _cross_columns(omega: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``(3, 6)``: column j is ``omega[:, j] x u``."""
    return np.cross(omega.T, u).T


def _feature_block(ctx: Context, f: np.ndarray, df: np.ndarray | None) -> Block:
    """Feature rows of waypoints 2..L from their features ``f (L-1, K)`` and Jacobians
    ``df (L-1, K, 6)`` (or None); one slack group per waypoint."""
    rows, n_free = ctx.feature_rows, len(f)
    col = [ctx.names.index(ctx.problem.constraints[r.k].name) for r in rows]
    sign = np.array([r.sign for r in rows])
    bound = np.array([r.bound for r in rows])
    value = sign * (f[:, col] - bound)  # (L-1, R)
    full = None
    if df is not None:  # block-diagonal: waypoint t's rows touch q_t only
        full = np.zeros((n_free, len(rows), n_free, 6))
        full[np.arange(n_free), :, np.arange(n_free)] = sign[None, :, None] * df[:, col]
        full = full.reshape(n_free * len(rows), -1)
    group = np.repeat(np.arange(n_free), len(rows))
    return Block(value.reshape(-1), full, group, n_free, FEATURES)


def collision_configs(q: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Configurations ``(P, 6)`` of collision points ``(t, s)``: ``(1 - s) q_t + s q_{t+1}``."""
    t = points[:, 0].astype(int)
    s = points[:, 1:2]
    nxt = np.minimum(t + 1, len(q) - 1)
    return (1 - s) * q[t] + s * q[nxt]


def _point_rows(
    ctx: Context, q: np.ndarray, gradient: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """The ``max_pairs`` most critical pair rows ``clearance - d`` at configuration ``q``
    (padded with inactive rows), and their gradients ``(max_pairs, 6)`` or None."""
    cfg = ctx.config
    rows = ctx.distance.query(q, gradient)
    clearance = np.where(rows.environment, ctx.problem.margin, cfg.self_margin)
    g = clearance - rows.distance
    near = np.flatnonzero(g > -cfg.cutoff_buffer)
    near = near[np.argsort(-g[near], kind="stable")][: cfg.max_pairs]
    value = np.full(cfg.max_pairs, _INACTIVE)
    value[: len(near)] = g[near]
    grad = None
    if gradient:
        grad = np.zeros((cfg.max_pairs, 6))
        grad[: len(near)] = -rows.gradient[near]
    return value, grad


def _collision_block(ctx: Context, q: np.ndarray, points: np.ndarray, gradient: bool) -> Block:
    """Collision rows of every point; one slack group per point. The kept rows include the
    most violated pair, so a point's group violation is that of all its pairs."""
    per = [_point_rows(ctx, x, gradient) for x in collision_configs(q, points)]
    value = np.concatenate([v for v, _ in per])
    full = None
    if gradient:
        grads = np.stack([g for _, g in per])
        full = _split_point_gradient(grads, points, len(q) - 1)
    group = np.repeat(np.arange(len(points)), ctx.config.max_pairs)
    return Block(value, full, group, len(points), COLLISION)


def _split_point_gradient(grad: np.ndarray, points: np.ndarray, n_free: int) -> np.ndarray:
    """Rows ``(P * k, 6 n_free)`` from point gradients ``(P, k, 6)``: ``1 - s`` of a point's
    gradient goes to waypoint t, ``s`` to waypoint t + 1 (waypoint 0 is fixed: dropped)."""
    n_pts, k, _ = grad.shape
    out = np.zeros((n_pts, k, n_free + 1, 6))  # column block 0 is the fixed start
    t = points[:, 0].astype(int)
    s = points[:, 1]
    rows = np.arange(n_pts)
    out[rows, :, t] += (1 - s)[:, None, None] * grad
    nxt = np.minimum(t + 1, n_free)
    out[rows, :, nxt] += s[:, None, None] * grad
    return out[:, :, 1:].reshape(n_pts * k, -1)


def _stack(blocks: list[Block]) -> Rows:
    """One set of rows, the blocks' groups numbered one after the other."""
    offsets = np.cumsum([0] + [b.n_groups for b in blocks])
    group = np.concatenate([b.group + o for b, o in zip(blocks, offsets, strict=False)])
    kind = np.concatenate([np.full(b.n_groups, b.kind) for b in blocks])
    jac = None
    if blocks[0].jacobian is not None:
        jac = np.vstack([b.jacobian for b in blocks])
    return Rows(np.concatenate([b.value for b in blocks]), jac, group, kind)


def evaluate_rows(ctx: Context, q: np.ndarray, points: np.ndarray, jacobian: bool) -> Rows:
    """All constraint rows of trajectory ``q (L, 6)`` with collision points ``points (P, 2)``.

    Parameters
    ----------
    ctx : Context
        The problem.
    q : array (L, 6)
        The trajectory (``q[0]`` is the fixed start).
    points : array (P, 2)
        Collision points ``(t, s)``: waypoint index t (0-based) and fraction s to ``t + 1``.
    jacobian : bool
        Also linearise (autograd for features, the clamp's geometric Jacobian for the goal,
        MuJoCo for distances).

    Returns
    -------
    Rows
        Rows in the order goal, features (waypoint by waypoint), collision (point by point).
    """
    prob, free = ctx.problem, q[1:]
    with torch.no_grad():
        p, u = (t.numpy() for t in tool_forward(prob.kin, free))
    goal_jac = None
    if jacobian:
        goal_jac = prob.kin.tool_jacobian(free[-1:], CLAMP_MOUNT)[0][0].numpy()
    blocks = [_goal_block(ctx, p[-1], u[-1], goal_jac)]
    if ctx.feature_rows:
        if jacobian:
            f, df = feature_jacobian(prob.kin, prob.pipe, ctx.start, free, ctx.names)
        else:
            pt, ut = torch.as_tensor(p), torch.as_tensor(u)
            f, df = pipe_features_torch(prob.pipe, pt, ut, ctx.start, ctx.names).numpy(), None
        blocks.append(_feature_block(ctx, f, df))
    blocks.append(_collision_block(ctx, q, points, jacobian))
    return _stack(blocks)


# --- the QP -------------------------------------------------------------------------------


class QPData(NamedTuple):
    """``min 1/2 z^T H z + g^T z  s.t.  l <= C z <= u,  lb <= z <= ub`` with ``z = (dq, s)``."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray


def cost_hessian(n_waypoints: int) -> np.ndarray:
    """The Hessian ``(6 (L-1), 6 (L-1))`` of ``sum ||q_{t+1} - q_t||^2`` in the free waypoints
    ``q_2..q_L``: ``2 kron(T, I_6)``, T tridiagonal (2 on the diagonal, 1 for the last
    waypoint, which has one neighbour, and -1 beside it). Constant for a given L."""
    n = n_waypoints - 1
    tri = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    tri[-1, -1] = 1.0
    return 2.0 * np.kron(tri, np.eye(6))


def cost_gradient(q: np.ndarray) -> np.ndarray:
    """``d cost / d (q_2..q_L)``, flat ``(6 (L-1),)``: ``2 (d_{t-1} - d_t)`` with
    ``d_t = q_{t+1} - q_t`` (and ``2 d_{L-1}`` for the last waypoint)."""
    d = np.diff(q, axis=0)
    nxt = np.vstack([d[1:], np.zeros((1, q.shape[1]))])
    return (2.0 * (d - nxt)).reshape(-1)


def trust_box(x: np.ndarray, trust: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on the step of the free joint angles ``x (6 (L-1),)``: trust region and limits."""
    lo = np.tile(_LOWER, len(x) // 6) - x
    hi = np.tile(_UPPER, len(x) // 6) - x
    return np.maximum(-trust, lo), np.minimum(trust, hi)


def build_qp(q: np.ndarray, rows: Rows, mu: float, trust: float, hessian: np.ndarray) -> QPData:
    """The penalty QP of one linearisation (a pure function of its inputs); ``hessian`` is
    :func:`cost_hessian`'s (passed in: it is constant, and a 100 x 100 product per call costs
    more than the rest of the QP's assembly)."""
    x = q[1:].reshape(-1)
    n_q, n_s = len(x), len(rows.kind)
    H = np.zeros((n_q + n_s, n_q + n_s))
    H[:n_q, :n_q] = hessian
    g = np.concatenate([cost_gradient(q), np.full(n_s, mu)])
    slack = np.zeros((len(rows.value), n_s))
    slack[np.arange(len(rows.value)), rows.group] = -1.0
    C = np.hstack([rows.jacobian, slack])
    lo, hi = trust_box(x, trust)
    lb = np.concatenate([lo, np.zeros(n_s)])
    ub = np.concatenate([hi, np.full(n_s, _INF)])
    return QPData(H, g, C, np.full(len(rows.value), -_INF), -rows.value, lb, ub)


def model_merit(q: np.ndarray, step: np.ndarray, rows: Rows, mu: float) -> float:
    """The linearised merit after ``step`` (free joint angles, flat): exact cost + penalty."""
    new = q.copy()
    new[1:] += step.reshape(-1, 6)
    lin = rows.value + rows.jacobian @ step
    return trajectory_cost(new) + mu * group_violation(lin, rows.group, len(rows.kind)).sum()


def merit(q: np.ndarray, rows: Rows, mu: float) -> float:
    """``cost + mu * sum of group violations`` of trajectory ``q`` with its rows."""
    return trajectory_cost(q) + mu * group_violation(rows.value, rows.group, len(rows.kind)).sum()


class _QPSolver:
    """A proxsuite dense QP kept between solves of the same shape (then updated and
    warm-started from the previous solution), rebuilt when the shape changes."""

    def __init__(self, eps: float) -> None:
        self.eps = eps
        self.qp = None
        self.shape: tuple[int, int] | None = None
        self.solves = 0

    def solve(self, data: QPData, same_rows: bool) -> np.ndarray | None:
        """Solve; ``same_rows``: only the box changed since the last solve (trust region)."""
        shape = data.C.shape
        self.solves += 1
        if self.qp is None or shape != self.shape:
            self.qp = proxsuite.proxqp.dense.QP(shape[1], 0, shape[0], True)
            s = self.qp.settings
            s.eps_abs, s.eps_rel = self.eps, 0.0
            # The slack QP is always feasible; proxsuite's default infeasibility test (1e-4)
            # misfires on its unbounded slack directions.
            s.eps_primal_inf = 1e-12
            s.max_iter = 20000
            s.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            self.qp.init(data.H, data.g, None, None, data.C, data.l, data.u, data.lb, data.ub)
            self.shape = shape
        else:
            self.qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            if same_rows:
                self.qp.update(l_box=data.lb, u_box=data.ub)
            else:
                self.qp.update(
                    g=data.g, C=data.C, l=data.l, u=data.u, l_box=data.lb, u_box=data.ub,
                    update_preconditioner=True,
                )  # fmt: skip
        self.qp.solve()
        if self.qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.array(self.qp.results.x)


# --- the optimisation loop ------------------------------------------------------------------


class _State(NamedTuple):
    q: np.ndarray
    points: np.ndarray
    mu: float
    trust: float
    iterations: int


def _violations(rows: Rows, q: np.ndarray) -> Violations:
    viol = group_violation(rows.value, rows.group, len(rows.kind))
    per = [float(viol[rows.kind == k].max(initial=0.0)) for k in (GOAL, FEATURES, COLLISION)]
    limits = float(np.maximum(0.0, np.maximum(_LOWER - q, q - _UPPER)).max())
    return Violations(*per, limits)


def _satisfied(v: Violations, cfg: SQPConfig) -> bool:
    return (
        v.goal <= cfg.tol
        and v.features <= cfg.tol
        and v.collision <= cfg.collision_tol
        and v.limits <= 1e-9
    )


def goal_correction(rows: Rows, trial_rows: Rows) -> np.ndarray:
    """A second-order correction ``(6,)`` of the last waypoint after a step: the least-norm
    ``d`` with ``h(trial) + J_h d = 0`` for the 5 goal equalities ``h``, ``J_h`` the Jacobian of
    the linearisation (Nocedal & Wright, Sec. 18.3).

    The goal is the one strongly curved equality: a step along its manifold leaves a residual
    of second order that the l1 merit, weighted by mu, rejects (the Maratos effect), and the
    trust region then crawls. Rows 0..4 are ``h`` (see :func:`_goal_block`).
    """
    jac = rows.jacobian[:5, -6:]
    return -np.linalg.lstsq(jac, trial_rows.value[:5], rcond=1e-10)[0]


def _trial(ctx: Context, st: _State, step: np.ndarray) -> tuple[np.ndarray, Rows]:
    """The trajectory after ``step`` and its rows (values only)."""
    q = st.q.copy()
    q[1:] += step.reshape(-1, 6)
    return q, evaluate_rows(ctx, q, st.points, jacobian=False)


def _convexify_and_step(ctx: Context, st: _State, solver: _QPSolver) -> tuple[_State, bool]:
    """One linearisation and its trust-region loop. Returns the new state and whether the
    model promised no further improvement (or the trust region collapsed)."""
    cfg = ctx.config
    rows = evaluate_rows(ctx, st.q, st.points, jacobian=True)
    old = merit(st.q, rows, st.mu)
    trust, same = st.trust, False
    while trust >= cfg.trust_min and solver.solves < cfg.max_qp_solves:
        z = solver.solve(build_qp(st.q, rows, st.mu, trust, ctx.hessian), same)
        same = True
        if z is None:  # proxsuite failed: trust a smaller box
            trust *= cfg.shrink
            continue
        step = z[: ctx.hessian.shape[0]]
        predicted = old - model_merit(st.q, step, rows, st.mu)
        if predicted < max(cfg.min_model_improve, cfg.min_model_improve_frac * abs(old)):
            return st._replace(trust=trust, iterations=st.iterations + 1), True
        new_q, new_rows = _trial(ctx, st, step)
        if old - merit(new_q, new_rows, st.mu) < cfg.improve_ratio * predicted:
            # Rejected: retry once with the goal residual corrected (second order), judged
            # against the same predicted improvement.
            step = step.copy()
            step[-6:] += goal_correction(rows, new_rows)
            step[-6:] = np.clip(step[-6:], _LOWER - st.q[-1], _UPPER - st.q[-1])
            new_q, new_rows = _trial(ctx, st, step)
        if old - merit(new_q, new_rows, st.mu) >= cfg.improve_ratio * predicted:
            trust = min(trust * cfg.expand, cfg.trust_max)
            return _State(new_q, st.points, st.mu, trust, st.iterations + 1), False
        trust *= cfg.shrink
    return st._replace(trust=trust, iterations=st.iterations + 1), True


def _optimise(ctx: Context, st: _State, solver: _QPSolver) -> _State:
    """The penalty loop: optimise for mu until the model stalls; raise mu while constraints
    are violated (at most ``mu_increases`` times)."""
    cfg = ctx.config
    for increase in range(cfg.mu_increases + 1):
        stalled = False
        while not stalled and solver.solves < cfg.max_qp_solves:
            st, stalled = _convexify_and_step(ctx, st, solver)
        rows = evaluate_rows(ctx, st.q, st.points, jacobian=False)
        if _satisfied(_violations(rows, st.q), cfg) or solver.solves >= cfg.max_qp_solves:
            break
        if increase < cfg.mu_increases:
            trust = max(st.trust, cfg.trust_min / cfg.shrink * 1.5)
            st = st._replace(mu=st.mu * cfg.mu_factor, trust=trust)
    return st


def dense_samples(q: np.ndarray, step: float) -> list[tuple[int, float]]:
    """Points ``(t, s)`` strictly between consecutive waypoints, ``step`` rad of the largest
    joint motion apart."""
    out = []
    for t in range(len(q) - 1):
        n = int(math.ceil(np.abs(q[t + 1] - q[t]).max() / step))
        out += [(t, j / n) for j in range(1, n)]
    return out


def _dense_collisions(ctx: Context, q: np.ndarray) -> tuple[np.ndarray, bool]:
    """The dense check of trajectory ``q``: one new collision point ``(t, s)`` per segment with
    a colliding sample strictly between its waypoints (its sample closest to, or deepest in,
    contact), ``(n, 2)``; and whether anything collided, waypoints included."""
    scene = ctx.problem.scene
    hit = any(scene.in_collision(x) for x in q[1:])  # converged waypoints should be clear
    worst: dict[int, tuple[float, float]] = {}
    for t, s in dense_samples(q, ctx.config.dense_step):
        config = (1 - s) * q[t] + s * q[t + 1]
        if not scene.in_collision(config):
            continue
        hit = True
        depth = float(ctx.distance.query(config, gradient=False).distance.min(initial=0.0))
        if t not in worst or depth < worst[t][1]:
            worst[t] = (s, depth)
    pts = [(t, s) for t, (s, _) in sorted(worst.items())]
    return np.array(pts, float).reshape(-1, 2), hit


def leg_context(problem: LegProblem, config: SQPConfig = SQPConfig()) -> Context:
    """What the row builders need for ``problem`` (the distance model is built here)."""
    names = tuple(dict.fromkeys(c.name for c in problem.constraints))
    start = problem.start
    if start is None:
        start = problem.scene.clamp_pose(problem.q0)[0]
    cutoff = max(problem.margin, config.self_margin) + config.cutoff_buffer
    return Context(
        problem,
        config,
        names,
        feature_rows(problem.constraints),
        axis_basis(problem.goal_axis),
        np.asarray(start, float),
        CollisionDistance(problem.scene, cutoff),
        cost_hessian(problem.n_waypoints),
    )


def initial_trajectory(problem: LegProblem, config: SQPConfig) -> tuple[np.ndarray, str]:
    """Linear interpolation in joint space from ``q0`` to an IK solution of the goal found from
    ``q0`` (either axis sign if the ring is symmetric: the nearer one). Returns the trajectory
    and, if IK failed, why (the trajectory then ends at IK's best attempt)."""
    if problem.initial is not None:
        out = problem.initial.copy()
        out[0] = problem.q0
        return out, ""
    axes = [problem.goal_axis] + ([-problem.goal_axis] if problem.symmetric else [])
    rng = np.random.default_rng(0)
    results = [
        solve_ik(problem.kin, problem.goal_position, a, problem.q0, restarts=config.ik_restarts,
                 rng=rng)
        for a in axes
    ]  # fmt: skip
    ok = [r for r in results if r.success[0]]
    if ok:
        q_goal = min(ok, key=lambda r: np.linalg.norm(r.q[0] - problem.q0)).q[0]
        reason = ""
    else:
        best = min(results, key=lambda r: r.position_error[0])
        q_goal = best.q[0]
        reason = (
            f"infeasible: goal out of reach (IK from q0 and {config.ik_restarts} random "
            f"restarts ends {best.position_error[0]:.3f} m and {best.angle_error[0]:.3f} rad "
            "from it)"
        )
    lam = np.linspace(0.0, 1.0, problem.n_waypoints)[:, None]
    return (1 - lam) * problem.q0 + lam * q_goal, reason


def _reason(v: Violations, cfg: SQPConfig, solves: int) -> str:
    tols = {"goal": cfg.tol, "features": cfg.tol, "collision": cfg.collision_tol, "limits": 1e-9}
    bad = [f"{k} {getattr(v, k):.2e} (tolerance {t:.0e})" for k, t in tols.items()
           if getattr(v, k) > t]  # fmt: skip
    head = "iteration limit" if solves >= cfg.max_qp_solves else "penalty limit"
    return f"not converged ({head}): constraints violated: {', '.join(bad)}"


def _optimise_dense(ctx: Context, st: _State, solver: _QPSolver) -> tuple[_State, bool, bool]:
    """Optimise, check densely, add collision points where samples collide, and repeat (at
    most ``dense_rounds`` times). Returns the state, converged, dense check passed."""
    cfg = ctx.config
    converged = dense_free = False
    for _ in range(cfg.dense_rounds + 1):
        st = _optimise(ctx, st, solver)
        rows = evaluate_rows(ctx, st.q, st.points, jacobian=False)
        converged = _satisfied(_violations(rows, st.q), cfg)
        if not converged:
            break
        extra, hit = _dense_collisions(ctx, st.q)
        dense_free = not hit
        if dense_free or len(extra) == 0:  # clear, or nothing new to constrain
            break
        st = st._replace(points=np.vstack([st.points, extra]), trust=max(st.trust, cfg.trust_init))
    return st, converged, dense_free


def plan_leg(problem: LegProblem, config: SQPConfig = SQPConfig()) -> SQPResult:
    """Optimise the trajectory of one leg (see the module docstring).

    Parameters
    ----------
    problem : LegProblem
        Start, goal pose, active constraints, scene.
    config : SQPConfig
        Trust region, penalty and tolerance settings.

    Returns
    -------
    SQPResult
        ``converged`` only if every constraint holds within tolerance at every waypoint (and
        added collision point); ``dense_collision_free`` reports the dense check; ``reason``
        says what failed. Where not converged, ``q`` is the last iterate (for diagnosis, not a
        path to follow); a goal IK cannot reach returns at once with ``q0`` held throughout.
    """
    t0 = time.perf_counter()
    ctx = leg_context(problem, config)
    q, reason = initial_trajectory(problem, config)
    q = np.clip(q, _LOWER, _UPPER)
    if reason:  # nothing to plan towards: hold the start rather than hand out a guess
        q = np.tile(problem.q0, (problem.n_waypoints, 1))
    points = np.column_stack([np.arange(1, len(q)), np.zeros(len(q) - 1)])
    st = _State(q, points, config.mu_init, config.trust_init, 0)
    solver = _QPSolver(config.qp_eps)
    converged = dense_free = False
    if not reason:
        st, converged, dense_free = _optimise_dense(ctx, st, solver)
    rows = evaluate_rows(ctx, st.q, st.points, jacobian=False)
    v = _violations(rows, st.q)
    if not reason and not converged:
        reason = _reason(v, config, solver.solves)
    elif not reason and not dense_free:
        reason = (
            f"dense check: still in collision after {st.points.shape[0] - len(st.q) + 1} "
            "points added between waypoints"
        )
    n_var = 6 * (problem.n_waypoints - 1) + len(rows.kind)
    size = QPSize(n_var, 0, len(rows.value), n_var)
    return SQPResult(
        q=st.q,
        converged=bool(converged),
        violations=v,
        dense_collision_free=bool(dense_free),
        iterations=st.iterations,
        qp_solves=solver.solves,
        seconds=time.perf_counter() - t0,
        cost=trajectory_cost(st.q),
        reason=reason,
        mu=st.mu,
        dense_points=len(st.points) - (problem.n_waypoints - 1),
        qp_size=size,
    )
