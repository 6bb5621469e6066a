"""The QP of one linearisation and the l1 merit of the leg planner (:mod:`cbnirl.sim.sqp.solver`).

Slacks. The nonlinear constraints enter the QP as l1 penalties: each row of
:class:`~cbnirl.sim.sqp.rows.Rows` asks ``g_i + G_i dq <= s_k``, ``s_k >= 0``, and the QP
minimises ``cost + mu * sum_k s_k``, so it is feasible whatever the linearisation says. Rows
share a slack per *group* (see :mod:`cbnirl.sim.sqp.rows`). A group's violation is its largest
row's (``max(0, max_i g_i)``, :func:`group_violation`); the merit sums groups. Sharing keeps the
QP small (proxsuite's dense solve grows with the variable count) at the price of an l-infinity
penalty within a group, which is still exact for a large enough mu (mu above the sum of the
group's multipliers instead of the largest).

The QP's variables are ``z = (dq, s)``: the steps of the free waypoints ``q_2..q_L``, boxed by
the trust region and the joint limits (:func:`trust_box`), and the slacks, ``s >= 0``. The cost
``sum ||q_{t+1} - q_t||^2`` is quadratic, so its model is exact (:func:`cost_hessian`,
:func:`cost_gradient`). An optional feature cost (``Rows.cost``) enters the QP by its gradient
alone, as a linear term (the Hessian stays the convex one of the displacements), the model merit
by its linearisation and the exact merit by its value.

Threads: proxsuite's dense solver uses OpenMP, one thread per core by default, which slows
each QP down on a busy machine. ``torch.set_num_threads(1)`` (the tests and benchmark call it)
sets the OpenMP runtime proxsuite shares with torch.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.sim.sqp.problem import JOINT_LOWER, JOINT_UPPER
from cbnirl.sim.sqp.proxqp import proxsuite
from cbnirl.sim.sqp.rows import Rows

_INF = 1e20  # proxsuite's "no bound"


class QPData(NamedTuple):
    """``min 1/2 z^T H z + g^T z  s.t.  l <= C z <= u,  lb <= z <= ub`` with ``z = (dq, s)``."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray


def trajectory_cost(q: np.ndarray) -> float:
    """``sum_t ||q_{t+1} - q_t||^2`` of ``q (L, 6)``."""
    return float(np.sum(np.diff(q, axis=0) ** 2))


def group_violation(value: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    """``max(0, max_{i in k} g_i)`` for each group k."""
    out = np.zeros(n_groups)
    np.maximum.at(out, group, value)
    return out


def cost_hessian(n_waypoints: int, posture_weight: float = 0.0) -> np.ndarray:
    """The Hessian ``(6 (L-1), 6 (L-1))`` of ``sum ||q_{t+1} - q_t||^2`` in the free waypoints
    ``q_2..q_L``: ``2 kron(T, I_6)``, T tridiagonal (2 on the diagonal, 1 for the last
    waypoint, which has one neighbour, and -1 beside it); plus ``2 w I`` on the last
    waypoint's block for a posture cost ``w ||q_L - posture||^2``. Constant for a given L."""
    n = n_waypoints - 1
    tri = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    tri[-1, -1] = 1.0 + posture_weight
    return 2.0 * np.kron(tri, np.eye(6))


def cost_gradient(q: np.ndarray) -> np.ndarray:
    """``d cost / d (q_2..q_L)``, flat ``(6 (L-1),)``: ``2 (d_{t-1} - d_t)`` with
    ``d_t = q_{t+1} - q_t`` (and ``2 d_{L-1}`` for the last waypoint)."""
    d = np.diff(q, axis=0)
    nxt = np.vstack([d[1:], np.zeros((1, q.shape[1]))])
    return (2.0 * (d - nxt)).reshape(-1)


def trust_box(x: np.ndarray, trust: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on the step of the free joint angles ``x (6 (L-1),)``: trust region and limits."""
    lo = np.tile(JOINT_LOWER, len(x) // 6) - x
    hi = np.tile(JOINT_UPPER, len(x) // 6) - x
    return np.maximum(-trust, lo), np.minimum(trust, hi)


def build_qp(q: np.ndarray, rows: Rows, mu: float, trust: float, hessian: np.ndarray) -> QPData:
    """The penalty QP of one linearisation (a pure function of its inputs); ``hessian`` is
    :func:`cost_hessian`'s, passed in because it is constant and costly to rebuild per call."""
    x = q[1:].reshape(-1)
    n_q, n_s = len(x), len(rows.kind)
    H = np.zeros((n_q + n_s, n_q + n_s))
    H[:n_q, :n_q] = hessian
    g = np.concatenate([cost_gradient(q), np.full(n_s, mu)])
    if rows.cost_gradient is not None:
        g[:n_q] += rows.cost_gradient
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
    out = trajectory_cost(new) + mu * group_violation(lin, rows.group, len(rows.kind)).sum()
    if rows.cost_gradient is not None:  # the feature cost linearised, the posture cost exact
        out += rows.cost + float(rows.cost_gradient @ step)
        out += rows.curvature * float(step[-6:] @ step[-6:])
    return out


def merit(q: np.ndarray, rows: Rows, mu: float) -> float:
    """``cost + mu * sum of group violations`` of trajectory ``q`` with its rows (plus the
    feature and posture costs, ``rows.cost``, 0 without them)."""
    penalty = mu * group_violation(rows.value, rows.group, len(rows.kind)).sum()
    return trajectory_cost(q) + penalty + rows.cost


class QPSolver:
    """A proxsuite dense QP kept between solves of the same shape (then updated and
    warm-started from the previous solution), rebuilt when the shape changes."""

    def __init__(self, eps: float, max_iter: int = 500, max_iter_in: int = 150) -> None:
        self.eps = eps
        self.max_iter = max_iter
        self.max_iter_in = max_iter_in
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
            s.max_iter, s.max_iter_in = self.max_iter, self.max_iter_in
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
                # The preconditioner is recomputed for every linearisation: keeping the leg's
                # first (proxsuite's default) lets QPs at high mu run to their iteration limit.
                self.qp.update(
                    g=data.g, C=data.C, l=data.l, u=data.u, l_box=data.lb, u_box=data.ub,
                    update_preconditioner=True,
                )  # fmt: skip
        self.qp.solve()
        if self.qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.array(self.qp.results.x)
