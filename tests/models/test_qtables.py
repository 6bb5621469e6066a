"""Q-table precomputation over (constraint, subgoal) pairs, and Problem validation."""

import numpy as np
import pytest

from cbnirl.models.errors import ModelInputError
from cbnirl.models.problem import Problem, validate_problem
from cbnirl.models.qtables import full_q, precompute_qtables
from cbnirl.models.value_iteration import q_values, value_iteration


def random_problem(seed: int = 0, p_success: float = 1.0, num_candidates: int = 2) -> Problem:
    """Small ring-plus-random roadmap with a demonstration walking along the ring."""
    rng = np.random.default_rng(seed)
    num_states, num_actions, num_obs = 36, 4, 12
    ring = (np.arange(num_states) + 1) % num_states
    extra = rng.integers(0, num_states, size=(num_states, num_actions - 2))
    neighbors = np.column_stack([ring, extra, np.arange(num_states)]).astype(np.int32)
    features = rng.random((num_states, 3))
    obs_states = np.arange(num_obs, dtype=np.int32) // 2 * 2  # revisits: 0, 0, 2, 2, ...
    cand = np.arange(num_candidates, dtype=np.int32)
    grid = features[[0, 6, 10]][:, cand] if num_candidates else np.zeros((0, 0))
    return Problem(
        states=rng.random((num_states, 2)),
        neighbors=neighbors,
        features=features,
        feature_names=("a", "b", "c"),
        start=0,
        goal=int(obs_states[-1]),
        obs_states=obs_states,
        obs_actions=np.zeros(num_obs, dtype=np.int32),
        subgoals=np.unique(obs_states).astype(np.int32),
        candidate_features=cand,
        feature_grid=grid,
        zeta=np.full(num_candidates, 0.35),
        gamma=0.9,
        p_success=p_success,
    )


def test_shapes_dtypes_and_auto_solver() -> None:
    problem = random_problem()
    tables = precompute_qtables(problem, progress=False)
    num_states, num_actions = problem.neighbors.shape
    shape = (4, problem.subgoals.size)
    assert tables.solver == "bfs"
    assert tables.q_obs.shape == (*shape, problem.obs_states.size, num_actions)
    assert tables.values.shape == (*shape, num_states)
    assert tables.q_obs.dtype == np.float32 and tables.values.dtype == np.float32
    assert tables.masks.shape == (4, num_states) and tables.masks[0].all()
    assert not tables.masks[1:].all()
    np.testing.assert_array_equal(tables.subgoals, problem.subgoals)
    assert tables.iterations.shape == (4,) and tables.iterations.dtype == np.int32
    assert tables.seconds > 0
    assert precompute_qtables(random_problem(p_success=0.8), progress=False).solver == "vi"


def test_bfs_and_vi_agree_when_deterministic() -> None:
    problem = random_problem(seed=1)
    bfs = precompute_qtables(problem, solver="bfs", progress=False)
    vi = precompute_qtables(problem, solver="vi", tol=1e-7, progress=False)
    assert vi.solver == "vi"
    np.testing.assert_allclose(bfs.values, vi.values, atol=1e-5)
    np.testing.assert_allclose(bfs.q_obs, vi.q_obs, atol=1e-5)


def test_tables_match_direct_solution() -> None:
    problem = random_problem(seed=2, p_success=0.7)
    tables = precompute_qtables(problem, progress=False)
    for c in range(tables.masks.shape[0]):
        values, _ = value_iteration(
            problem.neighbors, tables.masks[c], problem.subgoals, 0.9, 0.7, tol=1e-6
        )
        np.testing.assert_allclose(tables.values[c], values, atol=1e-6)
        q = q_values(problem.neighbors, tables.masks[c], problem.subgoals, values, 0.9, 0.7)
        np.testing.assert_allclose(tables.q_obs[c], q[:, problem.obs_states], atol=1e-6)


def test_full_q_agrees_with_q_obs() -> None:
    problem = random_problem(seed=3, p_success=0.9)
    tables = precompute_qtables(problem, progress=False)
    for c, g in ((0, 0), (2, 3)):
        q = full_q(problem, tables, c, g)
        assert q.shape == problem.neighbors.shape
        np.testing.assert_allclose(q[problem.obs_states], tables.q_obs[c, g], atol=1e-6)
        # V is the greedy value of Q away from the subgoal.
        off = np.arange(q.shape[0]) != tables.subgoals[g]
        np.testing.assert_allclose(q.max(axis=1)[off], tables.values[c, g][off], atol=1e-5)
    with pytest.raises(ModelInputError, match="c must"):
        full_q(problem, tables, 4, 0)
    with pytest.raises(ModelInputError, match="g must"):
        full_q(problem, tables, 0, problem.subgoals.size)


def test_no_candidate_features_gives_one_constraint() -> None:
    tables = precompute_qtables(random_problem(num_candidates=0), progress=False)
    assert tables.masks.shape[0] == 1 and tables.q_obs.shape[0] == 1
    assert tables.iterations.shape == (1,)


def test_solver_arguments() -> None:
    with pytest.raises(ModelInputError, match="solver"):
        precompute_qtables(random_problem(), solver="dijkstra", progress=False)
    with pytest.raises(ModelInputError, match="p_success"):
        precompute_qtables(random_problem(p_success=0.9), solver="bfs", progress=False)


def test_valid_problem_passes() -> None:
    validate_problem(random_problem())
    validate_problem(random_problem(num_candidates=0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("states", np.full((36, 2), np.nan)),
        ("neighbors", np.full((36, 4), 36)),
        ("neighbors", np.zeros((35, 4), dtype=np.int32)),
        ("features", np.zeros((36, 3), dtype=complex)),
        ("feature_names", ("a",)),
        ("start", 36),
        ("goal", 1.5),
        ("obs_states", np.zeros(0, dtype=np.int32)),
        ("obs_actions", np.full(12, 4)),
        ("obs_actions", np.zeros(11, dtype=np.int32)),
        ("subgoals", np.array([0, 0], dtype=np.int32)),
        ("candidate_features", np.array([0, 3])),
        ("feature_grid", np.zeros((3, 1))),
        ("zeta", np.array([0.3, 0.0])),
        ("gamma", 1.0),
        ("p_success", 0.0),
        ("p_success", 1.01),
    ],
)
def test_invalid_problem_names_the_field(field: str, value: object) -> None:
    problem = random_problem()._replace(**{field: value})
    with pytest.raises(ModelInputError, match=field):
        validate_problem(problem)
    with pytest.raises(ModelInputError, match=field):
        precompute_qtables(problem, progress=False)
