"""Deep MaxEnt IRL baseline (Wulfmeier et al. 2015) from one demonstration on a roadmap.

The reward is an MLP ``r = f_theta(phi)`` of the (standardised) state features, trained with
Adam (optax) on the MaxEnt log-likelihood of :mod:`cbnirl.inference.baselines.maxent`, whose
set-up it shares: the state-reward gradient ``mu_D - E[mu]`` is back-propagated through the network
(``jax.vjp``), with L2 weight decay on its weights. Public names are re-exported by
:mod:`cbnirl.inference.baselines`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from cbnirl.inference.baselines.maxent import (
    History,
    _adam,
    _default_bias,
    _Demo,
    _norm,
    _setup,
)
from cbnirl.models.maxent import reward_gradient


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


def _deep_checks(cfg: DeepMaxEntConfig) -> dict[str, bool]:
    return {
        "weight_decay": cfg.weight_decay >= 0,
        "hidden": all(int(h) >= 1 for h in cfg.hidden),
    }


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
    demo, phi, mean, scale = _setup(neighbors, features, start, goal, visited, cfg, _deep_checks)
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
