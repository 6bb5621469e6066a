"""Input errors raised by :mod:`cbnirl.models` and small argument checkers that raise them."""

from __future__ import annotations

import numpy as np


class ModelInputError(ValueError):
    """An argument to a :mod:`cbnirl.models` function has the wrong shape, type or value."""


def check_int_array(name: str, value: object, ndim: int, upper: int | None = None) -> np.ndarray:
    """Return ``value`` as an int32 array after checking its rank, dtype and range.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : array_like
        The array to check.
    ndim : int
        Required number of dimensions.
    upper : int, optional
        Exclusive upper bound on every entry (entries must also be >= 0).

    Returns
    -------
    numpy.ndarray
        ``value`` converted to int32.
    """
    arr = np.asarray(value)
    if arr.ndim != ndim:
        raise ModelInputError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    # Empty arrays default to float64; their dtype says nothing about the caller's intent.
    if arr.size and (arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer)):
        raise ModelInputError(f"{name} must hold integers, got dtype {arr.dtype}")
    if arr.size and upper is not None and (arr.min() < 0 or arr.max() >= upper):
        raise ModelInputError(
            f"{name} entries must lie in [0, {upper}), got range [{arr.min()}, {arr.max()}]"
        )
    return arr.astype(np.int32)


def check_float_array(name: str, value: object, ndim: int) -> np.ndarray:
    """Return ``value`` as a finite float64 array of rank ``ndim``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : array_like
        The array to check.
    ndim : int
        Required number of dimensions.

    Returns
    -------
    numpy.ndarray
        ``value`` converted to float64.
    """
    arr = np.asarray(value)
    if arr.ndim != ndim:
        raise ModelInputError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    real = np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    if arr.size and not (real or arr.dtype == bool):
        raise ModelInputError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise ModelInputError(f"{name} must be finite, got {np.sum(~np.isfinite(arr))} bad entries")
    return arr


def check_scalar(
    name: str, value: object, low: float, high: float, low_open: bool, high_open: bool
) -> float:
    """Return ``value`` as a float after checking it lies in the given interval.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : float
        The number to check.
    low, high : float
        Interval bounds.
    low_open, high_open : bool
        Whether the bound itself is excluded.

    Returns
    -------
    float
        ``value`` as a Python float.
    """
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelInputError(f"{name} must be a number, got {value!r}") from None
    above = x > low if low_open else x >= low
    below = x < high if high_open else x <= high
    if not (np.isfinite(x) and above and below):
        interval = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
        raise ModelInputError(f"{name} must lie in {interval}, got {value!r}")
    return x


def check_index(name: str, value: object, upper: int) -> int:
    """Return ``value`` as an int after checking ``0 <= value < upper``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : int
        The index to check.
    upper : int
        Exclusive upper bound.

    Returns
    -------
    int
        ``value`` as a Python int.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ModelInputError(f"{name} must be an integer, got {value!r}")
    if not 0 <= int(value) < upper:
        raise ModelInputError(f"{name} must lie in [0, {upper}), got {value}")
    return int(value)
