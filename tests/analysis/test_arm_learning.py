"""The clamp-passing task end to end (slow): CBN-IRL on the straight-pipe expert demonstration
finds about two subgoals with the co-axial constraint (centre alignment, relative orientation)
active on a partition of the slide, and its replay passes along all four built-in pipes."""

from __future__ import annotations

import pytest

from cbnirl.analysis.diagnostics import diagnose
from cbnirl.analysis.jobs.arm_fit import ARM_BETAS
from cbnirl.analysis.jobs.arm_predict import pipe_predict_config, predict_pipe_run
from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.store.run import mode_dict, run_tree
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.inference.tool_problem import arm_problem_config
from cbnirl.sim.pipe.tube import BUILTIN_PIPES
from cbnirl.sim.pipe.world import load_pipe_world

COAXIAL = {"centre_alignment", "relative_orientation"}


def _fit(method: str, scale: float):
    cfg = FitConfig(
        method=method,
        eta=0.001,
        warmup=max(100, int(500 * scale)),
        samples=int(3000 * scale),
        tempering=ARM_BETAS,  # as `cbnirl arm fit` does
    )
    return fit_world(load_pipe_world("straight"), None, arm_problem_config(), cfg, progress=False)


@pytest.mark.slow
def test_cbnirl_learns_the_coaxial_constraint_and_passes_every_pipe(slow_scale: float) -> None:
    run = _fit("cbnirl-subsets", slow_scale)
    mode = mode_dict(run)
    assert 2 <= mode["n_subgoals"] <= 3, mode["count_distribution"]
    # With tempering the chains agree on the number of subgoals.
    diag = diagnose(run_tree(run))["quantities"]["n_subgoals"]
    assert diag["rhat"] is None or diag["rhat"] < 1.1, diag  # None: constant draws
    constrained = [set(p["constraint"]["features"]) for p in mode["partitions"] if p["constraint"]]
    assert any(c & COAXIAL for c in constrained), constrained
    for name in BUILTIN_PIPES:
        _, _, metrics = predict_pipe_run(run, load_pipe_world(name), pipe_predict_config(run, 1))
        assert metrics["success"], (name, metrics)
        assert metrics["collisions"] == 0 and metrics["constraint_violations"] == 0


@pytest.mark.slow
def test_bnirl_has_no_constraints(slow_scale: float) -> None:
    mode = mode_dict(_fit("bnirl", slow_scale))
    assert all(p["constraint"] is None for p in mode["partitions"])
