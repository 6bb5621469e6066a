"""The 3D figures of pipe runs: they build, save as PNG and have the panels they promise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.report.arm_plots import (
    _runs,
    circle,
    pipe_prediction_figure,
    pipe_world_figure,
)
from cbnirl.analysis.report.figures import world_figure
from cbnirl.analysis.store.run import Run
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.inference.tool_problem import arm_problem_config
from cbnirl.sim.pipe.demo import expert_tool_demo
from cbnirl.sim.pipe.world import load_pipe_world
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig


@pytest.fixture(scope="module")
def run() -> Run:
    # A tiny fit: the figures only need a mode, not a converged posterior.
    problem = arm_problem_config(roadmap=ToolRoadmapConfig(n_states=800, seed=0))
    fit = FitConfig(method="cbnirl", eta=0.001, chains=1, warmup=20, samples=40)
    return fit_world(load_pipe_world("straight"), None, problem, fit, progress=False)


def _png(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=60)
    assert path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return path


def test_world_figure(run: Run, tmp_path: Path) -> None:
    fig = pipe_world_figure(run)
    assert len(fig.axes) == 2
    assert fig.axes[0].name == "3d" and fig.axes[1].name == "rectilinear"
    # One line per tool feature on the right panel.
    labels = [line.get_label() for line in fig.axes[1].get_lines() if line.get_label()[0] != "_"]
    assert [label.split(" ")[0] for label in labels] == list(run.problem.feature_names)
    _png(fig, tmp_path / "world.png")


def test_report_world_figure_dispatches_on_kind(run: Run) -> None:
    fig = world_figure(run)
    assert [ax.name for ax in fig.axes] == ["3d", "rectilinear"]


def test_prediction_figure(run: Run, tmp_path: Path) -> None:
    p = run.problem
    subgoals = p.states[p.subgoals[[g for g, _ in run.result.mode.partitions]]]
    path = p.states[run.visited]
    ref = expert_tool_demo(run.world)
    fig = pipe_prediction_figure(run.world, path, subgoals, "prediction", reference=ref)
    assert len(fig.axes) == 1 and fig.axes[0].name == "3d"
    _png(fig, tmp_path / "prediction.png")
    # No subgoals and no reference, positions only: still a figure.
    bare = pipe_prediction_figure(run.world, path[:, :3], np.zeros((0, 6)), "bare")
    assert len(bare.axes) == 1
    _png(bare, tmp_path / "bare.png")


def test_helpers() -> None:
    ring = circle(np.zeros(3), np.array([0.0, 0.0, 2.0]), 0.5, n=16)
    assert ring.shape == (17, 3)
    np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 0.5)
    np.testing.assert_allclose(ring[:, 2], 0.0, atol=1e-12)
    assert _runs(np.array([0, 0, 1, 1, 1, 0])) == [(0, 0, 2), (1, 2, 5), (0, 5, 6)]
    assert _runs(np.array([], dtype=int)) == []
