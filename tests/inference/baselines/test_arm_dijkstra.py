"""The Dijkstra baseline: collision-free roadmap moves only, swept moves removed, and a plan that
says why it fails or reaches the far end threaded and collision free."""

from __future__ import annotations

import numpy as np

from cbnirl.inference.baselines.arm_dijkstra import free_graph, plan_dijkstra, shortest_free_path
from cbnirl.sim.arm.initial_poses import sample_initial_poses
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import load_pipe_world, pipe_world
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap
from cbnirl.sim.tool.space import split

ROADMAP = ToolRoadmapConfig(n_states=2500, seed=1)


def test_free_graph_and_path_avoid_collisions() -> None:
    world = load_pipe_world("bend90")
    rm = build_tool_roadmap(world, ROADMAP, progress=False)
    graph = free_graph(rm).tocoo()
    assert not rm.collision[graph.row].any() and not rm.collision[graph.col].any()
    path = shortest_free_path(world, rm)
    assert path is not None and path[0] == 0 and path[-1] == 1
    states = rm.states[path]
    assert not world.in_collision(states).any()
    assert not world.blocked(states[:-1], states[1:]).any()


def test_plan_reports_success_or_a_reason() -> None:
    base = load_pipe_world("straight")
    scene = ArmScene(base.pipe)
    poses = sample_initial_poses(base, 2, seed=0, scene=scene)
    for state, q0 in zip(poses.states, poses.q, strict=True):
        p, u = split(state[None], base.weight)
        world = pipe_world(base.pipe, np.concatenate([p[0], u[0]]))
        plan = plan_dijkstra(world, q0, ROADMAP, scene=scene)
        assert plan.success == (plan.reason == "")
        np.testing.assert_allclose(plan.q[0], q0)
        if plan.success:
            assert plan.reached_far_end and plan.threaded
            assert not any(scene.in_collision(q) for q in plan.q)
