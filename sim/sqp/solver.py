"""SQP trajectory optimisation of one arm leg (docs/architecture.md, "SQP planner (arm)").

A joint-space trajectory ``q_1 .. q_L`` of the UR5e, ``q_1`` fixed at the start, minimises
``sum ||q_{t+1} - q_t||^2`` subject to

* the clamp pose at ``q_L`` equal to the goal: 3 position rows, and 2 axis rows ``u . e_1 = 0``,
  ``u . e_2 = 0`` with ``e_1, e_2`` a basis normal to ``u*`` (the components of ``u x u*``), plus,
  unless the caller says the ring is symmetric, ``u . u* >= 0`` (which of ``+-u*``);
* ``|f_k(q_t) - f_hat_k| <= zeta_k`` for every active feature constraint and ``t = 2..L`` (a
  side that lies outside the feature's range, e.g. ``f >= -0.1`` for a distance, is dropped);
* signed distance ``>= margin`` for every environment pair (pipe, table) and ``>= self_margin``
  for the arm's and tool's self pairs, at each waypoint and at the collision points the dense
  check adds between waypoints;
* joint limits.

Optional costs: one linear in pipe features, ``sum_t c . f(q_t)`` (:class:`FeatureCost`, a
learned reward's negative), enters each QP by its gradient and both merits by its value; a
posture pull ``w ||q_L - goal_posture||^2`` chooses the roll about the ring axis that the goal
pose leaves free (the displacement cost alone ends at the roll nearest ``q0``), and being
quadratic it enters the QP's Hessian and both merits exactly.

TrajOpt's scheme (Schulman et al. 2014), with its defaults: linearise the constraints
(:mod:`cbnirl.sim.sqp.rows`), solve one QP in a box trust region (:mod:`cbnirl.sim.sqp.qp`),
accept the step if the true improvement of the l1 merit ``cost + mu * sum(violations)`` is at
least 0.25 of the model's (then the box grows x1.5) and shrink the box x0.1 otherwise; when the
model promises no more improvement and constraints are still violated, multiply mu by 10, at
most ``SQPConfig.mu_increases`` times over the leg. A rejected step is retried once with a
second-order correction of its goal residual (:func:`goal_correction`). The data types
(:class:`LegProblem`, :class:`FeatureConstraint`, :class:`SQPConfig`, :class:`SQPResult`) live
in :mod:`cbnirl.sim.sqp.problem` and are re-exported here.

An accepted trial step's rows are kept with the state: the next linearisation, at the same
trajectory, reuses the collision pairs they found and computes only their gradients (distance
queries are a large share of a linearisation), and the checks after the loop read them instead
of evaluating the trajectory again.

Tolerances: 1e-4 for the goal (m, and axis components) and the features; 1e-3 m for collision
rows (a millimetre inside a 1 cm margin is still clear, and the closest pair can switch between
iterations, which makes the last fraction of a millimetre slow).

Between waypoints. After convergence the trajectory is checked densely (every ``dense_step``
rad of the largest joint motion) with :meth:`ArmScene.in_collision`. Each segment with a
colliding sample gets a collision point at its worst sample (see :mod:`cbnirl.sim.sqp.rows`),
and the optimisation continues (at most ``dense_rounds`` times).

Threads: call ``torch.set_num_threads(1)`` on a busy machine; it also sets proxsuite's OpenMP
threads (see :mod:`cbnirl.sim.sqp.qp`).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from cbnirl.sim.arm.collision import CollisionDistance
from cbnirl.sim.arm.ik import solve_ik
from cbnirl.sim.sqp.problem import (
    JOINT_LOWER,
    JOINT_UPPER,
    FeatureConstraint,
    FeatureCost,
    LegProblem,
    QPSize,
    SQPConfig,
    SQPResult,
    Violations,
)
from cbnirl.sim.sqp.qp import (
    QPSolver,
    build_qp,
    cost_hessian,
    group_violation,
    merit,
    model_merit,
    trajectory_cost,
)
from cbnirl.sim.sqp.rows import (
    COLLISION,
    FEATURES,
    GOAL,
    Context,
    Rows,
    axis_basis,
    evaluate_rows,
    feature_rows,
    goal_tolerances,
    posture_cost,
)

__all__ = ["FeatureConstraint", "FeatureCost", "LegProblem", "SQPConfig", "SQPResult", "plan_leg"]

_DEFAULT_CONFIG = SQPConfig()  # the default settings (frozen, so one instance is shared)


class _State(NamedTuple):
    q: np.ndarray
    points: np.ndarray
    mu: float
    trust: float
    iterations: int
    rows: Rows | None = None  # the rows at (q, points), once evaluated


def _rows_at(ctx: Context, st: _State) -> Rows:
    """The rows of the state's trajectory: those already evaluated there, or new ones."""
    if st.rows is not None:
        return st.rows
    return evaluate_rows(ctx, st.q, st.points, jacobian=False)


def _violations(rows: Rows, q: np.ndarray) -> Violations:
    viol = group_violation(rows.value, rows.group, len(rows.kind))
    per = [float(viol[rows.kind == k].max(initial=0.0)) for k in (GOAL, FEATURES, COLLISION)]
    limits = float(np.maximum(0.0, np.maximum(JOINT_LOWER - q, q - JOINT_UPPER)).max())
    return Violations(*per, limits)


def _satisfied(v: Violations, cfg: SQPConfig) -> bool:
    return (
        v.goal <= cfg.tol
        and v.features <= cfg.tol
        and v.collision <= cfg.collision_tol
        and v.limits <= 1e-9
    )


def goal_correction(rows: Rows, trial_rows: Rows, tol: np.ndarray | None = None) -> np.ndarray:
    """A second-order correction ``(6,)`` of the last waypoint after a step: the least-norm
    ``d`` with ``h(trial) + J_h d = 0`` for the 5 goal equalities ``h``, ``J_h`` the Jacobian of
    the linearisation (Nocedal & Wright, Sec. 18.3); with a goal tolerance ``tol (5,)``, the
    ``d`` that brings each ``h_i`` back to its tolerance.

    The goal is the one strongly curved equality: a step along its manifold leaves a residual
    of second order that the l1 merit, weighted by mu, rejects (the Maratos effect), and the
    trust region then crawls. Rows 0..4 are ``h`` (see :func:`cbnirl.sim.sqp.rows._goal_block`).
    """
    tol = np.zeros(5) if tol is None else tol
    jac = rows.jacobian[:5, -6:]
    # Rows 0..4 hold h - tol: only the part of h outside its tolerance is corrected.
    h = trial_rows.value[:5] + tol
    residual = h - np.clip(h, -tol, tol)
    return -np.linalg.lstsq(jac, residual, rcond=1e-10)[0]


def _trial(ctx: Context, st: _State, step: np.ndarray) -> tuple[np.ndarray, Rows]:
    """The trajectory after ``step`` and its rows (values only)."""
    q = st.q.copy()
    q[1:] += step.reshape(-1, 6)
    return q, evaluate_rows(ctx, q, st.points, jacobian=False)


def _convexify_and_step(ctx: Context, st: _State, solver: QPSolver) -> tuple[_State, bool]:
    """One linearisation and its trust-region loop. Returns the new state and whether the
    model promised no further improvement (or the trust region collapsed)."""
    cfg = ctx.config
    # At an accepted step's trajectory the trial found the collision pairs: only their
    # gradients are computed here (the same rows).
    rows = evaluate_rows(ctx, st.q, st.points, jacobian=True, known=st.rows)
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
            return st._replace(trust=trust, iterations=st.iterations + 1, rows=rows), True
        new_q, new_rows = _trial(ctx, st, step)
        if old - merit(new_q, new_rows, st.mu) < cfg.improve_ratio * predicted:
            # Rejected: retry once with the goal residual corrected (second order), judged
            # against the same predicted improvement.
            step = step.copy()
            step[-6:] += goal_correction(rows, new_rows, goal_tolerances(ctx.problem))
            step[-6:] = np.clip(step[-6:], JOINT_LOWER - st.q[-1], JOINT_UPPER - st.q[-1])
            new_q, new_rows = _trial(ctx, st, step)
        if old - merit(new_q, new_rows, st.mu) >= cfg.improve_ratio * predicted:
            trust = min(trust * cfg.expand, cfg.trust_max)
            return _State(new_q, st.points, st.mu, trust, st.iterations + 1, new_rows), False
        trust *= cfg.shrink
    return st._replace(trust=trust, iterations=st.iterations + 1, rows=rows), True


def _optimise(ctx: Context, st: _State, solver: QPSolver) -> _State:
    """The penalty loop: optimise for mu until the model stalls (or ``max_iterations``
    linearisations at this mu, TrajOpt's ``max_iter``); raise mu while constraints are
    violated, up to ``mu_init * mu_factor ** mu_increases`` over the whole leg (TrajOpt's cap;
    the dense rounds resume at the mu they reached rather than raising it further, where the
    QPs grow ill-conditioned and slow)."""
    cfg = ctx.config
    mu_max = cfg.mu_init * cfg.mu_factor**cfg.mu_increases * (1 + 1e-9)
    while True:
        stalled, start = False, st.iterations
        while (not stalled and solver.solves < cfg.max_qp_solves
               and st.iterations - start < cfg.max_iterations):  # fmt: skip
            st, stalled = _convexify_and_step(ctx, st, solver)
        rows = _rows_at(ctx, st)
        if _satisfied(_violations(rows, st.q), cfg) or solver.solves >= cfg.max_qp_solves:
            return st
        if st.mu * cfg.mu_factor > mu_max:
            return st
        trust = max(st.trust, cfg.trust_min / cfg.shrink * 1.5)
        st = st._replace(mu=st.mu * cfg.mu_factor, trust=trust)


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


def leg_context(problem: LegProblem, config: SQPConfig = _DEFAULT_CONFIG) -> Context:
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
        cost_hessian(
            problem.n_waypoints, 0.0 if problem.goal_posture is None else problem.posture_weight
        ),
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


def _optimise_dense(ctx: Context, st: _State, solver: QPSolver) -> tuple[_State, bool, bool]:
    """Optimise, check densely, add collision points where samples collide, and repeat (at
    most ``dense_rounds`` times). Returns the state, converged, dense check passed."""
    cfg = ctx.config
    converged = dense_free = False
    for _ in range(cfg.dense_rounds + 1):
        st = _optimise(ctx, st, solver)
        rows = _rows_at(ctx, st)
        converged = _satisfied(_violations(rows, st.q), cfg)
        if not converged:
            break
        extra, hit = _dense_collisions(ctx, st.q)
        dense_free = not hit
        if dense_free or len(extra) == 0:  # clear, or nothing new to constrain
            break
        points = np.vstack([st.points, extra])
        st = st._replace(points=points, trust=max(st.trust, cfg.trust_init), rows=None)
    return st, converged, dense_free


def plan_leg(problem: LegProblem, config: SQPConfig = _DEFAULT_CONFIG) -> SQPResult:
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
    q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    if reason:  # nothing to plan towards: hold the start rather than hand out a guess
        q = np.tile(problem.q0, (problem.n_waypoints, 1))
    points = np.column_stack([np.arange(1, len(q)), np.zeros(len(q) - 1)])
    st = _State(q, points, config.mu_init, config.trust_init, 0)
    solver = QPSolver(config.qp_eps, config.qp_max_iter, config.qp_max_iter_in)
    converged = dense_free = False
    if not reason:
        st, converged, dense_free = _optimise_dense(ctx, st, solver)
    rows = _rows_at(ctx, st)
    v = _violations(rows, st.q)
    if not reason and not converged:
        reason = _reason(v, config, solver.solves)
    elif not reason and not dense_free:
        reason = (
            f"dense check: still in collision after {st.points.shape[0] - len(st.q) + 1} "
            "points added between waypoints"
        )
    n_var = 6 * (problem.n_waypoints - 1) + len(rows.kind)
    posture = 0.0
    if problem.goal_posture is not None:
        posture = posture_cost(problem, st.q[1:], False)[0]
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
        feature_cost=rows.cost - posture,
        posture_cost=posture,
    )
