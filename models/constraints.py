"""Choosing candidate constraint features and the grid of constraint means from a demonstration."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.cluster.vq import kmeans2

from cbnirl.models.errors import ModelInputError, check_float_array, check_scalar

GRID_METHODS = ("even", "kmeans")


def _check_window(window: int, num_obs: int) -> int:
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 2:
        raise ModelInputError(f"window must be an integer >= 2, got {window!r}")
    if num_obs < 2:
        raise ModelInputError(f"demo_features must hold at least 2 observations, got {num_obs}")
    # A demonstration shorter than the window is judged as one window, not rejected: short
    # demonstrations are legitimate and still say which features stay put.
    return int(min(window, num_obs))


def select_candidate_features(
    demo_features: np.ndarray,
    window: int = 5,
    threshold: float = 0.05,
    min_fraction: float = 0.25,
) -> np.ndarray:
    """Features that stay nearly constant over enough stretches of the demonstration.

    Feature ``k`` is consistent in a window of ``window`` consecutive observations when
    ``2 * std < threshold`` (population std). It becomes a candidate when it is consistent in
    at least ``min_fraction`` of the ``N - window + 1`` sliding windows. If ``N < window`` the
    whole demonstration is used as a single window.

    Parameters
    ----------
    demo_features : numpy.ndarray
        (N, K) features of the observed states, in time order; N >= 2.
    window : int
        Window length, >= 2.
    threshold : float
        Positive bound on twice the within-window standard deviation.
    min_fraction : float
        Required fraction of consistent windows, in (0, 1].

    Returns
    -------
    numpy.ndarray
        (Kc,) int32 candidate column indices, increasing.
    """
    demo = check_float_array("demo_features", demo_features, 2)
    width = _check_window(window, demo.shape[0])
    threshold = check_scalar("threshold", threshold, 0.0, np.inf, low_open=True, high_open=True)
    min_fraction = check_scalar(
        "min_fraction", min_fraction, 0.0, 1.0, low_open=True, high_open=False
    )
    windows = sliding_window_view(demo, width, axis=0)  # (N - width + 1, K, width)
    consistent = 2.0 * windows.std(axis=2) < threshold
    return np.flatnonzero(consistent.mean(axis=0) >= min_fraction).astype(np.int32)


def _check_grid_size(m: int, num_obs: int) -> int:
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or not 1 <= m <= num_obs:
        raise ModelInputError(f"m must be an integer in [1, N={num_obs}], got {m!r}")
    return int(m)


def _even_grid(demo: np.ndarray, m: int) -> np.ndarray:
    # With m <= N the rounded indices are distinct, so the grid has exactly m rows (rows may
    # still coincide where the demonstration repeats itself; they are kept so M == m).
    idx = np.rint(np.linspace(0, demo.shape[0] - 1, m)).astype(int)
    return demo[idx].copy()


def _kmeans_grid(demo: np.ndarray, m: int, seed: int) -> np.ndarray:
    centres, labels = kmeans2(demo, m, minit="++", missing="warn", rng=np.random.default_rng(seed))
    order_key = np.full(m, np.inf)
    for k in range(m):
        members = np.flatnonzero(labels == k)
        if members.size:
            order_key[k] = members.mean()
    # Stable sort keeps empty clusters (key inf) last, in label order.
    return centres[np.argsort(order_key, kind="stable")]


def feature_grid(
    demo_features_selected: np.ndarray, m: int = 10, method: str = "even", seed: int = 0
) -> np.ndarray:
    """Grid of constraint means taken from the demonstration.

    Parameters
    ----------
    demo_features_selected : numpy.ndarray
        (N, Kc) candidate features of the observed states, in time order.
    m : int
        Number of grid rows, ``1 <= m <= N``.
    method : {"even", "kmeans"}
        ``"even"``: the observations at indices ``round(linspace(0, N - 1, m))`` (exactly ``m``
        rows, duplicates kept). ``"kmeans"``: k-means centres (k-means++ seeded by ``seed``),
        sorted by the mean time index of their members; empty clusters go last.
    seed : int
        Seed of the k-means initialisation.

    Returns
    -------
    numpy.ndarray
        (m, Kc) float64; (0, 0) when Kc == 0 (no candidate features, hence no constraints).
    """
    demo = check_float_array("demo_features_selected", demo_features_selected, 2)
    if method not in GRID_METHODS:
        raise ModelInputError(f"method must be one of {GRID_METHODS}, got {method!r}")
    m = _check_grid_size(m, demo.shape[0])
    if demo.shape[1] == 0:
        return np.zeros((0, 0))
    if method == "even":
        return _even_grid(demo, m)
    return _kmeans_grid(demo, m, seed)
