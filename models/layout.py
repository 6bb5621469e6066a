"""Which constraint each row of the Q tables is: the constraint families of the model variants.

A partition's constraint is a switch pattern ``s`` over ``n_switches`` switches and a mean index
``m`` into the grid F. Family ``"all"`` (the paper: all candidate features or none) has one
switch; ``"subsets"`` has one switch per candidate feature (any subset of them); ``"none"``
(BN-IRL) has none. ``table[s, m]`` is the Q-table row of ``(s, m)``; row 0 is "no constraint",
which every pattern ``s = 0`` maps to.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cbnirl.models.errors import ModelInputError

FAMILIES = ("all", "subsets", "none")
MAX_SUBSET_FEATURES = 8


class ConstraintLayout(NamedTuple):
    """Rows of the Q tables and how (switch pattern, mean index) pairs map onto them."""

    family: str
    n_switches: int
    table: np.ndarray  # (2**n_switches, max(M, 1)) int32 row index
    features: np.ndarray  # (R, Kc) bool: candidate features active in row r
    grid_index: np.ndarray  # (R,) int32 row of F used by row r (-1 for "no constraint")

    @property
    def n_rows(self) -> int:
        """R, the number of Q-table rows."""
        return int(self.features.shape[0])


def constraint_layout(n_features: int, n_grid: int, family: str = "all") -> ConstraintLayout:
    """The layout of a constraint family for ``Kc = n_features`` candidates and ``M = n_grid``.

    Raises
    ------
    ModelInputError
        For an unknown family, or ``"subsets"`` with more than ``MAX_SUBSET_FEATURES`` features.
    """
    if family not in FAMILIES:
        raise ModelInputError(f"family must be one of {FAMILIES}, got {family!r}")
    if n_features == 0 or n_grid == 0 or family == "none":
        return ConstraintLayout(
            family, 0, np.zeros((1, 1), np.int32), np.zeros((1, n_features), bool), np.array([-1])
        )
    if family == "subsets" and n_features > MAX_SUBSET_FEATURES:
        raise ModelInputError(
            f"family 'subsets' enumerates 2**Kc feature subsets; Kc = {n_features} exceeds "
            f"{MAX_SUBSET_FEATURES}: select fewer candidate features"
        )
    n_sw = 1 if family == "all" else n_features
    patterns = np.arange(1, 2**n_sw)
    if family == "all":
        active = np.ones((1, n_features), bool)
    else:
        active = (patterns[:, None] >> np.arange(n_features)[None]) & 1 == 1
    table = np.zeros((2**n_sw, n_grid), np.int32)
    table[1:] = 1 + np.arange(len(patterns) * n_grid).reshape(len(patterns), n_grid)
    features = np.vstack([np.zeros((1, n_features), bool), np.repeat(active, n_grid, axis=0)])
    grid_index = np.concatenate([[-1], np.tile(np.arange(n_grid), len(patterns))])
    return ConstraintLayout(family, n_sw, table, features, grid_index.astype(np.int32))


def layout_masks(
    features: np.ndarray,
    candidate_features: np.ndarray,
    grid: np.ndarray,
    zeta: np.ndarray,
    layout: ConstraintLayout,
) -> np.ndarray:
    """``(R, S)`` bool: which states satisfy the constraint of each Q-table row."""
    selected = np.asarray(features)[:, np.asarray(candidate_features, dtype=int)]
    rows = np.ones((layout.n_rows, len(selected)), dtype=bool)
    for r in range(1, layout.n_rows):
        k = layout.features[r]
        centre = np.asarray(grid)[layout.grid_index[r], k]
        rows[r] = np.all(np.abs(selected[:, k] - centre) <= np.asarray(zeta)[k], axis=1)
    return rows
