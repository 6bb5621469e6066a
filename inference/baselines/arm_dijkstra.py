"""The planning baseline of the clamp task (paper Sec. 5): Dijkstra on the tool-pose roadmap with
a single goal (the far end) and collision states removed, turned into an arm path by inverse
kinematics along it. No learning: collision avoidance is specified by hand, as in the paper.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from cbnirl.inference.planning import TaskPlan, at_far_end, dense_path, is_threaded
from cbnirl.sim.arm.ik import home_posture, track_poses
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import (
    RoadmapBuilder,
    ToolRoadmap,
    ToolRoadmapConfig,
    build_tool_roadmap,
)
from cbnirl.sim.tool.space import split

MAX_REPAIRS = 50
FAR_END_TOLERANCE = (0.01, 0.1)


def free_graph(roadmap: ToolRoadmap) -> csr_matrix:
    """Moves between collision-free states, weighted by their length in the pose metric."""
    n, k = roadmap.neighbors.shape
    src = np.repeat(np.arange(n), k)
    dst = roadmap.neighbors.ravel()
    keep = (src != dst) & ~roadmap.collision[src] & ~roadmap.collision[dst]
    length = np.linalg.norm(roadmap.states[dst] - roadmap.states[src], axis=1)
    return csr_matrix((length[keep], (src[keep], dst[keep])), shape=(n, n))


def shortest_free_path(world: PipeWorld, roadmap: ToolRoadmap) -> np.ndarray | None:
    """State indices of the shortest collision-free path from start (0) to goal (1), with
    moves that sweep the clamp through the pipe removed lazily; None if there is none."""
    graph = free_graph(roadmap).tolil()
    for _ in range(MAX_REPAIRS):
        _, pred = dijkstra(graph.tocsr(), indices=0, return_predecessors=True)
        if pred[1] < 0:
            return None
        path = [1]
        while path[-1] != 0:
            path.append(int(pred[path[-1]]))
        path = np.asarray(path[::-1])
        a, b = path[:-1], path[1:]
        hit = np.flatnonzero(world.blocked(roadmap.states[a], roadmap.states[b]))
        if len(hit) == 0:
            return path
        for i in hit:
            graph[a[i], b[i]] = 0
    return None


def plan_dijkstra(
    world: PipeWorld,
    q0: np.ndarray,
    roadmap: ToolRoadmapConfig | None = None,
    scene: ArmScene | None = None,
    kin: ArmKinematics | None = None,
    build: RoadmapBuilder = build_tool_roadmap,
) -> TaskPlan:
    """The Dijkstra baseline from arm pose ``q0`` (``world`` starts at its clamp pose);
    ``build`` builds the roadmap, called as :func:`~cbnirl.sim.tool.roadmap.build_tool_roadmap`
    is (a cache of roadmaps shared between plans passes its own)."""
    t0 = time.perf_counter()
    scene = scene or ArmScene(world.pipe)
    kin = kin or ArmKinematics()
    rm = build(world, roadmap or ToolRoadmapConfig(), progress=False)
    path = shortest_free_path(world, rm)
    q0 = np.asarray(q0, float)
    if path is None:
        return TaskPlan(q0[None], (), False, False, "no collision-free roadmap path", 0.0)
    p, u = split(rm.states[path], world.weight)
    q, ok = track_poses(kin, p, u, q0, posture=home_posture(kin, u))
    q = np.vstack([q0[None], q[1:]])
    reason = "" if ok.all() else f"inverse kinematics lost the path at pose {int(np.argmin(ok))}"
    if not reason and any(scene.in_collision(c) for c in dense_path(q)):
        reason = "the arm path collides (dense check)"
    reached = at_far_end(scene, world, q[-1], FAR_END_TOLERANCE)
    threaded = is_threaded(kin, world, q, FAR_END_TOLERANCE[0])
    if not reason and not reached:
        reason = "the path ends short of the far end"
    if not reason and not threaded:
        reason = "the clamp reaches the far end without the pipe passing through it"
    return TaskPlan(q, (), reached, not reason, reason, time.perf_counter() - t0, threaded)
