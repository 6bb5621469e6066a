"""The planners of Table 1's methods, one factory each (the ``target`` of an entry of
:data:`cbnirl.analysis.methods.ARM_METHODS`; docs/architecture.md, "Registries").

A factory takes the inputs of one call of
:func:`~cbnirl.analysis.jobs.arm_plan.plan_initial_poses` (:class:`PlannerInputs`) and returns a
:data:`Planner`, called once per initial pose. Each imports its method's code when called: the
MaxEnt baseline loads JAX and optax, which the others need not.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cbnirl.inference.planning import TaskPlan
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import RoadmapBuilder

LEG_RULE = "own+held"  # the arm's rule: see cbnirl.inference.replay.task.held_bands
# Never carried into a leg by "own+held": the planner holds clearance itself (PlanConfig.margin).
HELD_EXCLUDE = ("collision",)
DEFAULT_N_STATES = 5000  # roadmap states of Dijkstra without a run (ToolRoadmapConfig's default)

# One planner call: (pose's world, q0, pose index, scene, kinematics) -> (plan, extra record).
Planner = Callable[[PipeWorld, np.ndarray, int, ArmScene, ArmKinematics], tuple[TaskPlan, dict]]


class PlannerInputs(NamedTuple):
    """What a planner factory gets.

    Attributes
    ----------
    run : the loaded run of ``run_dir``, or None.
    n_states : roadmap states of the replays and of Dijkstra (None: the run's).
    seed : seed of the sample; pose ``k``'s roadmaps are seeded ``seed + k``.
    build : the roadmap builder (a cached one with a roadmap cache).
    reward_file : a MaxEnt reward JSON, or None.
    out : the result being built: a factory may add to it (``maxent``: the fitted reward and
        ``seconds["maxent_fit"]``).
    """

    run: Any
    n_states: int | None
    seed: int
    build: RoadmapBuilder
    reward_file: str | None
    out: dict[str, Any]


def arm_task(run: Any) -> Any:
    """The learned task a run of ``cbnirl arm fit`` replays: its posterior mode under the arm's
    leg rule (:data:`LEG_RULE`, :data:`HELD_EXCLUDE`), a
    :class:`~cbnirl.inference.replay.task.LearnedTask`."""
    from cbnirl.inference.replay.task import task_from_mode

    mode = run.result.mode
    return task_from_mode(run.problem, run.layout, mode, LEG_RULE, HELD_EXCLUDE)


def learned_planner(inputs: PlannerInputs) -> Planner:
    """TO + the run's learned task (:func:`~cbnirl.inference.planning.plan_task`)."""
    from cbnirl.analysis.jobs.arm_predict import pipe_predict_config
    from cbnirl.inference.planning import PlanConfig, plan_task

    run, seed, build = inputs.run, inputs.seed, inputs.build
    task = arm_task(run)
    extra = {} if inputs.n_states is None else {"roadmap_n_states": inputs.n_states}

    def plan(world, q0, k, scene, kin):
        cfg = pipe_predict_config(run, seed=seed + k, **extra)
        out, pred = plan_task(task, world, q0, cfg, PlanConfig(), scene, kin, build)
        return out, {"replay_reached": bool(pred.reached_goal), "replay_legs": len(pred.legs)}

    return plan


def dijkstra_planner(inputs: PlannerInputs) -> Planner:
    """The roadmap baseline (:func:`~cbnirl.inference.baselines.arm_dijkstra.plan_dijkstra`)
    with the run's roadmap settings (the defaults without a run)."""
    from cbnirl.inference.baselines.arm_dijkstra import plan_dijkstra
    from cbnirl.sim.tool.roadmap import ToolRoadmapConfig

    run, seed, build = inputs.run, inputs.seed, inputs.build
    rm = dict(run.config["problem"]["roadmap"]) if run is not None else {}
    rm["n_states"] = inputs.n_states or rm.get("n_states", DEFAULT_N_STATES)

    def plan(world, q0, k, scene, kin):
        cfg = ToolRoadmapConfig(**{**rm, "seed": seed + k})
        return plan_dijkstra(world, q0, cfg, scene, kin, build), {}

    return plan


def human_planner(inputs: PlannerInputs) -> Planner:
    """TO + the hand-written far-end goal (:func:`~cbnirl.inference.planning.plan_far_end`)."""
    from cbnirl.inference.planning import plan_far_end

    return lambda world, q0, k, scene, kin: (plan_far_end(world, q0, None, scene, kin), {})


def load_reward(path: str | Path) -> Any:
    """A MaxEnt tool reward from JSON: ``ToolReward.to_dict()`` itself, or a file holding it
    under ``"reward"`` (the results file of a ``maxent`` plan, or of the Table 1 fit)."""
    from cbnirl.inference.baselines.arm_maxent import ToolReward

    data = json.loads(Path(path).read_text())
    return ToolReward.from_dict(data.get("reward", data) if isinstance(data, dict) else data)


def maxent_planner(inputs: PlannerInputs) -> Planner:
    """TO + a MaxEnt reward on the tool features (:mod:`cbnirl.inference.baselines.arm_maxent`):
    the reward file's, or one fitted on the run (then kept in the result: reusable as
    ``--reward RESULTS.json``)."""
    from cbnirl.inference.baselines.arm_maxent import fit_tool_maxent, plan_maxent

    if inputs.reward_file is not None:
        reward = load_reward(inputs.reward_file)
    else:
        t0 = time.perf_counter()
        reward = fit_tool_maxent(inputs.run)
        inputs.out["reward"] = reward.to_dict()
        inputs.out["seconds"]["maxent_fit"] = time.perf_counter() - t0
    return lambda world, q0, k, scene, kin: (plan_maxent(world, q0, reward, None, scene, kin), {})
