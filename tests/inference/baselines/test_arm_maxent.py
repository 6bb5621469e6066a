"""TO + MaxEnt: the MaxEnt reward fitted on a tool-pose roadmap (the numbers fit_maxent gives, a
JSON round trip), its SQP cost (the differentiable features, scaled per waypoint), and a plan
that is TO + Human's leg plus that cost, succeeding or saying why."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from cbnirl.inference.baselines.arm_maxent import (
    ToolReward,
    fit_tool_maxent,
    maxent_cost,
    plan_maxent,
)
from cbnirl.inference.baselines.maxent import MaxEntConfig, fit_maxent
from cbnirl.inference.planning import TaskPlan, plan_far_end, solve
from cbnirl.inference.tool_problem import arm_problem_config, prepare_pipe
from cbnirl.sim.arm.ik import solve_ik
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.pipe.world import TOOL_FEATURES, load_pipe_world
from cbnirl.sim.sqp.solver import LegProblem
from cbnirl.sim.tool.centerline import PIPE_FEATURES
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig
from cbnirl.sim.tool.space import split

torch.set_num_threads(1)  # also proxsuite's OpenMP threads (shared runtime)

FIT = MaxEntConfig(iterations=60)  # a short fit: the numbers, not the optimum, are checked


@pytest.fixture(scope="module")
def prepared():
    world = load_pipe_world("straight")
    cfg = arm_problem_config(roadmap=ToolRoadmapConfig(n_states=1000, seed=0))
    return prepare_pipe(world, config=cfg, progress=False)


@pytest.fixture(scope="module")
def reward(prepared) -> ToolReward:
    # What fit_tool_maxent reads of a run: its problem and projected demonstration.
    run = SimpleNamespace(problem=prepared.problem, visited=prepared.demo.visited)
    return fit_tool_maxent(run, FIT)


@pytest.fixture(scope="module")
def start():
    """The straight pipe's world, scene, kinematics and an arm pose at its default start."""
    world = load_pipe_world("straight")
    scene, kin = ArmScene(world.pipe), ArmKinematics()
    p, u = split(world.start[None], world.weight)
    ik = solve_ik(kin, p, u, HOME_Q[None])
    assert ik.success[0] and not scene.in_collision(ik.q[0])
    return world, scene, kin, ik.q[0]


def test_fitted_reward_is_fit_maxents(prepared, reward) -> None:
    p = prepared.problem
    res = fit_maxent(p.neighbors, p.features, p.start, p.goal, prepared.demo.visited, FIT)
    assert reward.names == TOOL_FEATURES
    np.testing.assert_allclose(reward.reward(p.features), res.reward, atol=1e-4)
    np.testing.assert_allclose(reward.slopes(), reward.weights[:4] / reward.scale[:4])
    with pytest.raises(ValueError, match="columns"):
        reward.reward(p.features[:, :4])


def test_reward_round_trips_through_json(prepared, reward) -> None:
    back = ToolReward.from_dict(json.loads(json.dumps(reward.to_dict())))
    assert back.names == reward.names and back.bias == reward.bias
    for a, b in zip(back[1:], reward[1:], strict=True):
        np.testing.assert_array_equal(a, b)
    f = prepared.problem.features
    np.testing.assert_array_equal(back.reward(f), reward.reward(f))
    with pytest.raises(ValueError, match="format"):
        ToolReward.from_dict({**reward.to_dict(), "format": "other"})


def test_cost_is_the_negative_mean_reward_of_the_pipe_features(reward) -> None:
    cost = maxent_cost(reward, 0.5, 11)
    assert cost.names == PIPE_FEATURES  # collision has no gradient: left out
    np.testing.assert_allclose(cost.weights, -0.05 * reward.slopes())


def test_plan_from_the_default_start(reward, start) -> None:
    world, scene, kin, q0 = start
    plan = plan_maxent(world, q0, reward, scene=scene, kin=kin)
    assert isinstance(plan, TaskPlan) and len(plan.legs) == 1
    leg = plan.legs[0].result
    assert plan.success == (plan.reason == "")
    assert leg.success or plan.reason.startswith("leg 1 (goal): ")
    assert leg.feature_cost != 0.0
    np.testing.assert_array_equal(plan.q[0], q0)
    if plan.success:
        assert plan.reached_far_end and plan.threaded
    with pytest.raises(ValueError, match="weight"):
        plan_maxent(world, q0, reward, scene=scene, kin=kin, weight=-1.0)


def test_legs_are_to_plus_humans_with_the_cost(reward, start, monkeypatch) -> None:
    # Every SQP leg TO + MaxEnt asks for is TO + Human's, field by field, but the cost; with the
    # weight 0 that cost is zero, which plans exactly as none (tests/sim/sqp/test_feature_cost.py).
    # The legs are recorded, not planned, and fail, so that every initial guess is asked for.
    world, scene, kin, q0 = start
    asked: list[LegProblem] = []

    def record(problem, config=None):
        asked.append(problem)
        q = np.tile(problem.q0, (problem.n_waypoints, 1))
        return SimpleNamespace(q=q, success=False, reason="not planned")

    monkeypatch.setattr(solve, "plan_leg", record)
    human = plan_far_end(world, q0, scene=scene, kin=kin)
    n = len(asked)
    plan = plan_maxent(world, q0, reward, scene=scene, kin=kin, weight=0.3)
    assert n >= 1 and len(asked) == 2 * n
    assert (plan.success, plan.reason) == (human.success, human.reason)
    for a, b in zip(asked[:n], asked[n:], strict=True):
        for f in dataclasses.fields(LegProblem):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if f.name == "feature_cost":
                assert x is None and y.names == PIPE_FEATURES
                np.testing.assert_array_equal(y.weights, maxent_cost(reward, 0.3, a.n_waypoints)[1])
            elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
                np.testing.assert_array_equal(x, y)
            else:
                assert x == y or x is y, f.name
