"""Baselines of the paper's Sec. 5: MaxEnt IRL (Ziebart et al. 2008) and Deep MaxEnt IRL
(Wulfmeier et al. 2015), learned from one demonstration on a roadmap, and the trajectory each
produces from its learned reward.

Both maximise the MaxEnt log-likelihood of the demonstration's state path (:mod:`cbnirl.models.
maxent`: paths from the start that end on reaching the goal, undiscounted) with Adam (optax):

* MaxEnt: a linear reward ``r = phi @ w`` over the (standardised) state features plus a constant
  (bias) feature, the per-step cost without which a path length cannot be matched;
  ``dL/dw = -phi.T @ (mu_D - E[mu])``.
* Deep MaxEnt: an MLP ``r = f_theta(phi)``; the state-reward gradient ``mu_D - E[mu]`` is
  back-propagated through the network (``jax.vjp``), with L2 weight decay on its weights.

:func:`greedy_rollout` is the trajectory a baseline produces: the optimal policy of the learned
reward with the goal absorbing (hard value iteration), followed from the start along roadmap edges.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from cbnirl.models.errors import ModelInputError, check_float_array, check_int_array
from cbnirl.models.maxent import (
    Transitions,
    empirical_svf,
    graph_transitions,
    reward_gradient,
    terminal_mask,
)
from cbnirl.models.mdp import check_neighbors


@dataclass(frozen=True)
class MaxEntConfig:
    """Settings of :func:`fit_maxent`.

    Attributes
    ----------
    learning_rate : Adam step size.
    iterations : gradient steps (no early stop, so the cost is predictable).
    horizon : cap on backups and forward steps; ``None``: ``horizon_factor`` x the demonstration's
        length (paths much longer than the demonstration carry little mass once fitted).
    horizon_factor : see ``horizon``.
    tol : early-stop tolerance of the backward (``log Z``) and forward (SVF) passes.
    standardize : scale each feature to zero mean, unit std over the roadmap's states.
    bias : append a constant feature (the per-step reward).
    init_bias : initial bias weight; ``None``: ``-log(max out-degree) - 1``, where the path sum
        of a uniform reward converges (at 0 it diverges and the first steps only shrink it).
    init_std : std of Gaussian noise on the initial feature weights (0: start at zero).
    seed : seed of that noise.
    """

    learning_rate: float = 0.1
    iterations: int = 400
    horizon: int | None = None
    horizon_factor: float = 6.0
    tol: float = 1e-5
    standardize: bool = True
    bias: bool = True
    init_bias: float | None = None
    init_std: float = 0.0
    seed: int = 0

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)


@dataclass(frozen=True)
class DeepMaxEntConfig:
    """Settings of :func:`fit_deep_maxent`.

    Attributes
    ----------
    hidden : widths of the hidden layers (tanh).
    learning_rate : Adam step size.
    weight_decay : L2 coefficient on the weight matrices (not the biases), added to the gradient.
    iterations : gradient steps.
    horizon, horizon_factor, tol, standardize, init_bias : as in :class:`MaxEntConfig`
        (``init_bias`` is the output layer's bias).
    seed : seed of the weight initialisation (Glorot uniform).
    """

    hidden: tuple[int, ...] = (32, 32)
    learning_rate: float = 0.01
    weight_decay: float = 1e-3
    iterations: int = 400
    horizon: int | None = None
    horizon_factor: float = 6.0
    tol: float = 1e-5
    standardize: bool = True
    init_bias: float | None = None
    seed: int = 0

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)


class History(NamedTuple):
    """Per-iteration record of a fit (before each step).

    Attributes
    ----------
    loss : (iterations,) negative log-likelihood of the demonstration.
    grad_norm : (iterations,) norm of the loss gradient w.r.t. the optimised parameters.
    cut_off : (iterations,) probability mass of paths still running at the horizon.
    """

    loss: np.ndarray
    grad_norm: np.ndarray
    cut_off: np.ndarray


class MaxEntResult(NamedTuple):
    """Result of :func:`fit_maxent`.

    Attributes
    ----------
    reward : (S,) learned state reward.
    weights : (K,) or (K + 1,) weights over the standardised features, the bias last.
    feature_mean, feature_scale : (K,) the standardisation used (zeros and ones when off).
    history : per-iteration loss, gradient norm and cut-off mass.
    horizon : horizon used.
    seconds : wall time of the fit, compilation included.
    """

    reward: np.ndarray
    weights: np.ndarray
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    history: History
    horizon: int
    seconds: float


class DeepMaxEntResult(NamedTuple):
    """Result of :func:`fit_deep_maxent`.

    Attributes
    ----------
    reward : (S,) learned state reward.
    params : list of ``(W, b)`` NumPy pairs, input layer first.
    feature_mean, feature_scale, history, horizon, seconds : as in :class:`MaxEntResult`.
    """

    reward: np.ndarray
    params: list[tuple[np.ndarray, np.ndarray]]
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    history: History
    horizon: int
    seconds: float


class Rollout(NamedTuple):
    """Result of :func:`greedy_rollout`.

    Attributes
    ----------
    states : (n,) int32 visited states, the start first; each move is a roadmap edge.
    reached_goal : the last state is the goal.
    stop : why it stopped: ``"goal"``, ``"revisit"`` (the next state was already visited, so the
        deterministic policy loops), ``"dead_end"`` (no action leads to the goal) or
        ``"max_steps"``.
    values : (S,) state values of the learned reward (``-inf`` where the goal is unreachable).
    vi_iterations : value-iteration sweeps used.
    """

    states: np.ndarray
    reached_goal: bool
    stop: str
    values: np.ndarray
    vi_iterations: int


class _Demo(NamedTuple):
    """Device arrays shared by both fits."""

    transitions: Transitions
    mu: jax.Array
    p0: jax.Array
    terminal: jax.Array
    horizon: int


def _check_demo(neighbors, start, goal, visited) -> tuple[np.ndarray, np.ndarray]:
    """The demonstration must be a path of roadmap edges from ``start`` to ``goal``, else its
    MaxEnt likelihood is zero."""
    nb = check_neighbors(neighbors)
    visited = check_int_array("visited", visited, 1, upper=nb.shape[0])
    if visited.size < 2:
        raise ModelInputError("visited must hold at least two states (one move)")
    if visited[0] != start or visited[-1] != goal:
        raise ModelInputError(
            f"visited must run from start {start} to goal {goal}, "
            f"got {visited[0]} ... {visited[-1]}"
        )
    src, dst = visited[:-1], visited[1:]
    edge = (nb[src] == dst[:, None]).any(axis=1) & (src != dst)
    if not edge.all():
        i = int(np.flatnonzero(~edge)[0])
        raise ModelInputError(f"visited[{i}] -> visited[{i + 1}] is not a roadmap edge")
    if np.any(visited[:-1] == goal):
        raise ModelInputError("visited reaches the goal before its end, where paths stop")
    return nb, visited


def _demo_arrays(neighbors, start, goal, visited, horizon, factor) -> _Demo:
    nb, visited = _check_demo(neighbors, start, goal, visited)
    num_states = nb.shape[0]
    if horizon is None:
        horizon = int(np.ceil(factor * len(visited)))
    if int(horizon) < len(visited):
        raise ModelInputError(f"horizon {horizon} is shorter than the demonstration")
    p0 = np.zeros(num_states, np.float32)
    p0[start] = 1.0
    return _Demo(
        graph_transitions(nb),
        jnp.asarray(empirical_svf(visited, num_states), jnp.float32),
        jnp.asarray(p0),
        jnp.asarray(terminal_mask(goal, num_states)),
        int(horizon),
    )


def standardize_features(features: np.ndarray, on: bool) -> tuple[np.ndarray, ...]:
    """Zero-mean, unit-std columns (constant columns keep scale 1).

    Parameters
    ----------
    features : numpy.ndarray
        (S, K) state features.
    on : bool
        ``False`` returns the features unchanged (mean 0, scale 1).

    Returns
    -------
    phi, mean, scale : numpy.ndarray
        The transformed (S, K) features and the (K,) mean and scale used.
    """
    features = check_float_array("features", features, 2)
    k = features.shape[1]
    if not on:
        return features, np.zeros(k), np.ones(k)
    mean = features.mean(axis=0)
    scale = features.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return (features - mean) / scale, mean, scale


def _default_bias(transitions: Transitions, init_bias: float | None) -> float:
    if init_bias is not None:
        return float(init_bias)
    out_degree = int(np.asarray(transitions.valid).sum(axis=1).max())
    return -float(np.log(max(out_degree, 1))) - 1.0


def _adam(learning_rate: float = 0.0) -> optax.GradientTransformation:
    # The step size lives in the optimiser state, so one jitted step serves every config.
    return optax.inject_hyperparams(optax.adam)(learning_rate=learning_rate)


def _norm(tree) -> jax.Array:
    return jnp.sqrt(sum(jnp.sum(x**2) for x in jax.tree_util.tree_leaves(tree)))


@jax.jit
def _linear_step(w, opt_state, phi, demo: _Demo, tol):
    reward = phi @ w
    g = reward_gradient(
        demo.transitions, reward, demo.mu, demo.p0, demo.terminal, demo.horizon, tol
    )
    grad_w = -(phi.T @ g.grad)
    updates, opt_state = _adam().update(grad_w, opt_state, w)
    return optax.apply_updates(w, updates), opt_state, g.loss, _norm(grad_w), g.forward.remaining


def _check_config(cfg: MaxEntConfig | DeepMaxEntConfig) -> None:
    """Raise :class:`ModelInputError` naming the first bad setting."""
    checks = {
        "learning_rate": cfg.learning_rate > 0,
        "iterations": int(cfg.iterations) >= 0,
        "horizon": cfg.horizon is None or int(cfg.horizon) >= 1,
        "horizon_factor": cfg.horizon_factor >= 1,
        "tol": cfg.tol >= 0,
    }
    if isinstance(cfg, DeepMaxEntConfig):
        checks["weight_decay"] = cfg.weight_decay >= 0
        checks["hidden"] = all(int(h) >= 1 for h in cfg.hidden)
    else:
        checks["init_std"] = cfg.init_std >= 0
    for name, ok in checks.items():
        if not ok:
            raise ModelInputError(f"{name}: bad value {getattr(cfg, name)!r}")


def _check_features(features: np.ndarray, num_states: int) -> None:
    if features.shape[0] != num_states:
        raise ModelInputError(
            f"features must have one row per state ({num_states}), got {features.shape}"
        )


def _setup(neighbors, features, start, goal, visited, cfg):
    """Checked inputs shared by both fits: demonstration arrays and standardised features."""
    _check_config(cfg)
    demo = _demo_arrays(neighbors, start, goal, visited, cfg.horizon, cfg.horizon_factor)
    phi, mean, scale = standardize_features(features, cfg.standardize)
    _check_features(phi, demo.mu.shape[0])
    return demo, phi, mean, scale


def fit_maxent(
    neighbors: np.ndarray,
    features: np.ndarray,
    start: int,
    goal: int,
    visited: np.ndarray,
    cfg: MaxEntConfig | None = None,
) -> MaxEntResult:
    """MaxEnt IRL with a linear state reward, from one demonstration on a roadmap.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table (padded slots point to the state itself and are no actions).
    features : numpy.ndarray
        (S, K) state features.
    start, goal : int
        Start state and goal (terminal) state.
    visited : numpy.ndarray
        (N + 1,) the demonstration's state path from ``start`` to ``goal`` along roadmap edges.
    cfg : MaxEntConfig, optional
        Settings (defaults: :class:`MaxEntConfig`).

    Returns
    -------
    MaxEntResult
        Learned reward and weights, the standardisation, history and wall time.
    """
    cfg = cfg or MaxEntConfig()
    t0 = time.perf_counter()
    demo, phi, mean, scale = _setup(neighbors, features, start, goal, visited, cfg)
    rng = np.random.default_rng(cfg.seed)
    w0 = cfg.init_std * rng.standard_normal(phi.shape[1])
    if cfg.bias:
        phi = np.hstack([phi, np.ones((phi.shape[0], 1))])
        w0 = np.append(w0, _default_bias(demo.transitions, cfg.init_bias))
    phi = jnp.asarray(phi, jnp.float32)
    w = jnp.asarray(w0, jnp.float32)
    opt_state = _adam(cfg.learning_rate).init(w)
    tol = jnp.float32(cfg.tol)
    loss, norm, cut = [], [], []
    for _ in range(cfg.iterations):
        w, opt_state, step_loss, step_norm, step_cut = _linear_step(w, opt_state, phi, demo, tol)
        loss.append(step_loss)
        norm.append(step_norm)
        cut.append(step_cut)
    reward = np.asarray(phi @ w, dtype=np.float64)
    history = History(*(np.asarray(jnp.stack(x)) if x else np.zeros(0) for x in (loss, norm, cut)))
    seconds = time.perf_counter() - t0
    return MaxEntResult(
        reward, np.asarray(w, np.float64), mean, scale, history, demo.horizon, seconds
    )


def init_mlp(
    key: jax.Array, sizes: tuple[int, ...], out_bias: float
) -> list[tuple[jax.Array, jax.Array]]:
    """Glorot-uniform MLP parameters for layer widths ``sizes`` (input first, output last).

    Parameters
    ----------
    key : jax.Array
        PRNG key.
    sizes : tuple of int
        Layer widths, e.g. ``(K, 32, 32, 1)``.
    out_bias : float
        Initial bias of the output layer.

    Returns
    -------
    list of (W, b)
        One float32 pair per layer.
    """
    params = []
    keys = jax.random.split(key, len(sizes) - 1)
    for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:], strict=True)):
        limit = np.sqrt(6.0 / (n_in + n_out))
        w = jax.random.uniform(k, (n_in, n_out), jnp.float32, -limit, limit)
        b = jnp.full((n_out,), out_bias if i == len(sizes) - 2 else 0.0, jnp.float32)
        params.append((w, b))
    return params


def mlp_reward(params: list[tuple[jax.Array, jax.Array]], phi: jax.Array) -> jax.Array:
    """(S,) reward of an MLP with tanh hidden layers and a linear output.

    Parameters
    ----------
    params : list of (W, b)
        From :func:`init_mlp`.
    phi : jax.Array
        (S, K) input features.

    Returns
    -------
    jax.Array
        (S,) rewards.
    """
    h = phi
    for w, b in params[:-1]:
        h = jnp.tanh(h @ w + b)
    w, b = params[-1]
    return (h @ w + b)[:, 0]


@jax.jit
def _deep_step(params, opt_state, phi, demo: _Demo, tol, weight_decay):
    reward, pullback = jax.vjp(lambda p: mlp_reward(p, phi), params)
    g = reward_gradient(
        demo.transitions, reward, demo.mu, demo.p0, demo.terminal, demo.horizon, tol
    )
    # Wulfmeier et al.: dL/dr = -(mu_D - E[mu]), back-propagated through the network.
    (grads,) = pullback(-g.grad)
    grads = [(gw + weight_decay * w, gb) for (gw, gb), (w, _) in zip(grads, params, strict=True)]
    updates, opt_state = _adam().update(grads, opt_state, params)
    return (
        optax.apply_updates(params, updates),
        opt_state,
        g.loss,
        _norm(grads),
        g.forward.remaining,
    )


def fit_deep_maxent(
    neighbors: np.ndarray,
    features: np.ndarray,
    start: int,
    goal: int,
    visited: np.ndarray,
    cfg: DeepMaxEntConfig | None = None,
) -> DeepMaxEntResult:
    """Deep MaxEnt IRL: an MLP state reward trained on the MaxEnt gradient.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    features : numpy.ndarray
        (S, K) state features (the network's input).
    start, goal : int
        Start and goal states.
    visited : numpy.ndarray
        (N + 1,) the demonstration's state path.
    cfg : DeepMaxEntConfig, optional
        Settings (defaults: :class:`DeepMaxEntConfig`).

    Returns
    -------
    DeepMaxEntResult
        Learned reward and network, the standardisation, history and wall time.
    """
    cfg = cfg or DeepMaxEntConfig()
    t0 = time.perf_counter()
    demo, phi, mean, scale = _setup(neighbors, features, start, goal, visited, cfg)
    sizes = (phi.shape[1], *map(int, cfg.hidden), 1)
    params = init_mlp(
        jax.random.key(cfg.seed), sizes, _default_bias(demo.transitions, cfg.init_bias)
    )
    phi = jnp.asarray(phi, jnp.float32)
    opt_state = _adam(cfg.learning_rate).init(params)
    tol, wd = jnp.float32(cfg.tol), jnp.float32(cfg.weight_decay)
    loss, norm, cut = [], [], []
    for _ in range(cfg.iterations):
        params, opt_state, step_loss, step_norm, step_cut = _deep_step(
            params, opt_state, phi, demo, tol, wd
        )
        loss.append(step_loss)
        norm.append(step_norm)
        cut.append(step_cut)
    reward = np.asarray(mlp_reward(params, phi), dtype=np.float64)
    history = History(*(np.asarray(jnp.stack(x)) if x else np.zeros(0) for x in (loss, norm, cut)))
    out = [(np.asarray(w), np.asarray(b)) for w, b in params]
    seconds = time.perf_counter() - t0
    return DeepMaxEntResult(reward, out, mean, scale, history, demo.horizon, seconds)


@jax.jit
def _hard_values(neighbors, valid, reward, goal, gamma, tol, max_iter):
    """Value iteration from ``-inf``: ``V(g) = r(g)``, ``V(s) = r(s) + gamma max_a V(s')``."""
    is_goal = jnp.arange(reward.shape[0]) == goal

    def backup(v):
        best = jnp.max(jnp.where(valid, v[neighbors], -jnp.inf), axis=1)
        return jnp.where(is_goal, reward, reward + gamma * best)

    def cond(carry):
        _, delta, it = carry
        return (delta >= tol) & (it < max_iter)

    def body(carry):
        v, _, it = carry
        new = backup(v)
        both = jnp.isfinite(new) & jnp.isfinite(v)
        change = jnp.where(both, jnp.abs(new - v), jnp.where(jnp.isfinite(new), jnp.inf, 0.0))
        return new, jnp.max(change), it + 1

    v0 = jnp.where(is_goal, reward, -jnp.inf)
    v, _, it = jax.lax.while_loop(cond, body, (v0, jnp.float32(jnp.inf), jnp.int32(0)))
    return v, it


def greedy_rollout(
    neighbors: np.ndarray,
    reward: np.ndarray,
    start: int,
    goal: int,
    max_steps: int | None = None,
    gamma: float = 1.0,
    tol: float = 1e-6,
    max_iter: int | None = None,
) -> Rollout:
    """Follow the optimal policy of a state reward from ``start`` until the goal.

    Values are those of paths that end at the (absorbing) goal, ``V(g) = r(g)`` and
    ``V(s) = r(s) + gamma max_a V(neighbors[s, a])`` over real edges (self-loop slots are no
    moves); with ``gamma == 1`` the rollout is the most probable path of the MaxEnt model, which
    is well defined while the reward has no positive cycle. Ties go to the first action.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table.
    reward : numpy.ndarray
        (S,) state reward.
    start, goal : int
        Start and goal states.
    max_steps : int, optional
        Most moves (default S).
    gamma : float
        Discount in (0, 1].
    tol : float
        Value iteration stops once no value changes by ``tol`` or more.
    max_iter : int, optional
        Cap on value-iteration sweeps (default 2 S).

    Returns
    -------
    Rollout
        The visited states, whether the goal was reached, why it stopped, and the values.
    """
    nb = check_neighbors(neighbors)
    num_states = nb.shape[0]
    reward = check_float_array("reward", reward, 1)
    if reward.shape[0] != num_states:
        raise ModelInputError(f"reward must have {num_states} entries, got {reward.shape[0]}")
    for name, s in (("start", start), ("goal", goal)):
        if not 0 <= int(s) < num_states:
            raise ModelInputError(f"{name} must be a state index in [0, {num_states}), got {s}")
    if not 0.0 < gamma <= 1.0:
        raise ModelInputError(f"gamma must lie in (0, 1], got {gamma!r}")
    max_steps = num_states if max_steps is None else int(max_steps)
    max_iter = 2 * num_states if max_iter is None else int(max_iter)
    valid = nb != np.arange(num_states)[:, None]
    v, sweeps = _hard_values(
        jnp.asarray(nb),
        jnp.asarray(valid),
        jnp.asarray(reward, jnp.float32),
        jnp.int32(goal),
        jnp.float32(gamma),
        jnp.float32(tol),
        jnp.int32(max_iter),
    )
    values = np.asarray(v, dtype=np.float64)
    path, seen, stop = [int(start)], {int(start)}, "max_steps"
    s = int(start)
    for _ in range(max_steps):
        if s == goal:
            break
        succ = np.where(valid[s], values[nb[s]], -np.inf)
        a = int(np.argmax(succ))
        if not np.isfinite(succ[a]):
            stop = "dead_end"
            break
        s = int(nb[s, a])
        if s in seen:
            stop = "revisit"
            break
        path.append(s)
        seen.add(s)
    if path[-1] == goal:
        stop = "goal"
    return Rollout(np.asarray(path, np.int32), path[-1] == goal, stop, values, int(sweeps))
