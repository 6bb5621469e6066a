"""The screwdriver's shaft against a pegboard: MuJoCo contacts, and an exact analytic distance.

The board is the boxes of :meth:`~cbnirl.sim.peg.board.Pegboard.boxes` (exact: no approximation
of the holes), static in the world; the shaft is a capsule on a free-floating body
(:mod:`cbnirl.sim.peg.screwdriver`). :class:`ShaftBoardScene` (the one mutable class here) moves it
to tool poses and reports contacts, as :class:`~cbnirl.sim.pipe.clamp.ClampPipeScene` does for the
clamp. :func:`shaft_board_distance` computes the same thing in closed form (the distance from
the capsule's core segment to each box, minus the radius); the tests hold the two against each
other.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cbnirl.sim.peg.board import Pegboard
from cbnirl.sim.peg.screwdriver import SHAFT_RADIUS, shaft_geom, shaft_segments
from cbnirl.sim.tool.scene import FreeToolScene, free_tool_mjcf

SEARCH_STEPS = 80  # golden-section steps: the bracket shrinks to 0.618^80 ~ 1e-17 of the shaft


def _fmt(values) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def board_geoms(board: Pegboard) -> str:
    """The board's boxes as static MJCF geoms (they collide with the shaft only)."""
    centres, halves = board.boxes()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, board.rotation.ravel())
    return "".join(
        f'<geom name="board{i}" type="box" size="{_fmt(h)}" pos="{_fmt(c)}" quat="{_fmt(quat)}" '
        'contype="0" conaffinity="1" rgba="0.75 0.6 0.4 1"/>'
        for i, (c, h) in enumerate(zip(board.to_world(centres), halves, strict=True))
    )


def shaft_board_mjcf(board: Pegboard) -> str:
    """A scene with the board and a free-floating shaft
    (:func:`~cbnirl.sim.tool.scene.free_tool_mjcf`)."""
    return free_tool_mjcf("shaft_board", board_geoms(board), "screwdriver", shaft_geom())


class ShaftBoardScene(FreeToolScene):
    """Collision checks of screwdriver poses (tip, axis) against one pegboard."""

    def __init__(self, board: Pegboard) -> None:
        self.board = board
        super().__init__(shaft_board_mjcf(board))

    def in_collision(self, tips: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does the shaft at each pose touch the board?"""
        return super().in_collision(tips, axes)


def shaft_board_distance(board: Pegboard, tips: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Signed clearance (m) between the shaft and the board at each pose: ``(n,)``, negative or
    zero where they overlap (depth of the overlap is not resolved: 0 past the core segment
    touching a box, ``-SHAFT_RADIUS`` inside one).

    The distance from a box to the point ``a + t (b - a)`` of the core segment is convex in
    ``t`` (a convex function of an affine map), so a golden-section search per box finds its
    minimum exactly (to float precision); the clearance is the smallest over boxes minus the
    shaft radius.
    """
    far, near = shaft_segments(tips, axes)
    a, b = board.to_local(far), board.to_local(near)
    centres, halves = board.boxes()
    lo = np.zeros((len(a), len(centres)))
    hi = np.ones_like(lo)
    g = (np.sqrt(5.0) - 1.0) / 2.0

    def dist(t: np.ndarray) -> np.ndarray:
        pts = a[:, None] + t[..., None] * (b - a)[:, None]  # (n, m, 3): one point per box
        gap = np.abs(pts - centres) - halves
        return np.linalg.norm(np.maximum(gap, 0.0), axis=-1)

    for _ in range(SEARCH_STEPS):
        t1, t2 = hi - g * (hi - lo), lo + g * (hi - lo)
        left = dist(t1) < dist(t2)
        hi, lo = np.where(left, t2, hi), np.where(left, lo, t1)
    ends = np.minimum(dist(np.zeros_like(lo)), dist(np.ones_like(lo)))
    best = np.minimum(dist(0.5 * (lo + hi)), ends)
    return best.min(axis=1) - SHAFT_RADIUS
