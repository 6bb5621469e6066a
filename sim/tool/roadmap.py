"""Roadmaps in the 5D tool-pose space about a tool-pose world's guidance path (a pipe world or a
pegboard world: :class:`~cbnirl.sim.tool.world.ToolWorld`).

States are pose vectors (:mod:`cbnirl.sim.tool.space`) drawn from a mixture:

* *tube* samples along the pipe: a point of the centre line (from just before the opening to
  the far end), a Gaussian radial offset and an axis tilted from the local tangent by a Gaussian
  angle. They keep a co-axial band about as wide as their spread (``2 tube_sigma``,
  ``tube_angle``) connected; a much narrower band (e.g. 0.08 rad) is not, at k = 12, and
  prediction widens it (tested);
* *guidance* samples: Gaussian about the guidance path (start, centre-line points), position and
  axis perturbed, which cover the approach;
* a few *uniform* samples in the guidance path's bounding box (padded), with random axes.

The guidance path itself, every half edge, is part of the roadmap, so start and goal are linked
from the first round. Samples where the clamp touches the pipe are kept with probability
``keep_collision`` (boundary states: collision is a feature to learn, not a hard rule; paper
Sec. 3). Actions are the ``k`` nearest states within ``d_max`` in the pose metric, padded with
the state itself; states outside the start's strongly connected component are dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

from cbnirl.sim.errors import RoadmapError
from cbnirl.sim.geometry import arc_length, resample_path
from cbnirl.sim.tool.centerline import TOOL_FEATURES
from cbnirl.sim.tool.space import embed, split, unit
from cbnirl.sim.tool.world import ToolWorld


@dataclass(frozen=True)
class ToolRoadmapConfig:
    """How a tool-pose roadmap is sampled.

    Attributes
    ----------
    n_states : target number of states.
    k : actions per state.
    d_max : longest edge, in the pose metric (metres; an axis tilt counts ``weight`` per rad).
    tube_fraction, uniform_fraction : shares of tube and uniform samples (the rest: guidance).
    tube_sigma : radial std (m) of the tube samples about the centre line.
    tube_angle : std (rad) of their axis tilt from the centre line's tangent.
    guide_sigma, guide_angle : position (m) and axis (rad) std of the guidance samples.
    padding : margin (m) of the uniform samples' box about the guidance path.
    keep_collision : probability that a sample in collision is kept (a boundary state).
    max_rounds : top-up rounds before giving up.
    seed : random seed; the same seed gives the same roadmap.
    """

    n_states: int = 5000
    k: int = 12
    d_max: float = 0.04
    tube_fraction: float = 0.5
    uniform_fraction: float = 0.05
    tube_sigma: float = 0.01
    tube_angle: float = 0.15
    guide_sigma: float = 0.03
    guide_angle: float = 0.3
    padding: float = 0.08
    keep_collision: float = 0.3
    max_rounds: int = 20
    seed: int = 0

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)

    def validate(self) -> None:
        """Raise :class:`RoadmapError` naming the first invalid field."""
        checks = {
            "n_states": self.n_states >= 2,
            "k": self.k >= 1,
            "d_max": self.d_max > 0,
            "tube_fraction": 0 <= self.tube_fraction <= 1,
            "uniform_fraction": 0 <= self.uniform_fraction <= 1 - self.tube_fraction,
            "tube_sigma": self.tube_sigma > 0,
            "tube_angle": self.tube_angle > 0,
            "guide_sigma": self.guide_sigma > 0,
            "guide_angle": self.guide_angle > 0,
            "padding": self.padding >= 0,
            "keep_collision": 0 <= self.keep_collision <= 1,
            "max_rounds": self.max_rounds >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise RoadmapError("roadmap config", name, f"invalid value {getattr(self, name)!r}")


class ToolRoadmap(NamedTuple):
    """A state-action graph over tool poses; the fields of
    :class:`~cbnirl.sim.plane.roadmap.Roadmap`."""

    states: np.ndarray  # (S, 6) pose vectors
    neighbors: np.ndarray  # (S, A) int32
    features: np.ndarray  # (S, 5)
    feature_names: tuple[str, ...]
    start: int
    goal: int
    collision: np.ndarray  # (S,) bool


# What builds a roadmap, called as build_tool_roadmap is: (world, config, progress=...). The
# replay and Dijkstra take one, so a cache of roadmaps shared between plans can pass its own.
RoadmapBuilder = Callable[..., ToolRoadmap]


def _normal_offsets(t: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian vectors ``(n, 3)`` in the planes normal to the unit rows of ``t``."""
    v = rng.normal(0.0, sigma, t.shape)
    return v - np.einsum("ij,ij->i", v, t)[:, None] * t


def _along_line(world: ToolWorld, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre-line points and tangents at arc lengths ``s`` (extended straight past the ends)."""
    line, tang = world.pipe.centerline, world.tangents
    arc = arc_length(line)
    inside = np.clip(s, 0.0, arc[-1])
    c = np.stack([np.interp(inside, arc, line[:, j]) for j in range(3)], axis=1)
    t = unit(np.stack([np.interp(inside, arc, tang[:, j]) for j in range(3)], axis=1))
    c = c + (s - inside)[:, None] * t
    return c, t


def _tube(world: ToolWorld, cfg: ToolRoadmapConfig, rng, n: int) -> np.ndarray:
    length = world.pipe.length
    s = rng.uniform(-0.1 * length, length, n)
    c, t = _along_line(world, s)
    p = c + _normal_offsets(t, cfg.tube_sigma, rng)
    u = t + _normal_offsets(t, cfg.tube_angle, rng)
    return embed(p, u, world.weight)


def _guided(world: ToolWorld, cfg: ToolRoadmapConfig, rng, n: int) -> np.ndarray:
    guide = world.guidance
    arc = arc_length(guide)
    at = rng.uniform(0.0, arc[-1], n)
    base = np.stack([np.interp(at, arc, guide[:, j]) for j in range(6)], axis=1)
    p, u = split(base, world.weight)
    p = p + rng.normal(0.0, cfg.guide_sigma, p.shape)
    u = u + rng.normal(0.0, cfg.guide_angle, u.shape)
    return embed(p, u, world.weight)


def _uniform(world: ToolWorld, cfg: ToolRoadmapConfig, rng, n: int) -> np.ndarray:
    pts = split(world.guidance, world.weight)[0]
    lo, hi = pts.min(axis=0) - cfg.padding, pts.max(axis=0) + cfg.padding
    return embed(rng.uniform(lo, hi, (n, 3)), rng.normal(size=(n, 3)), world.weight)


def draw_samples(world: ToolWorld, cfg: ToolRoadmapConfig, rng, n: int) -> np.ndarray:
    """``n`` raw samples of the mixture (collision not yet filtered), ``(n, 6)``."""
    kind = rng.choice(3, size=n, p=_mixture(cfg))
    out = np.empty((n, 6))
    for j, draw in enumerate((_tube, _guided, _uniform)):
        sel = kind == j
        out[sel] = draw(world, cfg, rng, int(sel.sum()))
    return out


def _mixture(cfg: ToolRoadmapConfig) -> np.ndarray:
    return np.array(
        [cfg.tube_fraction, 1 - cfg.tube_fraction - cfg.uniform_fraction, cfg.uniform_fraction]
    )


def _kept(world: ToolWorld, cfg: ToolRoadmapConfig, rng, n: int) -> tuple[np.ndarray, ...]:
    """``n`` samples after the collision filter, with their collision flags."""
    states, hits = [], []
    total = 0
    while total < n:
        raw = draw_samples(world, cfg, rng, int(1.3 * (n - total)) + 8)
        hit = world.in_collision(raw)
        keep = ~hit | (rng.random(len(raw)) < cfg.keep_collision)
        states.append(raw[keep])
        hits.append(hit[keep])
        total += int(keep.sum())
    return np.vstack(states)[:n], np.concatenate(hits)[:n]


def knn_graph(states: np.ndarray, k: int, d_max: float) -> np.ndarray:
    """``(S, k)`` int32: the ``k`` nearest other states within ``d_max``, padded with the state."""
    n = len(states)
    own = np.arange(n)
    dist, idx = cKDTree(states).query(states, k=min(n, k + 1), distance_upper_bound=d_max)
    dist, idx = np.atleast_2d(dist)[:, 1:], np.atleast_2d(idx)[:, 1:]
    ok = np.isfinite(dist) & (idx != own[:, None]) & (idx < n)
    nb = np.where(ok, idx, own[:, None])
    if nb.shape[1] < k:
        nb = np.hstack([nb, np.repeat(own[:, None], k - nb.shape[1], axis=1)])
    return nb.astype(np.int32)


def _start_component(nb: np.ndarray) -> np.ndarray:
    n, k = nb.shape
    graph = csr_matrix((np.ones(n * k), (np.repeat(np.arange(n), k), nb.ravel())), shape=(n, n))
    labels = connected_components(graph, directed=True, connection="strong")[1]
    return labels == labels[0]


def guidance_chain(world: ToolWorld, d_max: float) -> np.ndarray:
    """The guidance path resampled every ``d_max / 2`` (start first, goal last)."""
    guide = world.guidance
    n = max(2, int(np.ceil(arc_length(guide)[-1] / (0.5 * d_max))) + 1)
    pts = resample_path(guide, n)
    p, u = split(pts, world.weight)
    return embed(p, u, world.weight)


def build_tool_roadmap(
    world: ToolWorld, config: ToolRoadmapConfig | None = None, progress: bool = True
) -> ToolRoadmap:
    """Sample a strongly connected tool-pose roadmap; state 0 is the start, state 1 the goal.

    Raises
    ------
    RoadmapError
        If start and goal are still apart after ``max_rounds`` top-up rounds.
    """
    cfg = config or ToolRoadmapConfig()
    cfg.validate()
    rng = np.random.default_rng(cfg.seed)
    chain = guidance_chain(world, cfg.d_max)[1:-1]
    fixed = np.vstack([world.start, world.goal, chain])
    states = fixed
    hits = world.in_collision(fixed)
    bar = tqdm(total=cfg.n_states, desc="tool roadmap", unit="state", disable=not progress)
    main_ok = True
    try:
        for _ in range(cfg.max_rounds):
            # While start and goal are apart, top up by a quarter all the same.
            missing = cfg.n_states - len(states) if main_ok else max(cfg.n_states // 4, 64)
            if missing > 0:
                new, new_hit = _kept(world, cfg, rng, missing + max(8, missing // 20))
                states, hits = np.vstack([states, new]), np.concatenate([hits, new_hit])
            nb = knn_graph(states, cfg.k, cfg.d_max)
            main = _start_component(nb)
            bar.n = min(int(main.sum()), cfg.n_states)
            bar.refresh()
            if main[1] and main.sum() >= cfg.n_states:
                return _finish(world, states, hits, main, cfg)
            main_ok = bool(main[1])
            if main_ok:
                states, hits = states[main], hits[main]
    finally:
        bar.close()
    raise RoadmapError(
        world.source,
        "start/goal",
        f"start and goal of the tool-pose roadmap could not be connected in {cfg.max_rounds} "
        "rounds (try more states or a larger d_max)",
    )


def _finish(world, states, hits, main, cfg) -> ToolRoadmap:
    """Keep the start's component; repeat until what is kept is strongly connected."""
    for _ in range(10):
        states, hits = states[main], hits[main]
        nb = knn_graph(states, cfg.k, cfg.d_max)
        main = _start_component(nb)
        if main.all():
            break
    else:
        raise RoadmapError(world.source, "start/goal", "roadmap pruning did not converge")
    return ToolRoadmap(
        states=states,
        neighbors=nb,
        features=world.features(states, collision=hits),
        feature_names=TOOL_FEATURES,
        start=0,
        goal=1,
        collision=hits,
    )
