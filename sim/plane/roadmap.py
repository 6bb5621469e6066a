"""Roadmaps: PRM samples about a guidance path, grown RRT-style until start and goal connect.

States are Gaussian samples about the guidance path, some uniform samples, and samples dense about
the walls; a fraction of the samples that fall inside a wall (boundary states) is kept, as in the
paper (Fig. 2). Actions are the ``k`` nearest neighbours within ``d_max`` whose straight move does
not cross a wall; short lists are padded with the state itself. The roadmap is grown with RRT steps
(at most ``d_max`` from the nearest state of the start's component towards a sample) and connect
steps (between the nearest states of two components) until the start's strongly connected
component holds the goal and ``n_states`` states; states outside it are dropped.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

from cbnirl.sim.errors import RoadmapError
from cbnirl.sim.geometry import arc_length, nearest_on_segments
from cbnirl.sim.plane.demos import passage_reference
from cbnirl.sim.plane.features import feature_names, features
from cbnirl.sim.plane.worlds import World


@dataclass(frozen=True)
class RoadmapConfig:
    """How a roadmap is sampled. ``None`` fields take per-world defaults (:func:`resolve_config`).

    Attributes
    ----------
    n_states : target number of states (the result has at least this many).
    k : actions per state (nearest neighbours).
    d_max : longest edge.
    sigma : std of the Gaussian samples about the guidance path.
    uniform_fraction, boundary_fraction : shares of uniform and wall-boundary samples.
    boundary_sigma : std of the boundary samples about the walls.
    keep_collision : probability that a sample inside a wall is kept (a boundary state).
    batch : RRT samples per growth round (at least 10% of the current states while start and
        goal are apart).
    max_rounds : growth rounds before giving up.
    max_growth : give up once the roadmap holds ``max_growth x max(n_states, area / d_max**2)``
        states without connecting start and goal (area / d_max**2 is about the fewest states
        that can cover the world with edges of at most d_max).
    confine : keep samples between a passage's walls (default: True for passages, which the
        paper's passages are "encompassed by"; a walls world has no inside). Without it a roadmap
        also covers the outside of the passage, and a policy may walk around the walls.
    seed : random seed; the same seed gives the same roadmap.
    """

    n_states: int = 5000
    k: int = 12
    d_max: float = 2.0
    sigma: float | None = None
    uniform_fraction: float | None = None
    boundary_fraction: float = 0.15
    boundary_sigma: float = 1.0
    keep_collision: float = 0.3
    batch: int = 256
    max_rounds: int = 300
    max_growth: float = 3.0
    confine: bool | None = None
    seed: int = 0

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)


class Roadmap(NamedTuple):
    """A state-action graph over a world. Padded action slots point to the state itself."""

    states: np.ndarray  # (S, 2)
    neighbors: np.ndarray  # (S, A) int32
    features: np.ndarray  # (S, K)
    feature_names: tuple[str, ...]
    start: int
    goal: int
    collision: np.ndarray  # (S,) bool: boundary states inside a wall


def guidance_path(world: World) -> np.ndarray:
    """Start, waypoints, goal; a passage without waypoints is guided along its reference path."""
    if len(world.waypoints) == 0 and world.kind == "passage":
        return passage_reference(world)
    return world.guidance


def resolve_config(
    world: World, config: RoadmapConfig, guide: np.ndarray | None = None
) -> RoadmapConfig:
    """Fill per-world defaults: walls worlds spread wide, passages stay near their corridor.

    ``guide`` is the world's guidance path when the caller has it already (it costs a march
    along a passage).
    """
    extent = float(np.min(world.bounds[2:] - world.bounds[:2]))
    sigma, uniform = config.sigma, config.uniform_fraction
    if world.kind == "passage":
        if sigma is None:
            ref = guidance_path(world) if guide is None else guide
            sigma = 0.75 * float(np.median(world.wall_distances(ref).sum(axis=1)))
        uniform = 0.1 if uniform is None else uniform
    else:
        sigma = 0.25 * extent if sigma is None else sigma
        uniform = 0.3 if uniform is None else uniform
    confine = (world.kind == "passage") if config.confine is None else bool(config.confine)
    cfg = replace(config, sigma=sigma, uniform_fraction=uniform, confine=confine)
    _validate(cfg)
    return cfg


def _validate(cfg: RoadmapConfig) -> None:
    checks = {
        "n_states": cfg.n_states >= 2,
        "k": cfg.k >= 1,
        "d_max": cfg.d_max > 0,
        "sigma": cfg.sigma is not None and cfg.sigma > 0,
        "uniform_fraction": 0 <= cfg.uniform_fraction <= 1,
        "boundary_fraction": 0 <= cfg.boundary_fraction <= 1,
        "boundary_sigma": cfg.boundary_sigma > 0,
        "keep_collision": 0 <= cfg.keep_collision <= 1,
        "batch": cfg.batch >= 1,
        "max_rounds": cfg.max_rounds >= 1,
        "max_growth": cfg.max_growth >= 1,
    }
    for name, ok in checks.items():
        if not ok:
            value = getattr(cfg, name)
            raise RoadmapError("roadmap config", name, f"invalid value {value!r}")
    if cfg.uniform_fraction + cfg.boundary_fraction > 1:
        raise RoadmapError(
            "roadmap config", "uniform_fraction", "uniform_fraction + boundary_fraction exceeds 1"
        )


def _along(path: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points at arc-length fractions ``u`` along ``path``."""
    s = arc_length(path)
    t = u * s[-1]
    return np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], axis=1)


class _Sampler:
    """Draws states from the roadmap's sampling mixture."""

    def __init__(
        self, world: World, cfg: RoadmapConfig, rng: np.random.Generator, guide: np.ndarray
    ) -> None:
        self.world, self.cfg, self.rng, self.guide = world, cfg, rng, guide
        seg = world.segments
        self.wall_a = seg[:, 0]
        self.wall_ab = seg[:, 1] - seg[:, 0]
        length = np.linalg.norm(self.wall_ab, axis=1)
        self.wall_p = length / length.sum()

    def draw(self, n: int) -> np.ndarray:
        """``n`` raw samples inside the bounds (collision states not yet filtered)."""
        cfg, rng, lo, hi = self.cfg, self.rng, self.world.bounds[:2], self.world.bounds[2:]
        out = np.empty((0, 2))
        while len(out) < n:
            m = 2 * (n - len(out)) + 16
            kind = rng.choice(3, size=m, p=_mixture(cfg))
            pts = _along(self.guide, rng.random(m)) + rng.normal(0.0, cfg.sigma, (m, 2))
            uni = kind == 1
            pts[uni] = rng.uniform(lo, hi, (int(uni.sum()), 2))
            bnd = kind == 2
            j = rng.choice(len(self.wall_p), size=int(bnd.sum()), p=self.wall_p)
            on_wall = self.wall_a[j] + rng.random((len(j), 1)) * self.wall_ab[j]
            pts[bnd] = on_wall + rng.normal(0.0, cfg.boundary_sigma, (len(j), 2))
            ok = self.world.in_bounds(pts)
            if cfg.confine:
                # Boundary (in-wall) samples sit on the outline, so they are kept as well.
                ok &= self.world.inside_passage(pts) | self.world.in_collision(pts)
            out = np.vstack([out, pts[ok]])
        return out[:n]

    def keep(self, pts: np.ndarray) -> np.ndarray:
        """Mask of samples to keep: all free ones and a ``keep_collision`` share of the others."""
        hit = self.world.in_collision(pts)
        return ~hit | (self.rng.random(len(pts)) < self.cfg.keep_collision)


def _mixture(cfg: RoadmapConfig) -> np.ndarray:
    gauss = 1.0 - cfg.uniform_fraction - cfg.boundary_fraction
    return np.array([gauss, cfg.uniform_fraction, cfg.boundary_fraction])


def knn_actions(states: np.ndarray, world: World, k: int, d_max: float) -> np.ndarray:
    """The ``k`` nearest neighbours within ``d_max`` not across a wall, padded with the state.

    Returns
    -------
    (S, k) int32, each row sorted by distance.
    """
    n = len(states)
    own = np.arange(n)
    dist, idx = cKDTree(states).query(states, k=min(n, 3 * k + 1), distance_upper_bound=d_max)
    dist, idx = np.atleast_2d(dist), np.atleast_2d(idx)
    valid = np.isfinite(dist) & (idx != own[:, None])
    # A move that crosses a wall has both ends within d_max of it: only those rows need the test.
    near = nearest_on_segments(states, world.segments).distance < d_max
    rows, cols = np.nonzero(valid & near[:, None])
    if len(rows):
        hit = world.blocked(states[rows], states[idx[rows, cols]])
        valid[rows[hit], cols[hit]] = False
    order = np.argsort(~valid, axis=1, kind="stable")[:, :k]
    nb = np.take_along_axis(idx, order, axis=1)
    ok = np.take_along_axis(valid, order, axis=1)
    nb = np.where(ok, nb, own[:, None])
    if nb.shape[1] < k:
        nb = np.hstack([nb, np.repeat(own[:, None], k - nb.shape[1], axis=1)])
    return nb.astype(np.int32)


def strong_components(neighbors: np.ndarray) -> np.ndarray:
    """Strongly connected component label of every state of the action graph."""
    n, k = neighbors.shape
    rows = np.repeat(np.arange(n), k)
    graph = csr_matrix((np.ones(n * k), (rows, neighbors.ravel())), shape=(n, n))
    return connected_components(graph, directed=True, connection="strong")[1]


def _novel(states: np.ndarray, new: np.ndarray, d_max: float) -> np.ndarray:
    """Drop proposals within ``d_max / 20`` of an existing state or of each other.

    A gap that did not close is proposed again next round; without this, near-twins pile up
    (joined by near-zero-length actions).
    """
    radius = 0.05 * d_max
    if len(new) == 0:
        return new
    seen, _ = cKDTree(states).query(new)
    new = new[seen > radius]
    # Proposals of one batch that share a parent land close together too: keep the first.
    pairs = cKDTree(new).query_pairs(radius, output_type="ndarray")
    keep = np.ones(len(new), dtype=bool)
    keep[pairs.max(axis=1)] = False
    return new[keep]


def _connect_steps(
    states: np.ndarray, labels: np.ndarray, main: int, world: World, d_max: float
) -> np.ndarray:
    """States along the shortest unblocked gap from each other component to the main one."""
    main_idx = np.flatnonzero(labels == main)
    other = np.flatnonzero(labels != main)
    if len(other) == 0:
        return np.empty((0, 2))
    dist, j = cKDTree(states[main_idx]).query(states[other])
    best: dict[int, tuple[float, int, int]] = {}
    for o, d, m in zip(other, dist, main_idx[j], strict=True):
        lab = labels[o]
        if lab not in best or d < best[lab][0]:
            best[lab] = (d, o, m)
    new = []
    for _, o, m in best.values():
        a, b = states[o], states[m]
        if world.blocked(a[None], b[None])[0]:
            continue
        steps = int(np.ceil(np.linalg.norm(b - a) / (0.5 * d_max)))
        if steps > 1:
            t = np.linspace(0.0, 1.0, steps + 1)[1:-1, None]
            new.append(a + t * (b - a))
    return _novel(states, np.vstack(new), d_max) if new else np.empty((0, 2))


def _rrt_steps(
    states: np.ndarray,
    main_mask: np.ndarray,
    sampler: _Sampler,
    cfg: RoadmapConfig,
    n: int,
) -> np.ndarray:
    """``n`` RRT extensions from the main component towards fresh samples."""
    targets = sampler.draw(n)
    main_idx = np.flatnonzero(main_mask)
    _, j = cKDTree(states[main_idx]).query(targets)
    near = states[main_idx[j]]
    gap = targets - near
    length = np.linalg.norm(gap, axis=1, keepdims=True)
    step = np.minimum(length, 0.9 * cfg.d_max) / np.maximum(length, 1e-12)
    new = near + step * gap
    ok = ~sampler.world.blocked(near, new) & sampler.keep(new) & (length[:, 0] > 1e-9)
    return _novel(states, new[ok], cfg.d_max)


def _initial_pool(sampler: _Sampler, n: int) -> np.ndarray:
    """``n`` kept samples. Topping up after the collision filter matters where most samples lie
    near walls (a passage): otherwise RRT rounds, each a full neighbour search, fill the gap."""
    pool = np.empty((0, 2))
    while len(pool) < n:
        more = sampler.draw(n - len(pool))
        pool = np.vstack([pool, more[sampler.keep(more)]])
    return pool[:n]


def _fresh(states: np.ndarray, sampler: _Sampler, n: int) -> np.ndarray:
    """``n`` kept samples, each farther than the near-twin radius from every other state."""
    new = np.empty((0, 2))
    for _ in range(20):  # dense roadmaps reject many draws as near-twins; bounded all the same
        more = _novel(
            np.vstack([states, new]), _initial_pool(sampler, n - len(new)), sampler.cfg.d_max
        )
        new = np.vstack([new, more])
        if len(new) >= n:
            break
    return new


def build_roadmap(
    world: World, config: RoadmapConfig | None = None, progress: bool = True
) -> Roadmap:
    """Sample a connected roadmap over ``world``; state 0 is the start and state 1 the goal.

    Raises
    ------
    RoadmapError
        If start and goal are still apart after ``max_rounds`` growth rounds or
        ``max_growth x n_states`` states.
    """
    guide = guidance_path(world)
    cfg = resolve_config(world, config or RoadmapConfig(), guide)
    rng = np.random.default_rng(cfg.seed)
    sampler = _Sampler(world, cfg, rng, guide)
    states = np.vstack([world.start, world.goal, _initial_pool(sampler, int(0.85 * cfg.n_states))])
    area = float(np.prod(world.bounds[2:] - world.bounds[:2]))
    budget = cfg.max_growth * max(cfg.n_states, area / cfg.d_max**2)
    bar = tqdm(total=cfg.n_states, desc="roadmap", unit="state", disable=not progress, leave=False)
    try:
        for _ in range(cfg.max_rounds):
            nb = knn_actions(states, world, cfg.k, cfg.d_max)
            labels = strong_components(nb)
            main = labels == labels[0]
            bar.n = min(int(main.sum()), cfg.n_states)
            bar.refresh()
            if main[1] and main.sum() >= cfg.n_states:
                pruned = _prune(states, main, world, cfg)
                if pruned is not None and len(pruned[0]) >= cfg.n_states:
                    return _finish(world, *pruned)
            if not main[1] and len(states) >= budget:
                break
            grow = [_connect_steps(states, labels, labels[0], world, cfg.d_max)]
            missing = cfg.n_states - int(main.sum())
            if not main[1]:
                n = max(cfg.batch, len(states) // 10)
                grow.append(_rrt_steps(states, main, sampler, cfg, n))
            elif missing > 0:
                # Connected but short: fresh samples from the same mixture land in the dense
                # main component; one round instead of many small RRT rounds, each of which
                # redoes the neighbour search over every state.
                # Scaled by the share of states outside the main component (in-wall boundary
                # states mostly), which fresh samples bring along in the same proportion.
                share = len(states) / max(int(main.sum()), 1)
                grow.append(_fresh(states, sampler, int(1.02 * missing * share) + 8))
            states = np.vstack([states, *grow])
    finally:
        bar.close()
    raise RoadmapError(
        world.source,
        "start/goal",
        f"start and goal could not be connected ({len(states)} states sampled; is the goal "
        "walled off? try more states, a larger d_max or waypoints)",
    )


def _prune(
    states: np.ndarray, main: np.ndarray, world: World, cfg: RoadmapConfig
) -> tuple[np.ndarray, np.ndarray] | None:
    """Drop states outside the start's component until the kept graph is strongly connected."""
    for _ in range(10):
        states = states[main]
        nb = knn_actions(states, world, cfg.k, cfg.d_max)
        labels = strong_components(nb)
        main = labels == labels[0]
        if not main[1]:
            return None
        if main.all():
            return states, nb
    return None


def _finish(world: World, states: np.ndarray, nb: np.ndarray) -> Roadmap:
    return Roadmap(
        states=states,
        neighbors=nb,
        features=features(world, states),
        feature_names=feature_names(world),
        start=0,
        goal=1,
        collision=world.in_collision(states),
    )
