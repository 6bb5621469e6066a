"""From a world and a demonstration to the model's :class:`~cbnirl.models.problem.Problem`.

This is the one place where the physical layer (``cbnirl.sim``) meets the math (``cbnirl.models``):
roadmap, projection, candidate constraint features and the feature-mean grid F.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from cbnirl.models.constraints import feature_grid, select_candidate_features
from cbnirl.models.errors import ModelInputError
from cbnirl.models.mdp import constraint_mask
from cbnirl.models.problem import Problem, validate_problem
from cbnirl.sim.geometry import arc_length, resample_path
from cbnirl.sim.plane.demos import expert_demo
from cbnirl.sim.plane.projection import Demonstration, project_demo
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig, build_roadmap, resolve_config
from cbnirl.sim.plane.worlds import World


@dataclass(frozen=True)
class ProblemConfig:
    """Everything that turns a world and a demonstration into a :class:`Problem`.

    Attributes
    ----------
    roadmap : roadmap sampling (its seed is the problem's seed).
    projection_weight : the paper's gamma of the projection cost (1: shortest path only).
    gamma : MDP discount.
    p_success : probability that an action reaches its intended neighbour (1: deterministic,
        as in the authors' 2D runs; e.g. 0.85 for their stochastic model).
    window, threshold, min_fraction : candidate constraint features are those whose 2 std over a
        sliding window of ``window`` points of the continuous demonstration (resampled at the
        roadmap's median edge length) is below ``threshold`` in at least ``min_fraction`` of the
        windows.
    zeta : constraint tolerance |f - f_hat| <= zeta (separate from ``threshold``, unlike the
        authors' code). A number, or ``"auto"``: per feature, the larger of ``zeta_min`` and twice
        the std of the projection's feature residual (projected state minus its reference point on
        the demonstration), so bands are as loose as the roadmap's resolution needs and no looser.
    zeta_min : the floor of ``"auto"``.
    grid_size : M, the number of constraint means in F.
    grid_method : ``"even"`` (feature vectors at M evenly spaced observations) or ``"kmeans"``.
    features : feature names to use as candidates instead of the automatic selection.
    """

    roadmap: RoadmapConfig = field(default_factory=RoadmapConfig)
    projection_weight: float = 0.3
    gamma: float = 0.95
    p_success: float = 1.0
    window: int = 5
    threshold: float = 0.02
    min_fraction: float = 0.25
    zeta: float | str = "auto"
    zeta_min: float = 0.05
    grid_size: int = 10
    grid_method: str = "even"
    features: tuple[str, ...] | None = None

    @property
    def seed(self) -> int:
        """The seed of everything random in the problem (roadmap sampling, k-means)."""
        return self.roadmap.seed

    def to_dict(self) -> dict:
        """Plain-dict form for result files."""
        return asdict(self)


class Prepared(NamedTuple):
    """A world with its roadmap, projected demonstration and the resulting problem."""

    world: World
    roadmap: Roadmap
    demo: Demonstration
    problem: Problem
    config: ProblemConfig
    seconds: dict[str, float]
    bands: dict


def _demo_features(
    world: World, roadmap: Roadmap, demo: Demonstration, cfg: ProblemConfig
) -> tuple[np.ndarray, ...]:
    """Features of the continuous demonstration, resampled every ``d_max / 2``, and of the
    reference point of each visited state."""
    length = arc_length(demo.path)
    # Windows are measured in world units (half an edge length each), not in demo samples, so
    # the selection does not depend on how densely the demonstration was recorded.
    n = max(2 * cfg.window, int(length[-1] / (0.5 * cfg.roadmap.d_max)) + 1)
    along = world.features(resample_path(demo.path, n))  # any world (cbnirl.sim.registry)
    ref_points = np.stack(
        [np.interp(demo.reference, length, demo.path[:, j]) for j in range(demo.path.shape[1])],
        axis=1,
    )
    return along, world.features(ref_points)


ZETA_SCALES = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)


BAND_GAP = 3


def _stretch(inside: np.ndarray, i0: int) -> tuple[int, int]:
    """First and last in-band index of the run through ``i0``, bridging short gaps."""
    idx = np.flatnonzero(inside)
    breaks = np.flatnonzero(np.diff(idx) > BAND_GAP + 1)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(idx) - 1]])
    run = int(np.searchsorted(ends, np.searchsorted(idx, i0)))
    return int(idx[starts[run]]), int(idx[ends[run]])


def band_linked(problem: Problem, visited: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """For each grid point of F: does its constraint band link the demonstration's stretch in it?

    The stretch is the run of visited states inside the band around the visited state whose
    features are nearest the grid point, bridging gaps of up to ``BAND_GAP`` states outside it
    (single projection outliers); it is linked when every in-band state of the stretch can be
    reached from its first through band states only.
    """
    cand, grid, nb = problem.candidate_features, problem.feature_grid, problem.neighbors
    out = np.zeros(len(grid), dtype=bool)
    src = np.repeat(np.arange(len(nb)), nb.shape[1])
    dst = nb.ravel()
    for m, centre in enumerate(grid):
        mask = constraint_mask(problem.features, cand, centre, zeta)
        inside = mask[visited]
        i0 = int(np.argmin(np.abs(problem.features[visited][:, cand] - centre).max(axis=1)))
        if not inside[i0]:
            continue
        lo, hi = _stretch(inside, i0)
        keep = mask[dst] & (src != dst)
        graph = csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(len(nb),) * 2)
        reach = breadth_first_order(graph, int(visited[lo]), return_predecessors=False)
        members = visited[lo : hi + 1][inside[lo : hi + 1]]
        out[m] = bool(np.isin(members, reach).all())
    return out


def _zeta_auto(
    problem: Problem, visited: np.ndarray, residual: np.ndarray, cfg: ProblemConfig
) -> tuple[np.ndarray, dict]:
    """The tightest tolerance (base x scale) at which every band of the demonstration is linked."""
    base = np.maximum(cfg.zeta_min, 2.0 * residual.std(axis=0))
    best = None
    for scale in ZETA_SCALES:
        linked = band_linked(problem, visited, base * scale)
        if best is None or linked.sum() > best[1].sum():
            best = (scale, linked)
        if linked.all():
            break
    scale, linked = best
    return base * scale, {"zeta_scale": scale, "bands_linked": linked.tolist()}


def _zeta(cfg: ProblemConfig, problem: Problem, visited: np.ndarray, residual: np.ndarray):
    if len(problem.candidate_features) == 0:
        return np.zeros(0), {"zeta_scale": None, "bands_linked": []}
    if cfg.zeta == "auto":
        return _zeta_auto(problem, visited, residual, cfg)
    if isinstance(cfg.zeta, str) or not cfg.zeta > 0:
        raise ModelInputError(f"zeta: expected a positive number or 'auto', got {cfg.zeta!r}")
    zeta = np.full(residual.shape[1], float(cfg.zeta))
    return zeta, {"zeta_scale": None, "bands_linked": band_linked(problem, visited, zeta).tolist()}


def _candidates(
    names: tuple[str, ...], demo_features: np.ndarray, cfg: ProblemConfig
) -> np.ndarray:
    if cfg.features is None:
        return select_candidate_features(demo_features, cfg.window, cfg.threshold, cfg.min_fraction)
    unknown = [f for f in cfg.features if f not in names]
    if unknown:
        raise ModelInputError(
            f"features: unknown feature(s) {unknown}; this world has {', '.join(names)}"
        )
    return np.asarray([names.index(f) for f in cfg.features], dtype=np.int32)


def make_problem(
    world: World, roadmap: Roadmap, demo: Demonstration, cfg: ProblemConfig
) -> tuple[Problem, dict]:
    """Assemble and validate the :class:`Problem` of a projected demonstration.

    Returns the problem and facts about its constraint bands (``zeta_scale``, ``bands_linked``).
    """
    if len(demo.states) == 0:
        raise ModelInputError(
            "demo: the demonstration projects onto a single roadmap state, so it has no "
            "observations (state-action pairs); give a longer demonstration"
        )
    along, at_reference = _demo_features(world, roadmap, demo, cfg)
    obs_features = roadmap.features[demo.visited]
    cand = _candidates(roadmap.feature_names, along, cfg)
    selected = obs_features[:, cand]
    if len(cand):
        grid = feature_grid(selected, min(cfg.grid_size, len(selected)), cfg.grid_method, cfg.seed)
    else:
        grid = np.zeros((0, 0))
    # Candidate subgoals: every visited state, in order, the last one (no action) included, so
    # the final partition can end where the demonstration does.
    _, first = np.unique(demo.visited, return_index=True)
    problem = Problem(
        states=roadmap.states,
        neighbors=roadmap.neighbors,
        features=roadmap.features,
        feature_names=roadmap.feature_names,
        start=roadmap.start,
        goal=roadmap.goal,
        obs_states=demo.states,
        obs_actions=demo.actions,
        subgoals=demo.visited[np.sort(first)].astype(np.int32),
        candidate_features=cand,
        feature_grid=grid,
        zeta=np.ones(len(cand)),
        gamma=cfg.gamma,
        p_success=cfg.p_success,
    )
    zeta, info = _zeta(cfg, problem, demo.visited, (obs_features - at_reference)[:, cand])
    problem = problem._replace(zeta=zeta)
    validate_problem(problem)
    return problem, info


def prepare_with(
    world,
    cfg: ProblemConfig,
    build,
    expert,
    demo_path: np.ndarray | None,
    progress: bool,
    free_only: bool = False,
) -> Prepared:
    """Roadmap (``build(world, cfg.roadmap, progress=...)``), projection of the demonstration
    (``expert(world)`` if none is given; onto collision-free states only with ``free_only``) and
    the problem: the steps every kind of world shares, timed."""
    seconds = {}
    t0 = time.perf_counter()
    roadmap = build(world, cfg.roadmap, progress=progress)
    seconds["roadmap"] = time.perf_counter() - t0
    path = expert(world) if demo_path is None else np.asarray(demo_path, dtype=float)
    t0 = time.perf_counter()
    allowed = ~roadmap.collision if free_only else None
    demo = project_demo(roadmap, path, weight=cfg.projection_weight, source="demo", allowed=allowed)
    seconds["projection"] = time.perf_counter() - t0
    problem, bands = make_problem(world, roadmap, demo, cfg)
    return Prepared(world, roadmap, demo, problem, cfg, seconds, bands)


def prepare(
    world: World,
    demo_path: np.ndarray | None = None,
    config: ProblemConfig | None = None,
    progress: bool = True,
) -> Prepared:
    """Build roadmap, projection and problem; the world's own expert is used if no demo is given."""
    cfg = config or ProblemConfig()
    cfg = dataclasses.replace(cfg, roadmap=resolve_config(world, cfg.roadmap))
    return prepare_with(world, cfg, build_roadmap, expert_demo, demo_path, progress)
