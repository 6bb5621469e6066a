"""Random initial screwdriver poses for testing a learned insertion (as the clamp task's Table 1
draws 100 initial poses; here for the tool alone, without the arm).

A pose is drawn uniformly: the tip in a box over the board, in the board's frame (the board's
extent plus ``margin`` on every side, ``heights`` above its top surface), and the axis uniformly
on the spherical cap of half-angle ``cone`` about ``-normal`` (the tool facing the board, as a
hand holds a screwdriver over it). It is kept when the shaft touches nothing (MuJoCo).
"""

from __future__ import annotations

import math

import numpy as np

from cbnirl.sim.peg.world import PegWorld
from cbnirl.sim.tool.space import embed

MARGIN = 0.05  # metres past the board's edges
HEIGHTS = (0.03, 0.20)  # metres above the top surface
CONE = math.radians(60.0)  # half-angle of the axis cone about -normal


def _draw(world: PegWorld, n: int, rng, margin: float, heights, cone: float) -> np.ndarray:
    b = world.board
    half = 0.5 * np.array([b.width, b.height]) + margin
    xy = rng.uniform(-half, half, (n, 2))
    z = 0.5 * b.thickness + rng.uniform(*heights, n)
    tips = b.to_world(np.column_stack([xy, z]))
    cos = rng.uniform(math.cos(cone), 1.0, n)  # uniform on the cap: cos(polar) is uniform
    sin, az = np.sqrt(1.0 - cos**2), rng.uniform(0.0, 2 * math.pi, n)
    local = np.column_stack([sin * np.cos(az), sin * np.sin(az), -cos])
    return embed(tips, local @ b.rotation.T, world.weight)


def sample_peg_poses(
    world: PegWorld,
    n: int,
    seed: int,
    margin: float = MARGIN,
    heights: tuple[float, float] = HEIGHTS,
    cone: float = CONE,
    max_draws: int = 20,
) -> np.ndarray:
    """``n`` collision-free initial tool poses ``(n, 6)`` over ``world``'s board.

    Parameters
    ----------
    world : PegWorld
    n : int
        How many poses.
    seed : int
        Seed of the draws: the same seed gives the same poses.
    margin, heights, cone
        The box of tips (metres past the board's edges; range of heights above its top
        surface) and the half-angle (radians) of the axis cone about ``-normal``.
    max_draws : int
        Give up after ``max_draws x n`` candidates.

    Raises
    ------
    ValueError
        On a bad range, or if fewer than ``n`` poses are collision-free within the draws.
    """
    if not 0 < heights[0] < heights[1] or not 0 < cone <= math.pi / 2 or margin < 0:
        raise ValueError(
            f"expected 0 < heights[0] < heights[1], 0 < cone <= pi/2 and margin >= 0; got "
            f"heights={heights}, cone={cone}, margin={margin}"
        )
    rng = np.random.default_rng(seed)
    kept, drawn = [], 0
    while sum(len(k) for k in kept) < n and drawn < max_draws * n:
        batch = _draw(world, max(2 * n, 8), rng, margin, heights, cone)
        drawn += len(batch)
        kept.append(batch[~world.in_collision(batch)])
    out = np.vstack(kept)[:n] if kept else np.zeros((0, 6))
    if len(out) < n:
        raise ValueError(f"{world.name}: only {len(out)} of {n} initial poses are collision-free")
    return out
