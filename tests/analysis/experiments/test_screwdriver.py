"""The screwdriver-insertion experiment: its success metric on hand-made paths, the shared-roadmap
replay against predict_pipe, and (slow) what CBN-IRL and BN-IRL learn from the expert."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbnirl.analysis.experiments.screwdriver import (
    COAXIAL_ANGLE,
    LEG_RULE,
    fit_peg,
    peg_metrics,
    replay_on_roadmap,
    summarise,
)
from cbnirl.analysis.jobs.arm_fit import ARM_BETAS
from cbnirl.analysis.store.run import mode_dict
from cbnirl.inference.replay.predict import PredictConfig, Prediction, count_collisions
from cbnirl.inference.replay.task import LearnedPartition, LearnedTask, task_from_mode
from cbnirl.inference.replay.tool import predict_pipe
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.sim.peg.board import builtin_pegboard
from cbnirl.sim.peg.demo import expert_peg_demo
from cbnirl.sim.peg.world import INSERT_DEPTH, TOOL_FEATURES, peg_roadmap_config, peg_world
from cbnirl.sim.tool.roadmap import ToolRoadmap
from cbnirl.sim.tool.space import embed

COAXIAL = {"centre_alignment", "relative_orientation"}


@pytest.fixture(scope="module")
def world():
    return peg_world(builtin_pegboard("test"))


def _prediction(world, states: np.ndarray) -> Prediction:
    """A prediction that visits ``states`` in order (a roadmap of just those states)."""
    n = len(states)
    roadmap = ToolRoadmap(states, np.arange(n, dtype=np.int32)[:, None], world.features(states),
                          TOOL_FEATURES, 0, n - 1, world.in_collision(states))  # fmt: skip
    hits = count_collisions(world, states)
    return Prediction(roadmap, np.arange(n), (), True, hits, {})


def _empty_task() -> LearnedTask:
    return LearnedTask(TOOL_FEATURES, (), 0.95, 1.0)


def test_the_expert_succeeds_and_a_tilted_or_short_insertion_does_not(world) -> None:
    demo = expert_peg_demo(world)
    good = peg_metrics(world, _empty_task(), _prediction(world, demo))
    assert good["success"] and good["inserted"] and good["coaxial"] and good["collisions"] == 0
    assert good["final_depth"] == pytest.approx(INSERT_DEPTH)
    # Down to the same depth, the tip on the axis but the tool tilted 0.3 rad: the walls allow
    # it (4.5 mm of the 6 mm either side), co-axiality does not.
    t, side = world.tangents[0], world.board.x_axis
    tilted = embed(world.pipe.centerline[-1], math.cos(0.3) * t + math.sin(0.3) * side)
    opening = int(np.flatnonzero(np.isclose(demo, world.opening).all(axis=1))[0])
    path = np.vstack([demo[: opening + 1], tilted])
    bad = peg_metrics(world, _empty_task(), _prediction(world, path))
    assert bad["inserted"] and bad["collisions"] == 0 and not bad["coaxial"]
    assert bad["max_relative_orientation_in_hole"] > COAXIAL_ANGLE and not bad["success"]
    # Stopping at the mouth of the hole is not an insertion.
    mouth = demo[: int(np.argmin(np.abs(world.tip_depth(demo[:, :3])))) + 1]
    short = peg_metrics(world, _empty_task(), _prediction(world, mouth))
    assert not short["inserted"] and not short["success"]
    rows = [{"method": "m", "pose": i, **m} for i, m in enumerate((good, bad, short))]
    assert summarise(rows)["m"]["successes"] == 1


def _coaxial_task(world) -> LearnedTask:
    """By hand: reach the opening freely, then the bottom in the co-axial band."""
    opening, goal = world.features(np.vstack([world.opening, world.goal]))
    free = LearnedPartition(opening, np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    band = LearnedPartition(goal, np.array([2, 3, 4]), np.zeros(3), np.array([0.006, 0.05, 0.005]))
    return LearnedTask(TOOL_FEATURES, (free, band), 0.95, 1.0)


def test_the_shared_roadmap_replays_as_predict_pipe_does(world) -> None:
    task = _coaxial_task(world)
    cfg = PredictConfig(seed=4, roadmap=peg_roadmap_config(n_states=1500))
    pred, metrics = replay_on_roadmap({"hand": task}, world, cfg)["hand"]
    alone = predict_pipe(task, world, cfg)
    assert np.array_equal(pred.visited, alone.visited)
    assert np.array_equal(pred.roadmap.states, alone.roadmap.states)
    assert metrics["success"], metrics


@pytest.mark.slow
def test_cbnirl_learns_the_coaxial_insertion_and_bnirl_no_constraint(slow_scale: float) -> None:
    def fit(method: str):
        cfg = FitConfig(method=method, eta=0.001, warmup=max(100, int(500 * slow_scale)),
                        samples=int(3000 * slow_scale), tempering=ARM_BETAS)  # fmt: skip
        return fit_peg("train", cfg)

    run = fit("cbnirl-subsets")
    mode = mode_dict(run)
    assert mode["n_subgoals"] == 2, mode["count_distribution"]
    first, last = mode["partitions"][0], mode["partitions"][-1]
    # The subgoals in the order the demonstration reaches them: above the hole, then the bottom.
    order = sorted(mode["partitions"], key=lambda p: p["subgoal_features"]["progress"])
    assert order[0]["subgoal_features"]["progress"] < 0.2
    assert order[-1]["subgoal_features"]["progress"] == pytest.approx(1.0)
    constrained = [set(p["constraint"]["features"]) for p in (first, last) if p["constraint"]]
    assert any(COAXIAL <= c for c in constrained), constrained
    task = task_from_mode(run.problem, run.layout, run.result.mode, LEG_RULE)
    assert any(set(p.columns.tolist()) >= {2, 3} for p in task.partitions)  # a co-axial leg
    bn = mode_dict(fit("bnirl"))
    assert all(p["constraint"] is None for p in bn["partitions"])
