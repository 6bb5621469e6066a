"""MaxEnt IRL passes against the independent ``irl_maxent`` package, closed forms and finite
differences.

Conventions of ``irl_maxent`` 0.1.0 that the adapters below bridge:

* its transition tensor is ``p[s, s', a]``; ours is ``p[s, a, s']`` (``layout="ssa"`` converts);
* its backward pass is the paper's literal Algorithm 1 (terminal starts at ``Z = 1`` and is then
  updated like any state, ``2 S`` backups): our ``absorbing=False``. Our default ends paths on the
  terminal; a terminal whose actions each stay with probability ``1 / A`` and whose reward is 0
  gives the same policy in ``irl_maxent`` (each stay multiplies ``Z`` by one);
* its forward pass iterates ``d = p0 + M d`` until no state gains ``eps``, terminal rows zeroed:
  our ``tol`` rule, the horizon set out of reach.

Comparisons run in float64 (``jax.enable_x64``); production runs in float32, checked separately.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from irl_maxent import gridworld as their_world
from irl_maxent import maxent as their
from irl_maxent import optimizer as their_opt
from irl_maxent.trajectory import Trajectory

from cbnirl.models import maxent as mx
from cbnirl.models.errors import ModelInputError

SIZE = 5
NUM_STATES = SIZE * SIZE
GOAL = NUM_STATES - 1
NEVER = 10**7  # a horizon the tolerance rule always hits first


@pytest.fixture(autouse=True)
def x64():
    with jax.enable_x64(True):
        yield


def worlds():
    return [their_world.GridWorld(SIZE), their_world.IcyGridWorld(SIZE, p_slip=0.2)]


def grid_neighbors(world) -> np.ndarray:
    """The deterministic gridworld as a neighbour table (bumping into an edge stays put)."""
    return np.array(
        [[world.state_index_transition(s, a) for a in range(world.n_actions)] for s in range(25)],
        dtype=np.int32,
    )


def their_absorbing(p_transition: np.ndarray, goal: int) -> np.ndarray:
    """irl_maxent's tensor with the goal made absorbing: every action stays with prob 1 / A."""
    p = p_transition.copy()
    p[goal] = 0.0
    p[goal, goal, :] = 1.0 / p.shape[2]
    return p


def start_distribution(start: int = 0) -> np.ndarray:
    p0 = np.zeros(NUM_STATES)
    p0[start] = 1.0
    return p0


def demo_path() -> np.ndarray:
    """Along the bottom row, then up the right edge to the goal (a path of grid moves)."""
    bottom = np.arange(SIZE)
    right = (SIZE - 1) + SIZE * np.arange(1, SIZE)
    return np.concatenate([bottom, right]).astype(np.int32)


def as_trajectory(world, visited: np.ndarray) -> Trajectory:
    """irl_maxent's Trajectory of (s, a, s') triples of a deterministic grid path."""
    nb = grid_neighbors(world)
    steps = []
    for s, t in zip(visited[:-1], visited[1:], strict=True):
        steps.append((int(s), int(np.flatnonzero(nb[s] == t)[0]), int(t)))
    return Trajectory(steps)


def reference_log_z(p_sas: np.ndarray, reward: np.ndarray, goal: int, horizon: int):
    """Absorbing Algorithm 1 in plain NumPy log space (independent of the JAX phases)."""
    log_z = np.full(len(reward), -np.inf)
    log_z[goal] = reward[goal]
    log_za = None
    with np.errstate(divide="ignore"):
        log_p = np.log(p_sas)
    for _ in range(horizon):
        terms = log_p + log_z[None, None, :]
        top = terms.max(axis=2, keepdims=True)
        safe = np.where(np.isfinite(top), top, 0.0)
        with np.errstate(divide="ignore"):
            log_za = (
                reward[:, None]
                + (safe + np.log(np.exp(terms - safe).sum(axis=2, keepdims=True)))[..., 0]
            )
        new = np.logaddexp.reduce(log_za, axis=1)
        new[goal] = reward[goal]
        log_z = new
    return log_z, log_za


def test_backward_matches_irl_maxent_literal_algorithm():
    rng = np.random.default_rng(0)
    for world in worlds():
        for _ in range(3):
            reward = rng.uniform(-1.0, 1.0, NUM_STATES)
            theirs = their.local_action_probabilities(world.p_transition, [GOAL], reward)
            transitions = mx.dense_transitions(world.p_transition, layout="ssa")
            terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
            ours = mx.backward_pass(transitions, reward, terminal, 2 * NUM_STATES, 0.0, False)
            assert ours.policy.dtype == jnp.float64
            assert int(ours.iterations) == 2 * NUM_STATES
            np.testing.assert_allclose(ours.policy, theirs, rtol=1e-11, atol=1e-13)


def test_graph_form_matches_dense_form_and_irl_maxent():
    world = their_world.GridWorld(SIZE)
    rng = np.random.default_rng(1)
    graph = mx.graph_transitions(grid_neighbors(world), self_loops=True)
    dense = mx.dense_transitions(world.p_transition, layout="ssa")
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    for absorbing in (False, True):
        reward = rng.uniform(-1.0, 1.0, NUM_STATES)
        a = mx.backward_pass(graph, reward, terminal, 2 * NUM_STATES, 0.0, absorbing)
        b = mx.backward_pass(dense, reward, terminal, 2 * NUM_STATES, 0.0, absorbing)
        np.testing.assert_allclose(a.policy, b.policy, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(a.log_z, b.log_z, rtol=1e-12)
    theirs = their.local_action_probabilities(world.p_transition, [GOAL], reward)
    ours = mx.backward_pass(graph, reward, terminal, 2 * NUM_STATES, 0.0, False)
    np.testing.assert_allclose(ours.policy, theirs, rtol=1e-11, atol=1e-13)


def test_absorbing_backward_matches_irl_maxent_with_absorbing_goal():
    """Our default convention is theirs on a tensor whose goal stays put with weight one."""
    rng = np.random.default_rng(2)
    for world in worlds():
        reward = rng.uniform(-1.5, 0.5, NUM_STATES)
        their_reward = reward.copy()
        their_reward[GOAL] = 0.0
        p_abs = their_absorbing(world.p_transition, GOAL)
        theirs = their.local_action_probabilities(p_abs, [GOAL], their_reward)
        transitions = mx.dense_transitions(world.p_transition, layout="ssa")
        terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
        # The goal's reward scales every Z alike, so the policy does not depend on it.
        ours = mx.backward_pass(transitions, reward, terminal, 2 * NUM_STATES, 0.0, True)
        live = np.arange(NUM_STATES) != GOAL
        np.testing.assert_allclose(ours.policy[live], theirs[live], rtol=1e-11, atol=1e-13)


def test_absorbing_backward_matches_numpy_log_space_reference():
    """The linear-space phase (with rescaling) equals a plain log-space loop, even where Z
    grows by many orders of magnitude (positive rewards, long horizon)."""
    rng = np.random.default_rng(3)
    for world in worlds():
        p_sas = world.p_transition.transpose(0, 2, 1)
        transitions = mx.dense_transitions(p_sas)
        terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
        for low, high, horizon in ((-2.0, -0.5, 60), (0.0, 1.0, 400)):
            reward = rng.uniform(low, high, NUM_STATES)
            log_z, log_za = reference_log_z(p_sas, reward, GOAL, horizon)
            ours = mx.backward_pass(transitions, reward, terminal, horizon, 0.0, True)
            assert int(ours.iterations) == horizon
            np.testing.assert_allclose(ours.log_z, log_z, rtol=1e-11)
            live = np.arange(NUM_STATES) != GOAL
            np.testing.assert_allclose(ours.log_za[live], log_za[live], rtol=1e-11)
    # The (0, 1) case grows Z past e^800: dozens of rescalings of the linear phase.
    assert float(np.max(log_z)) > 10 * np.log(mx.RESCALE)


def test_converged_passes_equal_linear_system_solutions():
    """Where the path sum converges, Z and the SVF solve their linear systems exactly."""
    rng = np.random.default_rng(4)
    world = their_world.IcyGridWorld(SIZE, p_slip=0.3)
    p = world.p_transition.transpose(0, 2, 1)  # (S, A, S')
    reward = rng.uniform(-3.0, -1.5, NUM_STATES)
    live = np.arange(NUM_STATES) != GOAL
    # Z = e^r sum_a P Z off the goal, Z(g) = e^r(g)
    m = np.exp(reward)[:, None] * p.sum(axis=1)
    m[~live] = 0.0
    b = np.where(live, 0.0, np.exp(reward))
    z = np.linalg.solve(np.eye(NUM_STATES) - m, b)
    transitions = mx.dense_transitions(p)
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    back = mx.backward_pass(transitions, reward, terminal, NEVER, 1e-14, True)
    np.testing.assert_allclose(np.exp(back.log_z), z, rtol=1e-10)
    # svf = p0 + M^T svf with M(s, s') = sum_a pi(a|s) P(s, a, s') off the goal
    pi = np.asarray(back.policy)
    step = np.einsum("sa,sat->st", pi, p) * live[:, None]
    p0 = start_distribution()
    svf = np.linalg.solve(np.eye(NUM_STATES) - step.T, p0)
    fwd = mx.forward_pass(transitions, back.policy, p0, terminal, NEVER, 1e-15)
    np.testing.assert_allclose(fwd.svf, svf, rtol=1e-9)
    assert float(fwd.remaining) < 1e-12


@pytest.mark.parametrize("eps", [1e-5, 1e-12])
def test_forward_matches_irl_maxent(eps):
    rng = np.random.default_rng(5)
    for world in worlds():
        reward = rng.uniform(-1.0, 1.0, NUM_STATES)
        p0 = rng.dirichlet(np.ones(NUM_STATES))
        policy = their.local_action_probabilities(world.p_transition, [GOAL], reward)
        theirs = their.expected_svf_from_policy(world.p_transition, p0, [GOAL], policy, eps)
        transitions = mx.dense_transitions(world.p_transition, layout="ssa")
        terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
        ours = mx.forward_pass(transitions, policy, p0, terminal, NEVER, eps)
        # The sums run over ~10^4 - 10^5 steps; rounding, not the method, sets the tolerance.
        np.testing.assert_allclose(ours.svf, theirs, rtol=1e-10, atol=1e-9)


def test_expected_svf_and_gradient_match_irl_maxent():
    rng = np.random.default_rng(6)
    visited = demo_path()
    for world in worlds():
        features = rng.normal(size=(NUM_STATES, 4))
        theta = rng.normal(scale=0.1, size=4)
        reward = features @ theta
        trajectory = as_trajectory(their_world.GridWorld(SIZE), visited)
        p0 = their.initial_probabilities_from_trajectories(NUM_STATES, [trajectory])
        e_features = their.feature_expectation_from_trajectories(features, [trajectory])
        svf = their.compute_expected_svf(world.p_transition, p0, [GOAL], reward, eps=1e-12)
        their_grad = e_features - features.T @ svf

        transitions = mx.dense_transitions(world.p_transition, layout="ssa")
        terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
        mu = mx.empirical_svf(visited, NUM_STATES)
        # irl_maxent: 2 S backups, then a forward pass unbounded in time (our horizon out of reach).
        back = mx.backward_pass(transitions, reward, terminal, 2 * NUM_STATES, 0.0, False)
        fwd = mx.forward_pass(transitions, back.policy, p0, terminal, NEVER, 1e-12)
        np.testing.assert_allclose(fwd.svf, svf, rtol=1e-10, atol=1e-9)
        ours = mx.feature_gradient(jnp.asarray(features), jnp.asarray(mu), fwd.svf)
        np.testing.assert_allclose(ours, their_grad, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(mu @ features, e_features, rtol=1e-13)


def test_learning_loop_matches_irl_maxent_irl():
    """Their ``irl`` (plain gradient ascent to convergence) with our gradient in its place."""
    rng = np.random.default_rng(7)
    world = their_world.GridWorld(SIZE)
    features = rng.normal(size=(NUM_STATES, 3))
    visited = demo_path()
    trajectory = as_trajectory(world, visited)
    lr, eps, eps_svf = 0.1, 1e-3, 1e-7
    theirs = their.irl(
        world.p_transition,
        features,
        [GOAL],
        [trajectory],
        their_opt.Sga(lr),
        their_opt.Constant(0.0),
        eps=eps,
        eps_esvf=eps_svf,
    )
    transitions = mx.graph_transitions(grid_neighbors(world), self_loops=True)
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    mu = mx.empirical_svf(visited, NUM_STATES)
    p0 = start_distribution(int(visited[0]))
    theta, delta, steps = np.zeros(3), np.inf, 0
    while delta > eps:
        back = mx.backward_pass(transitions, features @ theta, terminal, 2 * NUM_STATES, 0.0, False)
        fwd = mx.forward_pass(transitions, back.policy, p0, terminal, NEVER, eps_svf)
        step = lr * np.asarray(mx.feature_gradient(jnp.asarray(features), jnp.asarray(mu), fwd.svf))
        theta, delta, steps = theta + step, np.max(np.abs(step)), steps + 1
    assert steps > 10
    np.testing.assert_allclose(features @ theta, theirs, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("form", ["graph", "dense"])
def test_gradient_is_finite_difference_of_log_likelihood(form):
    rng = np.random.default_rng(8)
    if form == "graph":
        # Real moves only: self-loop slots dropped, as on a roadmap.
        transitions = mx.graph_transitions(grid_neighbors(their_world.GridWorld(SIZE)))
    else:
        # Deterministic: with stochastic outcomes Algorithm 1's forward pass does not tilt them
        # by Z(s'), so its gradient is Ziebart et al.'s approximation, not d log Z / d r.
        world = their_world.GridWorld(SIZE)
        transitions = mx.dense_transitions(world.p_transition, layout="ssa")
    visited = demo_path()
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    reward = rng.uniform(-2.5, -1.0, NUM_STATES)
    out = mx.reward_gradient(
        transitions,
        reward,
        mx.empirical_svf(visited, NUM_STATES),
        start_distribution(),
        terminal,
        NEVER,
        1e-14,
    )
    loglik = mx.log_likelihood(transitions, reward, visited, terminal, NEVER, 1e-14)
    np.testing.assert_allclose(-out.loss, loglik, rtol=1e-12)
    h = 1e-6
    for s in rng.choice(NUM_STATES, 8, replace=False).tolist() + [0, GOAL]:
        up, down = reward.copy(), reward.copy()
        up[s] += h
        down[s] -= h
        fd = (
            mx.log_likelihood(transitions, up, visited, terminal, NEVER, 1e-14)
            - mx.log_likelihood(transitions, down, visited, terminal, NEVER, 1e-14)
        ) / (2 * h)
        np.testing.assert_allclose(out.grad[s], fd, rtol=1e-6, atol=1e-8)


def test_feature_gradient_is_finite_difference_of_log_likelihood():
    rng = np.random.default_rng(9)
    transitions = mx.graph_transitions(grid_neighbors(their_world.GridWorld(SIZE)))
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    visited = demo_path()
    mu = mx.empirical_svf(visited, NUM_STATES)
    # Random features and a constant one whose weight keeps the path sum convergent.
    features = np.hstack([rng.normal(scale=0.3, size=(NUM_STATES, 3)), np.ones((NUM_STATES, 1))])
    w = np.array([0.2, -0.1, 0.3, -2.0])

    def loglik(weights):
        return mx.log_likelihood(transitions, features @ weights, visited, terminal, NEVER, 1e-14)

    out = mx.reward_gradient(
        transitions, features @ w, mu, start_distribution(), terminal, NEVER, 1e-14
    )
    grad = mx.feature_gradient(jnp.asarray(features), jnp.asarray(mu), out.svf)
    h = 1e-6
    for k in range(len(w)):
        e = np.zeros(len(w))
        e[k] = h
        fd = (loglik(w + e) - loglik(w - e)) / (2 * h)
        np.testing.assert_allclose(grad[k], fd, rtol=1e-6, atol=1e-8)


def test_float32_close_to_float64():
    rng = np.random.default_rng(9)
    transitions = mx.graph_transitions(grid_neighbors(their_world.GridWorld(SIZE)))
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    reward = rng.uniform(-2.5, -1.0, NUM_STATES)
    mu = mx.empirical_svf(demo_path(), NUM_STATES)
    args = (mu, start_distribution(), terminal, 1000, 1e-6)
    f64 = mx.reward_gradient(transitions, reward, *args)
    f32 = mx.reward_gradient(transitions, jnp.asarray(reward, jnp.float32), *args)
    assert f32.grad.dtype == jnp.float32
    np.testing.assert_allclose(f32.grad, f64.grad, atol=1e-4)
    np.testing.assert_allclose(f32.loss, f64.loss, rtol=1e-5)


def test_tolerance_stops_early_and_horizon_caps():
    transitions = mx.graph_transitions(grid_neighbors(their_world.GridWorld(SIZE)))
    terminal = jnp.asarray(mx.terminal_mask(GOAL, NUM_STATES))
    reward = np.full(NUM_STATES, -2.0)
    converged = mx.backward_pass(transitions, reward, terminal, NEVER, 1e-10)
    assert 8 < int(converged.iterations) < 1000
    short = mx.backward_pass(transitions, reward, terminal, 3, 0.0)
    assert int(short.iterations) == 3
    # Three backups reach only the states within three moves of the goal.
    reach = np.isfinite(np.asarray(short.log_z))
    rows, cols = np.divmod(np.arange(NUM_STATES), SIZE)
    np.testing.assert_array_equal(reach, (SIZE - 1 - rows) + (SIZE - 1 - cols) <= 3)
    assert np.all(np.asarray(short.policy)[~reach] == 0.0)
    fwd = mx.forward_pass(transitions, converged.policy, start_distribution(), terminal, 5)
    assert int(fwd.steps) == 5
    # After 5 steps from the far corner (8 moves away) nothing has arrived yet.
    assert float(fwd.remaining) == pytest.approx(1.0)
    np.testing.assert_allclose(float(np.sum(fwd.svf)), 5.0)


def test_self_loop_slots_are_not_actions():
    nb = np.array([[1, 0, 0], [2, 0, 1], [2, 2, 2]], dtype=np.int32)
    t = mx.graph_transitions(nb)
    np.testing.assert_array_equal(
        t.valid, [[True, False, False], [True, True, False]] + [[False] * 3]
    )
    back = mx.backward_pass(t, np.zeros(3), jnp.asarray(mx.terminal_mask(2, 3)), 50, 0.0)
    # From 1: to the goal (one path) or back to 0 and on; staying is no choice.
    assert float(back.policy[0, 1]) == 0.0 and float(back.policy[1, 2]) == 0.0
    np.testing.assert_allclose(np.asarray(back.policy).sum(axis=1)[:2], 1.0)


def test_input_errors():
    with pytest.raises(ModelInputError, match="layout"):
        mx.dense_transitions(np.ones((2, 2, 2)) / 2, layout="xyz")
    with pytest.raises(ModelInputError, match="probability"):
        mx.dense_transitions(np.ones((2, 2, 2)))
    with pytest.raises(ModelInputError, match="at least one"):
        mx.terminal_mask(np.array([], dtype=int), 4)
    with pytest.raises(ModelInputError, match="terminal"):
        mx.terminal_mask(7, 4)
    with pytest.raises(ModelInputError, match="visited"):
        mx.empirical_svf(np.array([0, 9]), 4)
