"""A collision-free joint path between two arm configurations that a straight joint line cannot
give: the initial guess of an SQP leg that must change the arm's IK branch (turn the base half a
turn, fold the elbow over) next to the pipe.

Random initial poses near a pipe's opening are often reachable only on an IK branch far from the
home posture. On that branch the learned band cannot be followed (the links sweep through the
pipe or the table); the home branch's configuration at the opening is clear, but the straight
joint line to it passes through the pipe, and the SQP, a local method, does not find its way
round from there.

RRT-Connect (Kuffner and LaValle, 2000): two trees, from either end, each extended towards a
random configuration and the other greedily towards it, until they meet; then random
shortcuts. Joints that turn a full turn are angles: distances and steps take them the short way
round. Written here because OMPL, the usual library, is not in this stack's lock file. A
roadmap (PRM) does not suit this space: free configurations lie far apart in six joints, so
edges from a start by the pipe collide.
"""

from __future__ import annotations

import numpy as np

from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.arm.ur5e import PERIODIC_JOINTS, UR5E_LIMITS

TAU = 2 * np.pi
# Joints whose range is wider than a full turn: periodic for distances and steps.
PERIODIC = np.array(PERIODIC_JOINTS)
EDGE_STEP = 0.05  # rad: the largest joint move between checked configurations of a segment
_LOWER, _UPPER = np.array(UR5E_LIMITS).T  # the joint limits
_LO = np.where(PERIODIC, -np.pi, _LOWER)  # where random configurations are drawn
_HI = np.where(PERIODIC, np.pi, _UPPER)


def wrapped_delta(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b - a`` with periodic joints taken the short way round (their part in ``[-pi, pi)``)."""
    d = np.asarray(b, float) - np.asarray(a, float)
    return np.where(PERIODIC, np.remainder(d + np.pi, TAU) - np.pi, d)


def nearest_turn(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q (6,)`` with each periodic joint moved by whole turns to the equivalent angle nearest
    ``ref``'s, inside its limits: the same arm, reached from ``ref`` without a needless turn
    (which can sweep the ring through the pipe)."""
    q = np.array(q, float)
    for j in np.flatnonzero(PERIODIC):
        k = np.round((ref[j] - q[j]) / TAU)
        for shift in (k, k - np.sign(k)):
            cand = q[j] + TAU * shift
            if _LOWER[j] <= cand <= _UPPER[j]:
                q[j] = cand
                break
    return q


def segment_free(scene: ArmScene, a: np.ndarray, b: np.ndarray, step: float = EDGE_STEP) -> bool:
    """Is the joint segment from ``a`` to ``b`` (the short way round) free of contact, checked
    every ``step`` rad of the largest joint move, ``b`` included and ``a`` not?"""
    d = wrapped_delta(a, b)
    n = max(1, int(np.ceil(np.abs(d).max() / step)))
    return not any(scene.in_collision(a + t * d) for t in np.arange(1, n + 1) / n)


class _Tree:
    """One RRT: configurations (as reached, unwrapped from the root) and their parents."""

    def __init__(self, root: np.ndarray, size: int) -> None:
        self.q = np.empty((size, 6))
        self.q[0] = root
        self.parent = np.full(size, -1)
        self.n = 1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.abs(wrapped_delta(self.q[: self.n], q)).max(axis=1)))

    def add(self, q: np.ndarray, parent: int) -> int:
        self.q[self.n], self.parent[self.n] = q, parent
        self.n += 1
        return self.n - 1

    def branch(self, i: int) -> np.ndarray:
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return self.q[out]  # from node i back to the root


def _extend(scene, tree: _Tree, target: np.ndarray, step: float, greedy: bool) -> tuple[int, bool]:
    """Grow ``tree`` from its nearest node towards ``target`` by ``step`` (``greedy``: until it
    is reached or blocked). Returns the last node added (or the nearest) and whether it reached."""
    i = tree.nearest(target)
    while tree.n < len(tree.q):
        d = wrapped_delta(tree.q[i], target)
        far = np.abs(d).max()
        new = tree.q[i] + (d if far <= step else d * (step / far))
        if (new < _LOWER).any() or (new > _UPPER).any():
            return i, False
        if not segment_free(scene, tree.q[i], new):
            return i, False
        i = tree.add(new, i)
        if far <= step:
            return i, True
        if not greedy:
            return i, False
    return i, False


def shortcut(scene: ArmScene, path: np.ndarray, rng: np.random.Generator, tries: int = 100):
    """``path`` with random pairs of its configurations joined straight where that is free."""
    path = list(path)
    for _ in range(tries):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i < 2:
            continue
        if segment_free(scene, path[i], path[j]):
            path = path[: i + 1] + path[j:]
    return np.asarray(path)


def connect(
    scene: ArmScene,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    seed: int,
    step: float = 0.3,
    max_nodes: int = 3000,
) -> np.ndarray | None:
    """A collision-free joint path ``(m, 6)`` from ``q_start`` to ``q_goal``, shortcut, or None
    where the trees have not met within ``max_nodes`` configurations each (or the path would
    leave a joint's limits). Periodic joints are unwrapped from ``q_start``: the path ends at
    ``q_goal`` up to whole turns of those joints.

    Parameters
    ----------
    scene : ArmScene
        Its pipe and table, and the arm's own links, are what the path must not touch.
    q_start, q_goal : array (6,)
        Collision-free configurations.
    seed : int
        Seed of the random configurations (the same seed, the same path).
    step : float
        rad: the largest joint move of one extension.
    max_nodes : int
        Size limit of each tree.
    """
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    if scene.in_collision(q_start) or scene.in_collision(q_goal):
        return None
    rng = np.random.default_rng(seed)
    trees = (_Tree(q_start, max_nodes), _Tree(q_goal, max_nodes))
    for it in range(2 * max_nodes):
        a, b = trees[it % 2], trees[1 - it % 2]
        target = rng.uniform(_LO, _HI)
        i, _ = _extend(scene, a, target, step, greedy=False)
        j, met = _extend(scene, b, a.q[i], step, greedy=True)
        if met:
            ends = (a.branch(i), b.branch(j)) if it % 2 == 0 else (b.branch(j), a.branch(i))
            path = np.vstack([ends[0][::-1], ends[1][1:]])  # start tree root ... goal tree root
            return _unwrapped(shortcut(scene, path, rng), q_start)
        if a.n >= max_nodes or b.n >= max_nodes:
            break
    return None


def _unwrapped(path: np.ndarray, q_start: np.ndarray) -> np.ndarray | None:
    out = q_start + np.vstack([np.zeros(6), np.cumsum(wrapped_delta(path[:-1], path[1:]), 0)])
    if (out < _LOWER - 1e-9).any() or (out > _UPPER + 1e-9).any():
        return None
    return out
