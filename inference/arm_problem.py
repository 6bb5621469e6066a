"""From a pipe world and a clamp demonstration to the model's Problem (cbnirl.models.problem).

The tool-pose counterpart of :func:`cbnirl.inference.problem.prepare`: a 5D roadmap about the
guidance path, the demonstration projected onto it (the same modified Dijkstra, in the pose
metric), then the same problem assembly (candidate features, the grid F, automatic zeta).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cbnirl.inference.problem import Prepared, ProblemConfig, make_problem
from cbnirl.sim.pipe_demo import expert_tool_demo
from cbnirl.sim.pipe_world import PipeWorld
from cbnirl.sim.projection import project_demo
from cbnirl.sim.tool_roadmap import ToolRoadmapConfig, build_tool_roadmap

# Tool features are in metres and radians, not ratios: the floor of the automatic zeta is
# 5 mm (or 5 mrad); the roadmap's resolution sets the rest.
ARM_ZETA_MIN = 0.005


def arm_problem_config(**overrides) -> ProblemConfig:
    """The problem settings of the clamp-passing task (tool-pose roadmap, zeta floor)."""
    base = ProblemConfig(roadmap=ToolRoadmapConfig(), zeta_min=ARM_ZETA_MIN)
    return dataclasses.replace(base, **overrides)


def prepare_pipe(
    world: PipeWorld,
    demo_path: np.ndarray | None = None,
    config: ProblemConfig | None = None,
    progress: bool = True,
) -> Prepared:
    """Roadmap, projection and problem of a pipe world; the expert is used if no demo is given."""
    cfg = config or arm_problem_config()
    if not isinstance(cfg.roadmap, ToolRoadmapConfig):
        raise TypeError("a pipe world needs ProblemConfig(roadmap=ToolRoadmapConfig(...))")
    seconds = {}
    t0 = time.perf_counter()
    roadmap = build_tool_roadmap(world, cfg.roadmap, progress=progress)
    seconds["roadmap"] = time.perf_counter() - t0
    path = expert_tool_demo(world) if demo_path is None else np.asarray(demo_path, dtype=float)
    t0 = time.perf_counter()
    # The demonstration touched nothing, so neither does its projection.
    demo = project_demo(
        roadmap, path, weight=cfg.projection_weight, source="demo", allowed=~roadmap.collision
    )
    seconds["projection"] = time.perf_counter() - t0
    problem, bands = make_problem(world, roadmap, demo, cfg)
    return Prepared(world, roadmap, demo, problem, cfg, seconds, bands)
