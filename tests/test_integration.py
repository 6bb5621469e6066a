"""The default semicircle problem end to end (slow: run with --run-slow, scaled in CI)."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.models.qtables import precompute_qtables
from cbnirl.sim.plane.builtins import semicircle
from cbnirl.sim.plane.roadmap import RoadmapConfig


@pytest.mark.slow
def test_default_problem_bfs_equals_value_iteration(slow_scale: float) -> None:
    n_states = max(800, int(5000 * slow_scale))
    prep = prepare(
        semicircle(),
        config=ProblemConfig(roadmap=RoadmapConfig(n_states=n_states, seed=11)),
        progress=False,
    )
    assert len(prep.problem.states) >= n_states
    assert all(prep.bands["bands_linked"])
    bfs = precompute_qtables(prep.problem, solver="bfs", progress=False)
    vi = precompute_qtables(prep.problem, solver="vi", tol=1e-7, progress=False)
    np.testing.assert_allclose(vi.values, bfs.values, atol=5e-6)
    np.testing.assert_allclose(vi.q_obs, bfs.q_obs, atol=5e-6)
    # The demonstrated action is (one of) the best under the band of its own constraint.
    c = 1 + len(prep.problem.feature_grid) // 2
    last = len(prep.problem.subgoals) - 1
    q = bfs.q_obs[c, last]
    obs_q = q[np.arange(len(q)), prep.problem.obs_actions]
    assert np.mean(obs_q >= q.max(axis=1) - 1e-6) > 0.5
