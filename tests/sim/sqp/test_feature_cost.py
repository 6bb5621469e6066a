"""The SQP's optional feature cost (``LegProblem.feature_cost``): its value and gradient equal the
features' and finite differences, it enters the QP's linear term and both merits, a zero cost
leaves the plan exactly as without one, and a cost on the orientation turns the ring to the
pipe."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cbnirl.sim.arm.ik import solve_ik
from cbnirl.sim.arm.ik_single import tool_kinematics
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.pipe.tube import load_pipe
from cbnirl.sim.sqp.features import feature_values, pipe_features_torch
from cbnirl.sim.sqp.problem import FeatureCost, LegProblem, SQPConfig
from cbnirl.sim.sqp.qp import QPSolver, build_qp, cost_gradient, merit, model_merit
from cbnirl.sim.sqp.rows import evaluate_rows
from cbnirl.sim.sqp.solver import leg_context, plan_leg
from cbnirl.sim.tool.centerline import PIPE_FEATURES

torch.set_num_threads(1)  # also proxsuite's OpenMP threads (shared runtime)

WEIGHTS = np.array([-0.7, 1.5, 2.0, 3.0])  # one per PIPE_FEATURES, every sign and size


@pytest.fixture(scope="module")
def straight(kin):
    """The straight pipe, its scene, q0 with the clamp at the opening, the far end and axis."""
    pipe = load_pipe("straight")
    scene = ArmScene(pipe)
    a, b = pipe.centerline
    t = (b - a) / np.linalg.norm(b - a)
    res = solve_ik(kin, a, t, HOME_Q)
    assert res.success[0]
    return pipe, scene, res.q[0], b, t


def _problem(kin, straight, weights, n_waypoints=6) -> LegProblem:
    pipe, scene, q0, goal, axis = straight
    cost = None if weights is None else FeatureCost(PIPE_FEATURES, weights)
    return LegProblem(scene, kin, q0, goal, axis, n_waypoints=n_waypoints, feature_cost=cost)


def _trajectory(kin, problem: LegProblem) -> np.ndarray:
    q1 = solve_ik(kin, problem.goal_position, problem.goal_axis, problem.q0).q[0]
    q = np.linspace(problem.q0, q1, problem.n_waypoints)
    q += np.random.default_rng(11).normal(scale=0.05, size=q.shape)
    q[0] = problem.q0
    return q


def test_feature_cost_value_and_gradient(kin, straight) -> None:
    problem = _problem(kin, straight, WEIGHTS)
    ctx = leg_context(problem, SQPConfig())
    q = _trajectory(kin, problem)
    points = np.column_stack([np.arange(1, len(q)), np.zeros(len(q) - 1)])
    rows = evaluate_rows(ctx, q, points, jacobian=True)
    # Values come from MuJoCo's clamp poses (exactly), which pytorch-kinematics' match to
    # ~1e-8 m.
    p, u = (torch.as_tensor(a) for a in tool_kinematics().poses(q[1:]))
    f = pipe_features_torch(problem.pipe, p, u, ctx.start, PIPE_FEATURES).numpy()
    assert rows.cost == pytest.approx(float((f @ WEIGHTS).sum()), abs=1e-12)
    f_torch = feature_values(kin, problem.pipe, ctx.start, q[1:], PIPE_FEATURES)
    assert rows.cost == pytest.approx(float((f_torch @ WEIGHTS).sum()), abs=1e-6)
    assert evaluate_rows(ctx, q, points, jacobian=False).cost == pytest.approx(rows.cost, abs=1e-12)
    eps, n = 1e-6, 6 * (len(q) - 1)
    fd = np.zeros(n)
    for j in range(n):
        dq = np.zeros_like(q)
        dq[1:].flat[j] = eps
        hi = evaluate_rows(ctx, q + dq, points, jacobian=False).cost
        lo = evaluate_rows(ctx, q - dq, points, jacobian=False).cost
        fd[j] = (hi - lo) / (2 * eps)
    assert np.abs(fd - rows.cost_gradient).max() < 1e-6
    # The QP's linear term, the model merit (first order) and the exact merit carry it.
    qp = build_qp(q, rows, 10.0, 0.1, ctx.hessian)
    np.testing.assert_allclose(qp.g[:n], cost_gradient(q) + rows.cost_gradient, atol=1e-15)
    plain = rows._replace(cost=0.0, cost_gradient=None)
    assert merit(q, rows, 10.0) == pytest.approx(merit(q, plain, 10.0) + rows.cost, abs=1e-12)
    step = np.random.default_rng(2).normal(scale=1e-3, size=n)
    extra = model_merit(q, step, rows, 10.0) - model_merit(q, step, plain, 10.0)
    assert extra == pytest.approx(rows.cost + rows.cost_gradient @ step, abs=1e-12)


def test_zero_feature_cost_plans_exactly_as_none(kin, straight, monkeypatch) -> None:
    # proxsuite's vectorised builds can answer one QP differently in the last bit between calls,
    # and the trust region amplifies that. The planner loads the plain build, which does not
    # (cbnirl.sim.sqp.proxqp), but this test does not rely on it: the plain plan's answers are
    # recorded and replayed, and the zero-cost plan must ask the very same QPs, bit for bit, and
    # end bit for bit the same.
    asked, answers = [], []
    solve = QPSolver.solve

    def record(self, data, same_rows):
        z = solve(self, data, same_rows)
        asked.append(data)
        answers.append(z)
        return z

    def replay(self, data, same_rows):
        i, self.solves = self.solves, self.solves + 1
        assert i < len(asked)
        for got, want in zip(data, asked[i], strict=True):
            np.testing.assert_array_equal(got, want)
        return answers[i]

    monkeypatch.setattr(QPSolver, "solve", record)
    plain = plan_leg(_problem(kin, straight, None))
    monkeypatch.setattr(QPSolver, "solve", replay)
    zero = plan_leg(_problem(kin, straight, np.zeros(4)))
    assert plain.converged
    np.testing.assert_array_equal(zero.q, plain.q)
    assert zero.qp_solves == plain.qp_solves == len(asked)
    assert (zero.iterations, zero.cost, zero.mu) == (plain.iterations, plain.cost, plain.mu)
    assert plain.feature_cost == 0.0 and zero.feature_cost == 0.0


def test_orientation_cost_turns_the_ring_to_the_pipe(kin, straight) -> None:
    # From beside the opening with the ring axis tilted 0.6 rad, to the opening: a cost on the
    # angle to the pipe aligns the waypoints sooner than the displacement cost alone does.
    pipe, scene, _, _, axis = straight
    a = pipe.centerline[0]
    tilted = np.array([0.0, np.cos(0.6), np.sin(0.6)])
    res = solve_ik(kin, a + np.array([0.0, -0.1, 0.08]), tilted, HOME_Q)
    assert res.success[0] and not scene.in_collision(res.q[0])
    angle = PIPE_FEATURES.index("relative_orientation")
    out = []
    for w in (0.0, 1.0):
        cost = FeatureCost(("relative_orientation",), np.array([w]))
        problem = LegProblem(scene, kin, res.q[0], a, axis, n_waypoints=6, feature_cost=cost)
        result = plan_leg(problem)
        assert result.converged, result.reason
        f = feature_values(kin, pipe, problem.start, result.q[1:], PIPE_FEATURES)
        assert result.feature_cost == pytest.approx(w * f[:, angle].sum(), abs=1e-9)
        out.append(f[:, angle].sum())
    assert out[1] < 0.5 * out[0]


def test_bad_feature_costs_are_refused(kin, straight) -> None:
    _, scene, q0, goal, axis = straight
    with pytest.raises(ValueError, match="unknown"):  # collision has no gradient
        LegProblem(scene, kin, q0, goal, axis, feature_cost=FeatureCost(("collision",), [1.0]))
    with pytest.raises(ValueError, match="finite weights"):
        _problem(kin, straight, np.ones(3))
    with pytest.raises(ValueError, match="finite weights"):
        _problem(kin, straight, np.array([1.0, np.nan, 0.0, 0.0]))
