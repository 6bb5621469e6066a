"""Coordinate-free state features of 2D worlds (paper Sec. 3-4), one set per world type
(:meth:`cbnirl.sim.plane.worlds.World.features`).

Tool-pose worlds compute their own (:meth:`cbnirl.sim.tool.world.ToolWorld.features`); the
layers above ask any world for ``world.features`` (:class:`cbnirl.sim.registry.World`).

``walls`` worlds (the semicircle): distances to goal and start over |goal - start|; for each wall,
distances to its start, middle (by arc length) and end points over the wall's diameter (the largest
distance between two of its points), the minimum distance to the wall over its radius (half the
diameter) and the distance to its centre (midpoint of its end points) over its radius. With one wall
this is the authors' 7-feature set.

``passage`` worlds: the distance ratio d_left / (d_left + d_right) (0.5 midway), distances from
start and goal, and from the four wall end points, each over |goal - start|.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import pdist

from cbnirl.sim.geometry import point_at_fraction
from cbnirl.sim.plane.worlds import World


def feature_names(world: World) -> tuple[str, ...]:
    """Names of the features :func:`features` returns for this world, in column order."""
    if world.kind == "passage":
        return (
            "wall_ratio",
            "dist_start",
            "dist_goal",
            "dist_left_start",
            "dist_left_end",
            "dist_right_start",
            "dist_right_end",
        )
    names = ["dist_goal", "dist_start"]
    for j in range(world.n_walls):
        names += [
            f"wall{j}_dist_start",
            f"wall{j}_dist_middle",
            f"wall{j}_dist_end",
            f"wall{j}_min_dist",
            f"wall{j}_dist_centre",
        ]
    return tuple(names)


def _dist(points: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points - anchor[None], axis=1)


def _walls_features(world: World, points: np.ndarray) -> np.ndarray:
    span = np.linalg.norm(world.goal - world.start)
    cols = [_dist(points, world.goal) / span, _dist(points, world.start) / span]
    for j, wall in enumerate(world.walls):
        diameter = float(pdist(wall).max())
        radius = 0.5 * diameter
        centre = 0.5 * (wall[0] + wall[-1])
        cols += [
            _dist(points, wall[0]) / diameter,
            _dist(points, point_at_fraction(wall, 0.5)) / diameter,
            _dist(points, wall[-1]) / diameter,
            world.wall_nearest(points, j)[0] / radius,
            _dist(points, centre) / radius,
        ]
    return np.stack(cols, axis=1)


def _passage_features(world: World, points: np.ndarray) -> np.ndarray:
    span = np.linalg.norm(world.goal - world.start)
    d = world.wall_distances(points)
    total = d[:, 0] + d[:, 1]
    ratio = np.where(total > 0, d[:, 0] / np.where(total > 0, total, 1.0), 0.5)
    left, right = world.walls
    cols = [ratio, _dist(points, world.start) / span, _dist(points, world.goal) / span]
    cols += [_dist(points, p) / span for p in (left[0], left[-1], right[0], right[-1])]
    return np.stack(cols, axis=1)


def features(world: World, points: np.ndarray) -> np.ndarray:
    """Feature matrix ``(n, K)`` of ``points (n, 2)``; columns as :func:`feature_names`."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if world.kind == "passage":
        return _passage_features(world, points)
    return _walls_features(world, points)
