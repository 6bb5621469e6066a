"""Linearised constraint rows ``g(x) <= 0`` of one leg's trajectory ``x = q_2..q_L``.

Used by :mod:`cbnirl.sim.sqp.solver`. Rows come in the order goal, features (waypoint by
waypoint), collision (point by point):

* goal, at ``q_L``: ``h``, the 3 position errors and the 2 axis components ``u . e_1``,
  ``u . e_2`` (``e_1, e_2`` a basis normal to ``u*``, :func:`axis_basis`), then ``-h``, and,
  unless the ring is symmetric, ``-u . u*``; Jacobian from the clamp's geometric Jacobian;
* features: ``sign * (f_k - bound) <= 0`` for each side of ``|f_k - f_hat_k| <= zeta_k`` that
  can bind (:func:`feature_rows`), at ``q_2..q_L``; Jacobian through pytorch-kinematics by
  autograd (:mod:`cbnirl.sim.sqp.features`);
* collision: ``clearance - d <= 0`` for the pairs at each collision point; Jacobian from MuJoCo
  (:mod:`cbnirl.sim.arm.collision`).

Slack groups. Each row carries the slack group it shares in the QP (:mod:`cbnirl.sim.sqp.qp`):
one per goal component (its ``+`` and ``-`` rows), one per waypoint for all its feature rows,
one per collision point for all its pair rows; ``Rows.kind`` gives each group's kind.

Collision rows. At each collision point the pairs closer than ``clearance + cutoff_buffer`` are
measured, and the ``max_pairs`` most critical (largest ``clearance - d``) get rows; the rest are
padded with inactive rows so the QP keeps its shape between iterations (then proxsuite is
updated and warm-started rather than rebuilt). The true merit uses every pair, so a pair left
out that the step pushes into the margin shows up in the ratio test and the step is rejected.

Costs. A problem's optional feature and posture costs are no constraints: their value at
``q_2..q_L`` and, when linearising, their gradient ride along in :class:`Rows` (``cost``,
``cost_gradient``, ``curvature``) for the QP and the merits.

Collision points. A point ``(t, s)`` is the configuration ``(1 - s) q_t + s q_{t+1}``
(:func:`collision_configs`; ``t`` 0-based): the free waypoints are the points ``(t, 0)``,
``t = 1..L-1``, and the dense check adds points between them. A point's gradient splits between
the two waypoints as ``1 - s`` and ``s`` (the fixed start's share is dropped).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cbnirl.sim.arm.collision import CollisionDistance, CollisionRows
from cbnirl.sim.arm.ik_single import tool_kinematics
from cbnirl.sim.sqp.features import (
    FEATURE_RANGES,
    feature_jacobian,
    pipe_features_torch,
)
from cbnirl.sim.sqp.problem import FeatureConstraint, LegProblem, SQPConfig

GOAL, FEATURES, COLLISION = 0, 1, 2  # constraint kinds
KINDS = ("goal", "features", "collision")
_INACTIVE = -1.0  # value of a padding row: never binding (g <= s with s >= 0)


class Rows(NamedTuple):
    """Constraint rows ``g(x) <= 0`` of a trajectory, grouped for the slacks."""

    value: np.ndarray  # (m,)
    jacobian: np.ndarray | None  # (m, 6 (L - 1)) d g / d (q_2..q_L), or None
    group: np.ndarray  # (m,) int, the slack group of each row
    kind: np.ndarray  # (n_groups,) int, GOAL / FEATURES / COLLISION
    cost: float = 0.0  # the problem's feature and posture costs (0 without them)
    cost_gradient: np.ndarray | None = None  # (6 (L - 1),) their gradient, when linearised
    curvature: float = 0.0  # the posture cost's weight: its model adds w ||step of q_L||^2
    # The pairs kept at each collision point and their ``clearance - d``, without gradients:
    # a linearisation at the same trajectory reuses them (``evaluate_rows(known=...)``).
    pairs: tuple[tuple[CollisionRows, np.ndarray], ...] | None = None


class FeatureRow(NamedTuple):
    """One side of a feature constraint: ``sign * (f_k - bound) <= 0``."""

    k: int  # index into the problem's constraints
    sign: float  # +1 upper side, -1 lower side
    bound: float


class Context(NamedTuple):
    """What the row builders need, fixed for one :func:`~cbnirl.sim.sqp.solver.plan_leg` call
    (built by :func:`~cbnirl.sim.sqp.solver.leg_context`)."""

    problem: LegProblem
    config: SQPConfig
    names: tuple[str, ...]  # distinct constrained features, in the rows' order
    feature_rows: tuple[FeatureRow, ...]
    axis_basis: np.ndarray  # (2, 3) normal to u*
    start: np.ndarray  # s_0
    distance: CollisionDistance
    hessian: np.ndarray  # of the cost, in the free waypoints (sqp_qp.cost_hessian)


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


class Block(NamedTuple):
    """Rows of one constraint kind, their slack groups numbered from 0 within the block."""

    value: np.ndarray  # (r,)
    jacobian: np.ndarray | None  # (r, 6 (L - 1))
    group: np.ndarray  # (r,) int, local
    n_groups: int
    kind: int


def goal_tolerances(problem: LegProblem) -> np.ndarray:
    """``(5,)`` how far each goal component ``h_i`` may stray (``LegProblem.goal_tolerance``)."""
    pos, axis = problem.goal_tolerance
    return np.array([pos, pos, pos, axis, axis])


def _goal_block(ctx: Context, p: np.ndarray, u: np.ndarray, jac: np.ndarray | None) -> Block:
    """Goal rows at the last waypoint from its clamp pose ``(p, u)`` and the clamp's geometric
    Jacobian ``jac (6, 6)`` (rows v, omega) there, or None.

    Rows 0..4 are ``h - tol``: position error, then ``u . e_1``, ``u . e_2``; rows 5..9 are
    ``-h - tol`` (so ``max(|h_i| - tol_i, 0)`` is the violation of group i); then, if the sign
    matters, ``-u . u*``.
    """
    prob, e = ctx.problem, ctx.axis_basis
    h = np.concatenate([p - prob.goal_position, e @ u])
    tol = goal_tolerances(prob)
    value, group = np.concatenate([h - tol, -h - tol]), np.tile(np.arange(5), 2)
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
    ctx: Context,
    q: np.ndarray,
    gradient: bool,
    known: tuple[CollisionRows, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, tuple[CollisionRows, np.ndarray]]:
    """The ``max_pairs`` most critical pair rows ``clearance - d`` at configuration ``q``
    (padded with inactive rows), their gradients ``(max_pairs, 6)`` or None, and the pairs
    (without gradients) with their ``clearance - d``. ``known``: those pairs, found at ``q``
    before; only their gradients are computed then."""
    cfg = ctx.config
    if known is None:
        clearance = (ctx.problem.margin, cfg.self_margin)
        rows, g = ctx.distance.critical(q, clearance, cfg.cutoff_buffer, cfg.max_pairs, gradient)
    else:
        rows, g = known
        if gradient:
            rows = ctx.distance.linearise(q, rows)
    value = np.full(cfg.max_pairs, _INACTIVE)
    value[: len(g)] = g
    grad = None
    if gradient:
        grad = np.zeros((cfg.max_pairs, 6))
        grad[: len(g)] = -rows.gradient
    return value, grad, (rows._replace(gradient=None), g)


def _collision_block(
    ctx: Context, q: np.ndarray, points: np.ndarray, gradient: bool, known: tuple | None = None
) -> tuple[Block, tuple]:
    """Collision rows of every point; one slack group per point. The kept rows include the
    most violated pair, so a point's group violation is that of all its pairs. Also returns
    each point's pairs (see :func:`_point_rows`; ``known``: the pairs of every point)."""
    configs = collision_configs(q, points)
    known = [None] * len(configs) if known is None else known
    per = [_point_rows(ctx, x, gradient, k) for x, k in zip(configs, known, strict=True)]
    value = np.concatenate([v for v, _, _ in per])
    full = None
    if gradient:
        grads = np.stack([g for _, g, _ in per])
        full = _split_point_gradient(grads, points, len(q) - 1)
    group = np.repeat(np.arange(len(points)), ctx.config.max_pairs)
    return Block(value, full, group, len(points), COLLISION), tuple(p for _, _, p in per)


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


def evaluate_rows(
    ctx: Context, q: np.ndarray, points: np.ndarray, jacobian: bool, known: Rows | None = None
) -> Rows:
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
    known : Rows, optional
        Rows of this same ``q`` and ``points`` evaluated before (an accepted trial step's): the
        collision pairs they kept are linearised without measuring the distances again, which
        gives the same rows as without ``known``.

    Returns
    -------
    Rows
        Rows in the order goal, features (waypoint by waypoint), collision (point by point).
    """
    prob, free = ctx.problem, q[1:]
    # Values and the goal's Jacobian (mj_jacSite) come from MuJoCo's forward kinematics: the
    # same clamp poses as pytorch-kinematics' to ~1e-8 m (tests/sim/arm/test_ik_single.py),
    # faster, and one model for trial steps and linearisations alike. The features' Jacobians
    # come from pytorch-kinematics.
    tool = tool_kinematics(prob.kin.xml)
    p, u = tool.poses(free)
    goal_jac = tool.jacobian(free[-1])[0] if jacobian else None
    blocks = [_goal_block(ctx, p[-1], u[-1], goal_jac)]
    if ctx.feature_rows:
        pt, ut = torch.as_tensor(p), torch.as_tensor(u)
        f = pipe_features_torch(prob.pipe, pt, ut, ctx.start, ctx.names).numpy()
        df = None
        if jacobian:
            df = feature_jacobian(prob.kin, prob.pipe, ctx.start, free, ctx.names)[1]
        blocks.append(_feature_block(ctx, f, df))
    pairs = None if known is None else known.pairs
    collision, pairs = _collision_block(ctx, q, points, jacobian, pairs)
    blocks.append(collision)
    rows = _stack(blocks)._replace(pairs=pairs)
    if prob.feature_cost is not None:
        cost, grad = feature_cost(ctx, free, p, u, jacobian)
        rows = rows._replace(cost=cost, cost_gradient=grad)
    if prob.goal_posture is not None:
        cost, grad = posture_cost(prob, free, jacobian)
        if grad is not None and rows.cost_gradient is not None:
            grad = grad + rows.cost_gradient
        w = prob.posture_weight
        rows = rows._replace(cost=rows.cost + cost, cost_gradient=grad, curvature=w)
    return rows


def posture_cost(
    prob: LegProblem, free: np.ndarray, jacobian: bool
) -> tuple[float, np.ndarray | None]:
    """``w ||q_L - goal_posture||^2`` at the free waypoints ``free (L-1, 6)`` and its gradient
    ``(6 (L-1),)`` (zero but for the last waypoint's block) or None."""
    d = free[-1] - prob.goal_posture
    grad = None
    if jacobian:
        grad = np.zeros(free.size)
        grad[-6:] = 2.0 * prob.posture_weight * d
    return float(prob.posture_weight * d @ d), grad


def feature_cost(
    ctx: Context, free: np.ndarray, p: np.ndarray, u: np.ndarray, jacobian: bool
) -> tuple[float, np.ndarray | None]:
    """The problem's feature cost ``sum_t c . f(q_t)`` at the free waypoints ``free (L-1, 6)``
    (clamp poses ``p, u (L-1, 3)``), and its gradient ``(6 (L-1),)`` or None: waypoint t's
    features depend on ``q_t`` only, so its block is ``c^T df_t / dq_t``."""
    prob = ctx.problem
    cost = prob.feature_cost
    grad = None
    if jacobian:
        df = feature_jacobian(prob.kin, prob.pipe, ctx.start, free, cost.names)[1]
        grad = np.einsum("lkj,k->lj", df, cost.weights).reshape(-1)
    pt, ut = torch.as_tensor(p), torch.as_tensor(u)
    f = pipe_features_torch(prob.pipe, pt, ut, ctx.start, cost.names).numpy()
    return float((f @ cost.weights).sum()), grad
