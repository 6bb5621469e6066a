"""A screwdriver-insertion world: a pegboard, its target hole and a start pose of the tool, in
the 5D tool-pose space (:mod:`cbnirl.sim.tool.space`; the pose's point is the screwdriver's tip,
its axis points from the handle towards the tip).

It is a :class:`~cbnirl.sim.tool.world.ToolWorld`, as the clamp's pipe world is (``pipe``,
``tangents``, ``guidance``, ``weight``, ``start``, ``goal``, ``in_collision``, ``blocked``,
``features``, ``source``, ``feature_names``), so the tool roadmap, the preparation
(:func:`~cbnirl.inference.tool_problem.prepare_pipe`) and the replay
(:func:`~cbnirl.inference.replay.tool.predict_pipe`) run on it unchanged; its own kind of world
is ``"pegboard"`` (:data:`cbnirl.sim.registry.KINDS`), its ``kind`` ``"peg"``. The "pipe" is the
target hole's axis, a straight centre line from the insertion start :data:`OPENING_HEIGHT`
above the board (the opening) through the hole's mouth to :data:`INSERT_DEPTH` inside the
board (the goal), directed into the board; its radius is half the hole's side. The task: bring
the tip above the hole while turning the tool onto the hole's axis, then insert it co-axially.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property, partial
from typing import Any

import numpy as np

from cbnirl.sim.peg.board import Pegboard, PegboardError, load_pegboard, pegboard_from_dict
from cbnirl.sim.tool.centerline import TOOL_FEATURES, Pipe
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig
from cbnirl.sim.tool.space import ORIENTATION_WEIGHT, axis_angle, embed
from cbnirl.sim.tool.world import ToolWorld, world_fields, world_start

# The insertion starts 10 cm above the top surface: the co-axial stretch must be a fair share of
# the demonstration (at least a quarter of its feature windows, ProblemConfig.min_fraction) for
# centre alignment and relative orientation to become candidate constraint features.
OPENING_HEIGHT = 0.10
INSERT_DEPTH = 0.015  # metres below the top surface where it ends (the board is 2 cm thick)
# The default start: just above the board's level and out past its edge beside the target hole,
# the tool tilted away from the hole. The approach then rises to the opening while moving in and
# turning, which no subgoal at the bottom of the hole explains, so the approach and the insertion
# are told apart (from a start high above the board the approach also heads towards the bottom,
# and one unconstrained partition explains it and the end of the insertion).
START_UP = 0.04  # metres above the top surface ...
START_SIDE = 0.15  # ... and this far from the hole, outwards along the board's x axis
START_TILT = 1.0  # radians between the start's axis and the hole's
# Moves are checked for contact every EDGE_STEP (pose metric): the shaft has 6 mm to either side
# in a hole, so the clamp's 5 mm would let a move graze a wall between checks.
EDGE_STEP = 0.002
# The roadmap about a hole: the tube samples are as narrow as the hole's free space (1.2 cm of
# clearance across), else most of those inside the hole land in the board; edges are at most
# D_MAX long (with the clamp task's 4 cm, one edge spans the whole 1.5 cm inside the hole and the
# feature windows, sampled every half edge, hold only 6 points of the 11.5 cm insertion); the
# other settings are the clamp task's.
D_MAX = 0.02
PEG_ROADMAP = ToolRoadmapConfig(d_max=D_MAX, tube_sigma=0.004, tube_angle=0.08)


def peg_roadmap_config(**overrides: Any) -> ToolRoadmapConfig:
    """The tool-roadmap settings of the insertion task (:data:`PEG_ROADMAP` with overrides)."""
    return dataclasses.replace(PEG_ROADMAP, **overrides)


def hole_line(board: Pegboard) -> np.ndarray:
    """The target hole's centre line ``(3, 3)``: opening, mouth (top surface), bottom."""
    top, n = board.hole_top(), board.normal
    return np.stack([top + OPENING_HEIGHT * n, top, top - INSERT_DEPTH * n])


def default_start(board: Pegboard, weight: float = ORIENTATION_WEIGHT) -> np.ndarray:
    """The default start pose (above the board's level, out past its edge beside the target
    hole, tilted away from it): ``(6,)``."""
    n = board.normal
    side = board.x_axis * (1.0 if board.holes[board.target][0] >= 0 else -1.0)
    tip = board.hole_top() + START_UP * n + START_SIDE * side
    axis = -math.cos(START_TILT) * n + math.sin(START_TILT) * side
    return embed(tip, axis, weight)


@dataclass(frozen=True, eq=False)
class PegWorld(ToolWorld):
    """A pegboard (its ``target`` hole is the task's), the tool's start pose ``(6,)`` and the
    orientation weight of the pose space.

    The tangents (all ``-normal``: into the board), the start's tip (``start_position``), the
    opening above the hole and the pose at the insertion depth (``goal``), the contact checks
    (every :data:`EDGE_STEP` of the pose metric along a move), the features (with
    :meth:`geometry_features`) and ``to_dict`` are
    :class:`~cbnirl.sim.tool.world.ToolWorld`'s.
    """

    board: Pegboard
    start: np.ndarray
    weight: float = ORIENTATION_WEIGHT
    name: str = "pegboard"
    source: str = "<pegboard>"

    # Its own type (also "type" in to_dict, as saved runs record it); the layers above tell
    # tool-pose worlds from 2D ones by their ToolWorld base, not by this.
    kind = "peg"
    feature_names = TOOL_FEATURES
    edge_step = EDGE_STEP
    json_part = "board"

    @cached_property
    def pipe(self) -> Pipe:
        """The target hole's axis as a straight pipe of the hole's half-side."""
        return Pipe(hole_line(self.board), 0.5 * self.board.hole_size, self.name, self.source)

    @cached_property
    def guidance(self) -> np.ndarray:
        """The guidance path ``(P, 6)``: start, then every centre-line point with the hole's
        axis (opening, mouth, bottom)."""
        along = embed(self.pipe.centerline, self.tangents, self.weight)
        return np.vstack([self.start[None], along])

    @cached_property
    def scene(self):
        """The MuJoCo shaft-board scene (built on first use)."""
        from cbnirl.sim.peg.scene import ShaftBoardScene

        return ShaftBoardScene(self.board)

    def geometry_features(self, positions: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """``(n, 4)`` pipe features of the hole's axis, with the relative orientation directed.

        The relative orientation is the angle between the tool axis and the hole's axis, in
        [0, pi]: unlike the symmetric ring, a screwdriver held upside down is not aligned.
        """
        geo = super().geometry_features(positions, axes)
        geo[:, 3] = axis_angle(axes, self.tangents[0])
        return geo

    def tip_depth(self, tips: np.ndarray) -> np.ndarray:
        """How far below the target hole's mouth (the top surface) each tip is (m), ``(n,)``."""
        return (self.board.hole_top() - np.atleast_2d(tips)) @ self.board.normal


def peg_world(
    board: Pegboard, start: np.ndarray | None = None, weight: float = ORIENTATION_WEIGHT
) -> PegWorld:
    """The insertion world of ``board``; ``start`` ``[x, y, z, ux, uy, uz]`` (tip, axis) or the
    default (:func:`default_start`)."""
    s = world_start(start, weight, partial(default_start, board), board.source, PegboardError)
    return PegWorld(board, s, float(weight), board.name, board.source)


def peg_world_from_dict(data: dict[str, Any], source: str = "<dict>") -> PegWorld:
    """Read :meth:`PegWorld.to_dict` back."""
    board, start, weight = world_fields(data, source, PegWorld, PegboardError)
    return peg_world(pegboard_from_dict(board, source), start, weight)


def load_peg_world(spec: str, start: np.ndarray | None = None) -> PegWorld:
    """A built-in pegboard name or pegboard JSON path as a world with the default (or given)
    start (:func:`~cbnirl.sim.peg.board.load_pegboard`, :func:`peg_world`)."""
    return peg_world(load_pegboard(spec), start)
