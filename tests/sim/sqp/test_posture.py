"""The SQP's optional posture cost (``LegProblem.goal_posture``): its value and gradient equal
finite differences, its Hessian is in the QP's and the model merit is exact for it, it moves the
leg's end to the requested roll about the ring axis, and bad postures are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cbnirl.sim.arm.ik import solve_ik, tool_forward
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.pipe.tube import load_pipe
from cbnirl.sim.sqp.problem import LegProblem, SQPConfig
from cbnirl.sim.sqp.qp import cost_gradient, cost_hessian, merit, model_merit, trajectory_cost
from cbnirl.sim.sqp.rows import evaluate_rows
from cbnirl.sim.sqp.solver import leg_context, plan_leg

torch.set_num_threads(1)  # also proxsuite's OpenMP threads (shared runtime)


@pytest.fixture(scope="module")
def setting(kin):
    """The straight pipe's scene, a start above the opening, and the opening's pose."""
    pipe = load_pipe("straight")
    scene = ArmScene(pipe)
    a, b = pipe.centerline
    t = (b - a) / np.linalg.norm(b - a)
    start = solve_ik(kin, a + np.array([0.0, -0.12, 0.1]), t, HOME_Q)
    assert start.success[0] and not scene.in_collision(start.q[0])
    return scene, start.q[0], a, t


def _problem(kin, setting, posture, weight=1.0, n_waypoints=6) -> LegProblem:
    scene, q0, goal, axis = setting
    return LegProblem(
        scene, kin, q0, goal, axis, n_waypoints=n_waypoints, goal_posture=posture,
        posture_weight=weight,
    )  # fmt: skip


def test_posture_cost_value_gradient_hessian_and_model(kin, setting) -> None:
    rng = np.random.default_rng(5)
    posture, w = HOME_Q + rng.normal(scale=0.3, size=6), 0.7
    problem = _problem(kin, setting, posture, w)
    ctx = leg_context(problem, SQPConfig())
    q = np.linspace(problem.q0, posture, 6) + rng.normal(scale=0.05, size=(6, 6))
    q[0] = problem.q0
    points = np.column_stack([np.arange(1, len(q)), np.zeros(len(q) - 1)])
    rows = evaluate_rows(ctx, q, points, jacobian=True)
    assert rows.cost == pytest.approx(w * np.sum((q[-1] - posture) ** 2), abs=1e-12)
    eps, n = 1e-6, 30

    def total(x):  # displacements + posture, of the free waypoints' flat angles
        z = q.copy()
        z[1:] = x.reshape(-1, 6)
        return trajectory_cost(z) + evaluate_rows(ctx, z, points, jacobian=False).cost

    x = q[1:].reshape(-1)
    fd = np.array([(total(x + eps * e) - total(x - eps * e)) / (2 * eps) for e in np.eye(n)])
    grad = rows.cost_gradient
    np.testing.assert_array_equal(grad[:-6], 0.0)  # the last waypoint's alone
    np.testing.assert_allclose(cost_gradient(q) + grad, fd, atol=1e-7)
    # The QP's Hessian: of the displacements and the posture together (finite differences).
    h = 1e-4
    fd_h = np.array(
        [[(total(x + h * a + h * b) - total(x + h * a) - total(x + h * b) + total(x)) / h**2
          for b in np.eye(n)] for a in np.eye(n)]
    )  # fmt: skip
    np.testing.assert_allclose(ctx.hessian, fd_h, atol=1e-5)
    assert np.array_equal(ctx.hessian, cost_hessian(6, w))
    # The model merit is exact for a quadratic cost (no constraint violated by a zero mu).
    step = rng.normal(scale=1e-2, size=n)
    new = q.copy()
    new[1:] += step.reshape(-1, 6)
    assert model_merit(q, step, rows, 0.0) == pytest.approx(total(new[1:].reshape(-1)), abs=1e-12)
    assert merit(q, rows, 0.0) == pytest.approx(total(x), abs=1e-12)


def test_posture_chooses_the_roll_of_the_legs_end(kin, setting) -> None:
    # The goal pose leaves the roll about the ring axis free: two IK solutions of it, the
    # leg pulled to either ends nearer it than the plain leg does, at the same pose.
    scene, q0, goal, axis = setting
    plain = plan_leg(_problem(kin, setting, None))
    assert plain.converged
    rng = np.random.default_rng(0)
    ends = []
    for _ in range(20):
        res = solve_ik(kin, goal, axis, plain.q[-1] + rng.normal(scale=0.6, size=6), restarts=0)
        if res.success[0] and not scene.in_collision(res.q[0]):
            if np.abs(res.q[0] - plain.q[-1]).max() > 0.3:
                ends.append(res.q[0])
    assert ends, "no IK solution of the goal with another roll"
    posture = ends[0]
    pulled = plan_leg(_problem(kin, setting, posture, 5.0))
    assert pulled.success, pulled.reason
    d_plain = np.linalg.norm(plain.q[-1] - posture)
    d_pulled = np.linalg.norm(pulled.q[-1] - posture)
    assert d_pulled < 0.5 * d_plain
    p, u = (t.numpy()[0] for t in tool_forward(kin, pulled.q[-1:]))
    np.testing.assert_allclose(p, goal, atol=1e-4)
    assert float(u @ axis) > 1 - 1e-4
    assert pulled.posture_cost == pytest.approx(5.0 * d_pulled**2, rel=1e-9)
    assert plain.posture_cost == 0.0


@pytest.mark.parametrize(
    "posture, weight, match",
    [(np.zeros(5), 1.0, "goal_posture"), (np.full(6, np.nan), 1.0, "goal_posture"),
     (HOME_Q, -1.0, "posture_weight"), (HOME_Q, np.inf, "posture_weight")],
)  # fmt: skip
def test_bad_postures_are_refused(kin, setting, posture, weight, match) -> None:
    with pytest.raises(ValueError, match=match):
        _problem(kin, setting, posture, weight)
