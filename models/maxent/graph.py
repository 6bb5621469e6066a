"""Inputs of the MaxEnt passes (re-exported by :mod:`cbnirl.models.maxent`): the dynamics (a
roadmap graph or a dense tensor), the terminal mask and a demonstration's visit counts ``mu_D``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cbnirl.models.errors import ModelInputError, check_float_array, check_int_array
from cbnirl.models.mdp import check_neighbors


class Transitions(NamedTuple):
    """Dynamics: a deterministic graph (``p is None``) or a dense transition tensor.

    Attributes
    ----------
    neighbors : jax.Array
        (S, A) int32 successor of each action (graph form; a dense tensor's argmax otherwise).
    valid : jax.Array
        (S, A) bool, the action exists (graph form: not a dropped self-loop slot).
    p : jax.Array or None
        (S, A, S') transition probabilities, or ``None`` for the graph form.
    """

    neighbors: jax.Array
    valid: jax.Array
    p: jax.Array | None


def graph_transitions(neighbors: np.ndarray, self_loops: bool = False) -> Transitions:
    """Deterministic dynamics of a roadmap: action ``a`` moves ``s`` to ``neighbors[s, a]``.

    Parameters
    ----------
    neighbors : numpy.ndarray
        (S, A) int neighbour table; padded slots point to the state itself.
    self_loops : bool
        Keep slots with ``neighbors[s, a] == s`` as "stay" actions. The default drops them: a
        roadmap's padding is no move, and counting it would inflate the visits of states with
        short neighbour lists by one extra loop per padded slot.

    Returns
    -------
    Transitions
        The graph form (``p is None``).
    """
    nb = check_neighbors(neighbors)
    valid = np.ones(nb.shape, dtype=bool)
    if not self_loops:
        valid = nb != np.arange(nb.shape[0])[:, None]
    return Transitions(jnp.asarray(nb), jnp.asarray(valid), None)


def dense_transitions(p_transition: np.ndarray, layout: str = "sas") -> Transitions:
    """General stochastic dynamics from a dense transition tensor.

    Parameters
    ----------
    p_transition : numpy.ndarray
        Transition probabilities, ``(S, A, S')`` for ``layout="sas"`` (this module's layout) or
        ``(S, S', A)`` for ``layout="ssa"`` (the layout of ``irl_maxent`` and its gridworlds).
        Each ``(s, a)`` row must sum to 1.
    layout : str
        ``"sas"`` or ``"ssa"``.

    Returns
    -------
    Transitions
        The dense form, ``p`` of shape (S, A, S').
    """
    p = check_float_array("p_transition", p_transition, 3)
    if layout == "ssa":
        p = p.transpose(0, 2, 1)
    elif layout != "sas":
        raise ModelInputError(f"layout must be 'sas' or 'ssa', got {layout!r}")
    num_states, num_actions, num_next = p.shape
    if num_next != num_states or num_states < 1 or num_actions < 1:
        raise ModelInputError(f"p_transition must be (S, A, S) in layout {layout!r}, got {p.shape}")
    if np.any(p < 0) or not np.allclose(p.sum(axis=2), 1.0, atol=1e-6):
        raise ModelInputError("p_transition rows must be probability distributions over S'")
    valid = np.ones((num_states, num_actions), dtype=bool)
    return Transitions(jnp.asarray(p.argmax(axis=2), jnp.int32), jnp.asarray(valid), jnp.asarray(p))


def terminal_mask(terminal: int | np.ndarray, num_states: int) -> np.ndarray:
    """(S,) bool mask of the terminal states given as one index or an array of indices."""
    idx = check_int_array("terminal", np.atleast_1d(np.asarray(terminal)), 1, upper=num_states)
    if idx.size < 1:
        raise ModelInputError("terminal must name at least one state")
    mask = np.zeros(num_states, dtype=bool)
    mask[idx] = True
    return mask


def empirical_svf(visited: np.ndarray, num_states: int) -> np.ndarray:
    """Visit counts ``mu_D`` of one demonstration's state path (both endpoints included).

    Parameters
    ----------
    visited : numpy.ndarray
        (N + 1,) int state path.
    num_states : int
        S.

    Returns
    -------
    numpy.ndarray
        (S,) float64 counts.
    """
    visited = check_int_array("visited", visited, 1, upper=num_states)
    if visited.size < 1:
        raise ModelInputError("visited must hold at least one state")
    return np.bincount(visited, minlength=num_states).astype(np.float64)
