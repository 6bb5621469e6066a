"""The SQP planner of one arm leg: differentiable pipe features equal the numpy ones; feature,
distance and linearised constraint rows equal finite differences; with no obstacle and no
constraint the optimum is the straight line in joint space; an active constraint holds with
equality; a converged leg along the straight pipe satisfies every constraint when re-checked
independently (numpy features, MuJoCo poses and pair distances); an unreachable goal is
reported, not planned."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest
import torch

from cbnirl.sim.arm.collision import CollisionDistance
from cbnirl.sim.arm.ik import solve_ik
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT, HOME_Q, ArmScene
from cbnirl.sim.arm.ur5e import UR5E_LIMITS
from cbnirl.sim.pipe.tube import BUILTIN_PIPES, load_pipe
from cbnirl.sim.sqp.features import (
    feature_jacobian,
    feature_values,
    pipe_features_torch,
)
from cbnirl.sim.sqp.problem import LegProblem, SQPConfig
from cbnirl.sim.sqp.qp import cost_gradient, cost_hessian, trajectory_cost
from cbnirl.sim.sqp.rows import COLLISION, FEATURES, evaluate_rows
from cbnirl.sim.sqp.solver import leg_context, plan_leg
from cbnirl.sim.tool.centerline import PIPE_FEATURES, pipe_features

torch.set_num_threads(1)  # also proxsuite's OpenMP threads (shared runtime)

STRAIGHT_CONSTRAINTS = (("centre_alignment", 0.0, 0.01), ("relative_orientation", 0.0, 0.1))


@pytest.fixture(scope="module")
def straight():
    """The straight pipe, its scene, and the clamp threaded at the opening (q0 by IK)."""
    pipe = load_pipe("straight")
    scene = ArmScene(pipe)
    a, b = pipe.centerline
    t = (b - a) / np.linalg.norm(b - a)
    res = solve_ik(ArmKinematics(), a, t, HOME_Q)
    assert res.success[0] and not scene.in_collision(res.q[0])
    return pipe, scene, res.q[0], b, t


@pytest.fixture(scope="module")
def straight_leg(kin, straight):
    """The leg of 4(e) solved once: q0 threaded at the opening, goal at the far end."""
    pipe, scene, q0, goal, axis = straight
    problem = LegProblem(scene, kin, q0, goal, axis, STRAIGHT_CONSTRAINTS)
    plan_leg(problem)  # warm-up: first calls of torch and proxsuite allocate
    t0 = time.perf_counter()
    result = plan_leg(problem)
    return problem, result, time.perf_counter() - t0


# --- (a) features and linearisations against references --------------------------------------


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_torch_features_equal_numpy(name) -> None:
    pipe = load_pipe(name)
    rng = np.random.default_rng(3)
    p = pipe.centerline[rng.integers(len(pipe.centerline), size=400)]
    p = p + rng.normal(scale=0.05, size=p.shape)
    u = rng.normal(size=(400, 3))
    start = np.array([0.3, 0.1, 0.4])
    ref = pipe_features(pipe, p, u, start)
    got = pipe_features_torch(pipe, torch.tensor(p), torch.tensor(u), start).numpy()
    assert np.abs(got - ref).max() < 1e-9
    names = ("relative_orientation", "progress")  # a subset, in another order
    sub = pipe_features_torch(pipe, torch.tensor(p), torch.tensor(u), start, names).numpy()
    assert np.abs(sub - ref[:, [3, 0]]).max() < 1e-9


def test_orientation_near_alignment_is_accurate() -> None:
    # numpy's arccos loses half its digits at 0 (error up to sqrt(2 eps) ~ 2e-8 rad); the
    # torch atan2 form is exact there: compare with the angle that was put in.
    pipe = load_pipe("straight")
    angles = np.array([0.0, 1e-9, 1e-7, 1e-5, 1e-3])
    u = np.stack([np.zeros(5), np.cos(angles), np.sin(angles)], axis=1)
    p = np.tile([0.45, 0.0, 0.25], (5, 1))
    got = pipe_features_torch(pipe, torch.tensor(p), torch.tensor(u), p[0])[:, 3].numpy()
    assert np.abs(got - angles).max() <= 1e-15 + 1e-18  # the norm's floor: sqrt(1e-30)
    ref = pipe_features(pipe, p, u, p[0])[:, 3]
    assert np.abs(got - ref).max() < 3e-8


def test_feature_jacobian_equals_finite_differences(kin, straight) -> None:
    pipe, _, q0, _, _ = straight
    rng = np.random.default_rng(5)
    q = q0 + rng.normal(scale=0.05, size=(6, 6))
    start = np.array([0.3, -0.3, 0.4])
    values, jac = feature_jacobian(kin, pipe, start, q, PIPE_FEATURES)
    assert values.shape == (6, 4) and jac.shape == (6, 4, 6)
    assert np.abs(values - feature_values(kin, pipe, start, q, PIPE_FEATURES)).max() < 1e-15
    eps = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = eps
        hi = feature_values(kin, pipe, start, q + dq, PIPE_FEATURES)
        lo = feature_values(kin, pipe, start, q - dq, PIPE_FEATURES)
        assert np.abs((hi - lo) / (2 * eps) - jac[:, :, j]).max() < 1e-6


def test_distance_gradient_equals_finite_differences(straight) -> None:
    _, scene, q0, _, _ = straight
    dist = CollisionDistance(scene, cutoff=0.06)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(3):
        q = q0 + rng.normal(scale=0.01, size=6)
        rows = dist.query(q)
        assert len(rows.distance) > 10 and rows.distance.min() > 0  # near, not touching
        assert rows.environment.sum() > 10  # ring against the pipe; links against each other
        for g1, g2, d, grad in zip(
            rows.geom1, rows.geom2, rows.distance, rows.gradient, strict=True
        ):
            assert dist.pair_distance(q, g1, g2)[0] == pytest.approx(d, abs=1e-9)
            fd = np.zeros(6)
            for j in range(6):
                dq = np.zeros(6)
                dq[j] = 1e-6
                fd[j] = (
                    dist.pair_distance(q + dq, g1, g2)[0] - dist.pair_distance(q - dq, g1, g2)[0]
                )
            assert np.abs(fd / 2e-6 - grad).max() < 1e-6
            checked += 1
    assert checked > 30


def test_critical_pairs_are_the_querys_most_violated_with_its_gradients(straight) -> None:
    _, scene, q0, _, _ = straight
    dist = CollisionDistance(scene, cutoff=0.06)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = q0 + rng.normal(scale=0.05, size=6)
        full = dist.query(q)
        g = np.where(full.environment, 0.004, 0.005) - full.distance
        order = [i for i in np.argsort(-g, kind="stable") if g[i] > -0.03][:4]
        rows, value = dist.critical(q, (0.004, 0.005), 0.03, 4)
        assert np.array_equal(value, g[order]) and len(value) == min(4, (g > -0.03).sum())
        assert np.array_equal(rows.geom1, full.geom1[order])
        assert np.array_equal(rows.gradient, full.gradient[order])
        values_only, again = dist.critical(q, (0.004, 0.005), 0.03, 4, gradient=False)
        assert values_only.gradient is None and np.array_equal(again, value)
        dist.query(q0)  # the data elsewhere: linearise must move it back to q
        assert np.array_equal(dist.linearise(q, values_only).gradient, rows.gradient)


def test_a_linearisation_reusing_a_trials_pairs_is_the_same(kin, straight) -> None:
    """``evaluate_rows(known=...)`` (what an accepted trial hands on) gives the rows of a fresh
    linearisation, bit for bit, for trajectories through the pipe with a point between
    waypoints."""
    pipe, scene, q0, goal, axis = straight
    problem = LegProblem(scene, kin, q0, goal, axis, STRAIGHT_CONSTRAINTS, n_waypoints=6)
    ctx = leg_context(problem, SQPConfig())
    q1 = solve_ik(kin, goal, axis, q0).q[0]
    rng = np.random.default_rng(12)
    points = np.array([[t, 0.0] for t in range(1, 6)] + [[2, 0.35]])
    for _ in range(3):
        q = np.linspace(q0, q1, 6) + rng.normal(scale=0.01, size=(6, 6))
        q[0] = q0
        trial = evaluate_rows(ctx, q, points, jacobian=False)
        assert trial.jacobian is None and len(trial.pairs) == len(points)
        assert sum(len(g) for _, g in trial.pairs) > 0  # pairs to reuse
        fresh = evaluate_rows(ctx, q, points, jacobian=True)
        reused = evaluate_rows(ctx, q, points, jacobian=True, known=trial)
        for a, b in zip(fresh[:4], reused[:4], strict=True):
            assert np.array_equal(a, b)


def test_linearised_rows_equal_finite_differences(kin, straight) -> None:
    # The initial guess of the straight leg cuts through the pipe: every kind of row is live.
    # An extra collision point between waypoints 2 and 3 checks the split of its gradient.
    pipe, scene, q0, goal, axis = straight
    problem = LegProblem(scene, kin, q0, goal, axis, STRAIGHT_CONSTRAINTS, n_waypoints=6)
    ctx = leg_context(problem, SQPConfig())
    q1 = solve_ik(kin, goal, axis, q0).q[0]
    q = np.linspace(q0, q1, 6) + np.random.default_rng(11).normal(scale=0.01, size=(6, 6))
    q[0] = q0
    points = np.array([[t, 0.0] for t in range(1, 6)] + [[2, 0.35]])
    rows = evaluate_rows(ctx, q, points, jacobian=True)
    assert rows.jacobian.shape == (len(rows.value), 30)
    kind = rows.kind[rows.group]
    assert (rows.value[kind == FEATURES] > 0).any() and (rows.value[kind == COLLISION] > 0).any()
    eps = 1e-6
    fd = np.zeros_like(rows.jacobian)
    for j in range(30):
        dq = np.zeros((5, 6))
        dq.flat[j] = eps
        hi = evaluate_rows(ctx, q + np.vstack([np.zeros(6), dq]), points, jacobian=False)
        lo = evaluate_rows(ctx, q - np.vstack([np.zeros(6), dq]), points, jacobian=False)
        fd[:, j] = (hi.value - lo.value) / (2 * eps)
    assert np.abs(fd - rows.jacobian).max() < 1e-6
    # Each feature row touches its waypoint only; the extra point's rows touch waypoints 2, 3.
    extra = rows.group == rows.group.max()  # the last group is the extra point's
    touched = np.flatnonzero(np.abs(rows.jacobian[extra]).sum(axis=0) > 0) // 6
    assert set(touched) == {1, 2}  # blocks of q[2] and q[3] (block 0 is q[1])
    for g in np.unique(rows.group[kind == FEATURES]):
        assert len(set(np.flatnonzero(np.abs(rows.jacobian[rows.group == g]).sum(0)) // 6)) == 1


def test_cost_gradient_and_hessian_are_those_of_the_cost() -> None:
    rng = np.random.default_rng(13)
    q = rng.normal(size=(5, 6))
    grad = cost_gradient(q)
    eps = 1e-6
    for j in range(24):
        dq = np.zeros((5, 6))
        dq[1:].flat[j] = eps
        fd = (trajectory_cost(q + dq) - trajectory_cost(q - dq)) / (2 * eps)
        assert fd == pytest.approx(grad[j], abs=1e-6)
    step = rng.normal(size=24)
    moved = q.copy()
    moved[1:] += step.reshape(4, 6)
    quad = trajectory_cost(q) + grad @ step + 0.5 * step @ cost_hessian(5) @ step
    assert trajectory_cost(moved) == pytest.approx(quad, rel=1e-12)


# --- (b) known optima ------------------------------------------------------------------------


def _goal_pose(scene: ArmScene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return scene.clamp_pose(q)


def test_free_leg_is_the_straight_line_in_joint_space(kin) -> None:
    scene = ArmScene()  # the table only
    q_goal = HOME_Q + np.array([0.4, -0.2, 0.3, 0.2, 0.3, 0.5])
    assert not any(scene.in_collision(q) for q in np.linspace(HOME_Q, q_goal, 50))
    p, u = _goal_pose(scene, q_goal)
    problem = LegProblem(scene, kin, HOME_Q, p, u, n_waypoints=12)
    # The optimum to 1e-6 needs a tighter stop than the default's (a predicted gain below
    # 1e-4, TrajOpt's), which ends within about that of the optimal cost.
    res = plan_leg(problem, SQPConfig(min_model_improve=1e-8))
    default = plan_leg(problem)
    assert default.converged and res.cost <= default.cost <= res.cost + 2e-4
    assert res.converged and res.dense_collision_free, res.reason
    steps = np.diff(res.q, axis=0)
    assert np.abs(steps - steps.mean(axis=0)).max() < 1e-6  # equally spaced on a line
    # KKT: the goal leaves the last waypoint one free direction (the roll about u, with 6 joints
    # for 5 pose coordinates); the straight line from q0 is normal to it there.
    jac_tool, pose = kin.tool_jacobian(res.q[-1:], CLAMP_MOUNT)
    jac_tool, u_end = jac_tool[0].numpy(), pose[0, :3, 2].numpy()
    du = np.cross(jac_tool[3:].T, u_end).T
    free = np.linalg.svd(np.vstack([jac_tool[:3], du]))[2][-1]  # null direction of the goal
    assert abs(free @ (res.q[-1] - HOME_Q)) < 1e-6 * np.linalg.norm(res.q[-1] - HOME_Q)
    assert res.cost <= trajectory_cost(np.linspace(HOME_Q, q_goal, 12)) + 1e-9


def test_active_feature_constraint_holds_with_equality(kin, straight) -> None:
    # The straight leg without the pipe as an obstacle: features still refer to it. Free, the
    # clamp strays ~6 cm from the centre line; with centre_alignment <= 0.01 it must touch 0.01.
    pipe, _, q0, goal, axis = straight
    scene = ArmScene()
    free = plan_leg(LegProblem(scene, kin, q0, goal, axis, pipe=pipe, n_waypoints=12))
    assert free.converged
    start = scene.clamp_pose(q0)[0]

    def centre(q):
        pu = [scene.clamp_pose(x) for x in q]
        p, u = np.array([a for a, _ in pu]), np.array([b for _, b in pu])
        return pipe_features(pipe, p, u, start)[1:, 2]

    assert centre(free.q).max() > 0.03
    cons = (("centre_alignment", 0.0, 0.01),)
    res = plan_leg(LegProblem(scene, kin, q0, goal, axis, cons, pipe=pipe, n_waypoints=12))
    assert res.converged, res.reason
    c = centre(res.q)
    assert c.max() <= 0.01 + 1e-4
    assert np.sum(c >= 0.01 - 1e-4) >= 3  # active at several waypoints
    assert res.cost > free.cost


# --- (c) and (e): the straight-pipe leg --------------------------------------------------------


def test_straight_leg_converges_collision_free(straight_leg, record_property) -> None:
    problem, res, seconds = straight_leg
    record_property("sqp_seconds", seconds)
    print(
        f"\nstraight leg: {seconds:.3f} s, {res.iterations} linearisations, {res.qp_solves} QP "
        f"solves, QP {res.qp_size.variables} variables x {res.qp_size.inequality} rows"
    )
    assert res.converged and res.dense_collision_free and res.success, res.reason
    assert res.q.shape == (20, 6) and np.array_equal(res.q[0], problem.q0)
    assert res.violations.goal <= 1e-4 and res.violations.features <= 1e-4
    assert res.violations.collision <= 1e-3 and res.violations.limits == 0.0
    assert seconds < 5.0  # loose: benchmarks/bench_sqp.py measures the time


def _admitted(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    """Do MuJoCo's contype/conaffinity and body excludes let geoms g1 and g2 collide?"""
    ok = (model.geom_contype[g1] & model.geom_conaffinity[g2]) or (
        model.geom_contype[g2] & model.geom_conaffinity[g1]
    )
    b1, b2 = sorted((int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])))
    return bool(ok) and ((b1 << 16) + b2) not in set(model.exclude_signature.tolist())


def test_converged_leg_satisfies_every_constraint_independently(straight_leg) -> None:
    problem, res, _ = straight_leg
    scene, pipe = problem.scene, problem.pipe
    poses = [scene.clamp_pose(q) for q in res.q]  # MuJoCo's clamp site, not the torch chain
    p, u = np.array([a for a, _ in poses]), np.array([b for _, b in poses])
    # Goal (sign included).
    assert np.linalg.norm(p[-1] - problem.goal_position) <= 1e-4
    assert np.arccos(np.clip(u[-1] @ problem.goal_axis, -1, 1)) <= 1e-4
    # Features at waypoints 2..L.
    f = pipe_features(pipe, p, u, p[0])[1:]
    assert f[:, 2].max() <= 0.01 + 1e-4 and f[:, 3].max() <= 0.1 + 1e-4
    # Clearance: every moving geom against every environment geom the scene's filters admit
    # (not the first link against the table it stands on), by mj_geomDistance.
    model, data = scene.model, mujoco.MjData(scene.model)
    static = model.body_weldid[model.geom_bodyid] == 0
    pairs = [
        (int(g1), int(g2))
        for g1 in np.flatnonzero(~static)
        for g2 in np.flatnonzero(static)
        if _admitted(model, g1, g2)
    ]
    assert len(pairs) >= 20
    for q in res.q[1:]:
        data.qpos[scene.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        for g1, g2 in pairs:
            assert mujoco.mj_geomDistance(model, data, g1, g2, 1.0, None) >= problem.margin - 1e-3
        assert not scene.in_collision(q)  # self pairs too
    lo, hi = np.array(UR5E_LIMITS).T
    assert np.all((res.q >= lo) & (res.q <= hi))


def test_dense_check_adds_points_between_far_waypoints(kin, straight) -> None:
    # Three waypoints: the ring would sweep through the pipe between them; the dense check
    # finds it and the added point's rows push the segment clear.
    pipe, scene, q0, goal, axis = straight
    res = plan_leg(LegProblem(scene, kin, q0, goal, axis, STRAIGHT_CONSTRAINTS, n_waypoints=3))
    assert res.dense_points >= 1
    assert res.converged and res.dense_collision_free, res.reason
    for t in range(2):
        for s in np.linspace(0.0, 1.0, 101):
            assert not scene.in_collision((1 - s) * res.q[t] + s * res.q[t + 1])


def test_symmetric_ring_accepts_either_axis_sign(kin, straight, straight_leg) -> None:
    # The goal given with the axis reversed: with symmetric=True the plan ends with u = +t,
    # the sign the start already has, and costs what the signed plan to +t does.
    pipe, scene, q0, goal, axis = straight
    _, signed, _ = straight_leg
    problem = LegProblem(scene, kin, q0, goal, -axis, STRAIGHT_CONSTRAINTS, symmetric=True)
    res = plan_leg(problem)
    assert res.success, res.reason
    assert scene.clamp_pose(res.q[-1])[1] @ axis == pytest.approx(1.0, abs=1e-8)
    assert res.cost == pytest.approx(signed.cost, rel=1e-3)


# --- (d) infeasible goals ----------------------------------------------------------------------


def test_unreachable_goal_is_reported_not_planned(kin, straight) -> None:
    pipe, scene, q0, _, axis = straight
    res = plan_leg(LegProblem(scene, kin, q0, [2.0, 0.0, 0.3], axis, STRAIGHT_CONSTRAINTS))
    assert not res.converged and not res.success
    assert "infeasible: goal out of reach" in res.reason
    assert res.qp_solves == 0
    assert np.array_equal(res.q, np.tile(q0, (20, 1)))  # the start held, no made-up path


def test_unreachable_goal_from_a_given_trajectory_is_not_converged(kin, straight) -> None:
    # With an initial trajectory there is no IK check: the SQP itself must give up.
    pipe, scene, q0, _, axis = straight
    initial = np.linspace(q0, q0 + 0.2, 5)
    problem = LegProblem(scene, kin, q0, [2.0, 0.0, 0.3], axis, n_waypoints=5, initial=initial)
    res = plan_leg(problem, SQPConfig(max_qp_solves=60))
    assert not res.converged
    assert "goal" in res.reason and res.violations.goal > 0.5


def test_bad_problems_are_refused(kin, straight) -> None:
    pipe, scene, q0, goal, axis = straight
    with pytest.raises(ValueError, match="unknown feature"):
        LegProblem(scene, kin, q0, goal, axis, (("wobble", 0.0, 1.0),))
    with pytest.raises(ValueError, match="joint limits"):
        LegProblem(scene, kin, q0 + np.array([0, 0, 10.0, 0, 0, 0]), goal, axis)
    with pytest.raises(ValueError, match="need a pipe"):
        LegProblem(ArmScene(), kin, q0, goal, axis, STRAIGHT_CONSTRAINTS)
    with pytest.raises(ValueError, match="initial"):
        LegProblem(scene, kin, q0, goal, axis, initial=np.zeros((3, 6)))


# --- goal tolerance ----------------------------------------------------------------------------


def test_goal_tolerance_stops_short_within_it(kin) -> None:
    scene = ArmScene()
    q_goal = HOME_Q + np.array([0.4, -0.2, 0.3, 0.2, 0.3, 0.5])
    p, u = _goal_pose(scene, q_goal)
    exact = plan_leg(LegProblem(scene, kin, HOME_Q, p, u, n_waypoints=12))
    tol = (0.02, 0.05)
    res = plan_leg(LegProblem(scene, kin, HOME_Q, p, u, n_waypoints=12, goal_tolerance=tol))
    assert exact.converged and res.converged, res.reason
    p_end, u_end = scene.clamp_pose(res.q[-1])
    err = np.abs(p_end - p)
    assert err.max() <= tol[0] + 1e-4
    assert (
        np.abs(np.linalg.svd(np.eye(3) - np.outer(u, u))[0][:, :2].T @ u_end).max() <= tol[1] + 1e-3
    )
    assert res.cost < exact.cost - 1e-4  # the slack is used: the optimum stops short
    assert err.max() >= tol[0] - 1e-3  # on the boundary of the tolerance box


def test_goal_inside_the_margin_needs_a_tolerance(kin, straight) -> None:
    # The far end 1.7 cm off the centre line: the ring clears the pipe by 3 mm there, inside a
    # 4 mm margin. Held exactly, the goal contradicts the margin; with a 1 cm tolerance the leg
    # ends clear of it.
    pipe, scene, q0, goal, axis = straight
    off = goal + 0.017 * np.array([0.0, 0.0, 1.0])
    cons = (("centre_alignment", 0.0, 0.02), ("relative_orientation", 0.0, 0.1))
    common = dict(pipe=pipe, n_waypoints=20, margin=0.004)
    exact = plan_leg(LegProblem(scene, kin, q0, off, axis, cons, **common))
    loose = plan_leg(
        LegProblem(scene, kin, q0, off, axis, cons, goal_tolerance=(0.01, 0.1), **common)
    )
    assert not exact.converged and "collision" in exact.reason
    assert loose.success, loose.reason
    dist = CollisionDistance(scene, cutoff=0.05)
    assert min(dist.query(q, gradient=False).distance.min(initial=1.0) for q in loose.q) >= 0.003
    p_end, _ = scene.clamp_pose(loose.q[-1])
    assert np.abs(p_end - off).max() <= 0.01 + 1e-4


def test_bad_goal_tolerance_is_refused(kin, straight) -> None:
    pipe, scene, q0, goal, axis = straight
    with pytest.raises(ValueError, match="goal_tolerance"):
        LegProblem(scene, kin, q0, goal, axis, goal_tolerance=(-0.01, 0.1))
