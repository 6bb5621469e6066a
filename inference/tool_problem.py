"""From a pipe world and a clamp demonstration to the model's Problem (cbnirl.models.problem).

The tool-pose counterpart of :func:`cbnirl.inference.problem.prepare`: a 5D roadmap about the
guidance path, the demonstration projected onto it (the same modified Dijkstra, in the pose
metric), then the same problem assembly (candidate features, the grid F, automatic zeta).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cbnirl.inference.problem import Prepared, ProblemConfig, prepare_with
from cbnirl.sim.pipe.demo import expert_tool_demo
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap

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
    # The demonstration touched nothing, so neither does its projection.
    return prepare_with(
        world, cfg, build_tool_roadmap, expert_tool_demo, demo_path, progress, free_only=True
    )
