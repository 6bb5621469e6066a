"""Precomputed optimal Q-values for every (constraint, subgoal) pair of a :class:`Problem`."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from cbnirl.models.errors import ModelInputError, check_index
from cbnirl.models.layout import ConstraintLayout, constraint_layout, layout_masks
from cbnirl.models.mdp import constraint_masks
from cbnirl.models.problem import Problem, validate_problem
from cbnirl.models.value_iteration import bfs_values, q_values, value_iteration

SOLVERS = ("auto", "bfs", "vi")


class QTables(NamedTuple):
    """Optimal values and Q-values for every constraint ``c`` and subgoal ``g``.

    Attributes
    ----------
    q_obs : numpy.ndarray
        (C, G, N, A) float32, ``Q*(s_i, a; g, c)`` at every observed state ``s_i``.
    values : numpy.ndarray
        (C, G, S) float32, ``V*`` over all states (see :func:`full_q` for the full Q).
    masks : numpy.ndarray
        (C, S) bool; row 0 is "no constraint" (all True).
    subgoals : numpy.ndarray
        (G,) int32 copy of ``problem.subgoals``.
    solver : str
        ``"bfs"`` or ``"vi"``.
    iterations : numpy.ndarray
        (C,) int32 sweeps per constraint (BFS: hop diameter).
    seconds : float
        Wall time of the precomputation.
    layout : ConstraintLayout, optional
        Which constraint each row is (see :mod:`cbnirl.models.layout`).
    """

    q_obs: np.ndarray
    values: np.ndarray
    masks: np.ndarray
    subgoals: np.ndarray
    solver: str
    iterations: np.ndarray
    seconds: float
    layout: ConstraintLayout | None = None  # None: the "all" family of constraint_masks


def _resolve_solver(solver: str, p_success: float) -> str:
    if solver not in SOLVERS:
        raise ModelInputError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if solver == "auto":
        return "bfs" if p_success == 1.0 else "vi"
    if solver == "bfs" and p_success != 1.0:
        raise ModelInputError(f"solver 'bfs' needs p_success == 1, got {p_success}")
    return solver


def _solve_constraint(
    problem: Problem, mask: np.ndarray, solver: str, tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    if solver == "bfs":
        return bfs_values(problem.neighbors, mask, problem.subgoals, problem.gamma)
    return value_iteration(
        problem.neighbors,
        mask,
        problem.subgoals,
        problem.gamma,
        problem.p_success,
        tol=tol,
        max_iter=max_iter,
    )


def precompute_qtables(
    problem: Problem,
    solver: str = "auto",
    tol: float = 1e-6,
    max_iter: int = 10_000,
    progress: bool = True,
    family: str = "all",
) -> QTables:
    """Solve every (constraint, subgoal) MDP and keep Q at the observed states.

    Parameters
    ----------
    problem : Problem
        A validated problem (checked again here).
    solver : {"auto", "bfs", "vi"}
        ``"auto"`` is ``"bfs"`` when ``p_success == 1`` and ``"vi"`` otherwise; ``"bfs"``
        requires ``p_success == 1``.
    tol : float
        Value-iteration stopping tolerance (ignored by BFS).
    max_iter : int
        Value-iteration sweep cap (ignored by BFS).
    progress : bool
        Show a tqdm progress bar over constraints.
    family : {"all", "subsets", "none"}
        The constraint family (:func:`~cbnirl.models.layout.constraint_layout`): ``"all"`` gives
        C = M + 1 rows, ``"subsets"`` 1 + (2**Kc - 1) M, ``"none"`` 1.

    Returns
    -------
    QTables
        Tables for C constraint rows and G subgoals.
    """
    validate_problem(problem)
    solver = _resolve_solver(solver, float(problem.p_success))
    start = time.perf_counter()
    cand = np.asarray(problem.candidate_features)
    layout = constraint_layout(len(cand), len(problem.feature_grid), family)
    if family == "all":
        masks = constraint_masks(problem)
    else:
        masks = layout_masks(problem.features, cand, problem.feature_grid, problem.zeta, layout)
    values, q_obs, sweeps = [], [], []
    for mask in tqdm(masks, desc=f"Q-tables ({solver})", unit="constraint", disable=not progress):
        v, it = _solve_constraint(problem, mask, solver, tol, max_iter)
        q = q_values(
            problem.neighbors,
            mask,
            problem.subgoals,
            v,
            problem.gamma,
            problem.p_success,
            states=problem.obs_states,
        )
        values.append(v)
        q_obs.append(q.astype(np.float32))
        sweeps.append(it)
    return QTables(
        q_obs=np.stack(q_obs),
        values=np.stack(values),
        masks=masks,
        subgoals=np.asarray(problem.subgoals, dtype=np.int32).copy(),
        solver=solver,
        iterations=np.asarray(sweeps, dtype=np.int32),
        seconds=time.perf_counter() - start,
        layout=layout,
    )


def full_q(problem: Problem, qtables: QTables, c: int, g: int) -> np.ndarray:
    """Q over all states for constraint ``c`` and subgoal index ``g``, by one backup of V.

    Parameters
    ----------
    problem : Problem
        The problem the tables were computed for.
    qtables : QTables
        Output of :func:`precompute_qtables`.
    c : int
        Constraint index in [0, C).
    g : int
        Subgoal index in [0, G) (a position in ``qtables.subgoals``, not a state id).

    Returns
    -------
    numpy.ndarray
        (S, A) float64 Q-values.
    """
    c = check_index("c", c, qtables.values.shape[0])
    g = check_index("g", g, qtables.values.shape[1])
    q = q_values(
        problem.neighbors,
        qtables.masks[c],
        qtables.subgoals[g : g + 1],
        qtables.values[c, g : g + 1],
        problem.gamma,
        problem.p_success,
    )
    return q[0]
