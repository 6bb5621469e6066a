"""A clamp-passing world: one pipe and a start pose of the clamp, in the 5D tool-pose space.

It answers what the learning and prediction layers ask of any world
(:class:`cbnirl.sim.registry.World`: ``kind``, ``name``, ``source``, ``start``, ``goal``,
``features``, ``in_collision``, ``blocked``, ``to_dict``), so the projection, the problem assembly
and the replay run unchanged on tool poses (:mod:`cbnirl.sim.tool.space`). Its kind of world is
``"pipe"`` (:data:`cbnirl.sim.registry.KINDS`).
The task: bring the clamp to the pipe's opening, align it with the pipe, slide it co-axially to
the far end (the goal) without touching the pipe.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, partial
from typing import Any

import numpy as np

from cbnirl.sim.errors import PipeError
from cbnirl.sim.pipe.tube import load_pipe, pipe_from_dict
from cbnirl.sim.tool.centerline import TOOL_FEATURES, Pipe, centerline_tangents
from cbnirl.sim.tool.space import ORIENTATION_WEIGHT, embed, split, unit
from cbnirl.sim.tool.world import ToolWorld, world_fields, world_start

# The default start sits beside the pipe, past its opening, with the clamp turned across it:
# the approach then moves back and sideways to the opening while turning, which no subgoal at
# the far end explains (from a start in line with the pipe, going to the far end and going to
# the opening look alike, and one subgoal covers both).
START_ALONG = 0.10  # metres along the pipe from the opening ...
START_SIDE = 0.15  # ... and to its side (towards +z where possible)
START_TILT = 1.2  # ... with the axis tilted this much (radians) from the pipe direction
# The approach waypoint: in front of the opening, as far to the side as the default start, with
# the clamp in line with the pipe. Going round the pipe's end through it keeps the ring clear of
# the pipe (at 15 cm from the axis the 5.8 cm ring cannot touch it; in front of the opening's
# rounded cap, 3 cm deep, an aligned ring cannot either).
WAYPOINT_BACK = 0.10
EDGE_STEP = 0.005  # metres between collision checks along a move
# A random start near the pipe may have the straight way to the approach waypoint sweep the
# clamp (ring and handle) through the pipe; its guidance then backs off first: along the first
# of these directions (away from the nearest centre-line point, that and up, up, along the axis
# or against it), by the first of these distances (m), that clears the moves, turning in line with
# the pipe there if the turn on the way is what is blocked. Without it the roadmap's samples
# about the guidance collide, and the start is left in a pocket of a few dozen free states.
RETREAT_DISTANCES = (0.05, 0.1, 0.15)
MIN_SIDE = 0.02  # m: a start closer than this to the pipe's axis line approaches on the +z side
MIN_APPROACH_HEIGHT = 0.1  # m above the table top: the ring (6.6 cm outer radius) stays clear


def side_direction(t: np.ndarray) -> np.ndarray:
    """A unit vector normal to ``t``, as close to +z as possible (else to +x)."""
    ref = np.array([0.0, 0.0, 1.0]) if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return unit(ref - np.dot(ref, t) * t)


def default_start(pipe: Pipe, weight: float = ORIENTATION_WEIGHT) -> np.ndarray:
    """The default start pose (beside the pipe near its opening, tilted): ``(6,)``."""
    c0, t0 = pipe.centerline[0], centerline_tangents(pipe.centerline)[0]
    n = side_direction(t0)
    position = c0 + START_ALONG * t0 + START_SIDE * n
    axis = np.cos(START_TILT) * t0 + np.sin(START_TILT) * n
    return embed(position, axis, weight)


@dataclass(frozen=True, eq=False)
class PipeWorld(ToolWorld):
    """A pipe, the clamp's start pose ``(6,)`` and the orientation weight of the pose space.

    The tangents, the start's clamp centre (``start_position``), the opening and the far end
    (``goal``), the features, the contact checks and ``to_dict`` are
    :class:`~cbnirl.sim.tool.world.ToolWorld`'s.
    """

    pipe: Pipe
    start: np.ndarray
    weight: float = ORIENTATION_WEIGHT
    name: str = "pipe"
    source: str = "<pipe>"

    kind = "pipe"
    feature_names = TOOL_FEATURES
    edge_step = EDGE_STEP
    json_part = "pipe"

    @cached_property
    def approach(self) -> np.ndarray:
        """The approach waypoint ``(6,)``: in front of the opening, aligned, off to the side the
        start is on (for the default start, the side towards +z), at least
        ``MIN_APPROACH_HEIGHT`` up. A start below the pipe approaches from below: from there the
        way to a waypoint above the pipe goes through the pipe's end."""
        c0, t0 = self.pipe.centerline[0], self.tangents[0]
        side = self.start_position - c0
        side = side - np.dot(side, t0) * t0
        side = unit(side) if np.linalg.norm(side) > MIN_SIDE else side_direction(t0)
        position = c0 - WAYPOINT_BACK * t0 + START_SIDE * side
        position[2] = max(position[2], MIN_APPROACH_HEIGHT)
        return embed(position, t0, self.weight)

    @cached_property
    def retreat(self) -> np.ndarray:
        """The poses ``(r, 6)`` the guidance backs off through from the start (module
        constants); none (``r = 0``) where the straight move to the approach waypoint is clear."""
        start, approach = self.start[None], self.approach[None]
        if not self.blocked(start, approach)[0]:
            return np.zeros((0, 6))
        p, u = split(self.start, self.weight)
        for mid in self._retreat_candidates(p, u):
            for way in (mid[None], np.vstack([mid, embed(mid[:3], self.tangents[0], self.weight)])):
                chain = np.vstack([start, way, approach])
                if (
                    not self.in_collision(way).any()
                    and not self.blocked(chain[:-1], chain[1:]).any()
                ):
                    return way
        return np.zeros((0, 6))

    def _retreat_candidates(self, p: np.ndarray, u: np.ndarray) -> list[np.ndarray]:
        line = self.pipe.centerline
        away = p - line[np.argmin(np.linalg.norm(line - p, axis=1))]
        away = unit(away) if np.linalg.norm(away) > 1e-9 else side_direction(self.tangents[0])
        up = np.array([0.0, 0.0, 1.0])
        dirs = [away, unit(away + up), up, u, -u]
        return [embed(p + d * v, u, self.weight) for v in dirs for d in RETREAT_DISTANCES]

    @cached_property
    def guidance(self) -> np.ndarray:
        """The guidance path ``(P, 6)``: start, the retreat poses if any, approach
        waypoint, then every centre-line point with its tangent (the paper interpolates start,
        points on the pipe's edges and inflections, and the goal)."""
        along = embed(self.pipe.centerline, self.tangents, self.weight)
        return np.vstack([self.start[None], self.retreat, self.approach[None], along])

    @cached_property
    def scene(self):
        """The MuJoCo clamp-pipe scene (built on first use)."""
        from cbnirl.sim.pipe.clamp import ClampPipeScene

        return ClampPipeScene(self.pipe)


def pipe_world(
    pipe: Pipe, start: np.ndarray | None = None, weight: float = ORIENTATION_WEIGHT
) -> PipeWorld:
    """The clamp-passing world of ``pipe``; ``start`` ``[x, y, z, ux, uy, uz]`` or the default."""
    default = partial(default_start, pipe)
    s = world_start(start, weight, default, pipe.source, PipeError)
    return PipeWorld(pipe, s, float(weight), pipe.name, pipe.source)


def pipe_world_from_dict(data: dict[str, Any], source: str = "<dict>") -> PipeWorld:
    """Read :meth:`PipeWorld.to_dict` back."""
    pipe, start, weight = world_fields(data, source, PipeWorld, PipeError)
    return pipe_world(pipe_from_dict(pipe, source), start, weight)


def load_pipe_world(spec: str, start: np.ndarray | None = None) -> PipeWorld:
    """A built-in pipe name or pipe JSON path as a world with the default (or given) start."""
    return pipe_world(load_pipe(spec), start)
