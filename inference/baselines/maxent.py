"""MaxEnt IRL (Ziebart et al. 2008) from one demonstration on a roadmap, and the set-up it
shares with Deep MaxEnt (:mod:`cbnirl.inference.baselines.deep_maxent`); re-exported by
:mod:`cbnirl.inference.baselines`, whose docstring describes both fits.

The reward is linear, ``r = phi @ w``, over the standardised state features plus a bias feature;
Adam (optax) follows ``dL/dw = -phi.T @ (mu_D - E[mu])``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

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


def _check_config(cfg, own_checks: Callable[[Any], dict[str, bool]]) -> None:
    """Raise :class:`ModelInputError` naming the first bad setting.

    ``cfg`` is a :class:`MaxEntConfig` or a
    :class:`~cbnirl.inference.baselines.deep_maxent.DeepMaxEntConfig`; ``own_checks(cfg)`` gives the
    checks of its own settings, made after the shared ones.
    """
    checks = {
        "learning_rate": cfg.learning_rate > 0,
        "iterations": int(cfg.iterations) >= 0,
        "horizon": cfg.horizon is None or int(cfg.horizon) >= 1,
        "horizon_factor": cfg.horizon_factor >= 1,
        "tol": cfg.tol >= 0,
    }
    checks.update(own_checks(cfg))
    for name, ok in checks.items():
        if not ok:
            raise ModelInputError(f"{name}: bad value {getattr(cfg, name)!r}")


def _check_features(features: np.ndarray, num_states: int) -> None:
    if features.shape[0] != num_states:
        raise ModelInputError(
            f"features must have one row per state ({num_states}), got {features.shape}"
        )


def _setup(neighbors, features, start, goal, visited, cfg, own_checks):
    """Checked inputs shared by both fits: demonstration arrays and standardised features."""
    _check_config(cfg, own_checks)
    demo = _demo_arrays(neighbors, start, goal, visited, cfg.horizon, cfg.horizon_factor)
    phi, mean, scale = standardize_features(features, cfg.standardize)
    _check_features(phi, demo.mu.shape[0])
    return demo, phi, mean, scale


@jax.jit
def _linear_step(w, opt_state, phi, demo: _Demo, tol):
    reward = phi @ w
    g = reward_gradient(
        demo.transitions, reward, demo.mu, demo.p0, demo.terminal, demo.horizon, tol
    )
    grad_w = -(phi.T @ g.grad)
    updates, opt_state = _adam().update(grad_w, opt_state, w)
    return optax.apply_updates(w, updates), opt_state, g.loss, _norm(grad_w), g.forward.remaining


def _maxent_checks(cfg: MaxEntConfig) -> dict[str, bool]:
    return {"init_std": cfg.init_std >= 0}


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
    demo, phi, mean, scale = _setup(neighbors, features, start, goal, visited, cfg, _maxent_checks)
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
