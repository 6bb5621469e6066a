"""Projecting a continuous demonstration onto a roadmap (the paper's modified Dijkstra).

The paper moves from node ``s_c`` to ``s_k`` at cost ``gamma d(s_c, s_k) + (1 - gamma) d(s_k, s_t)``
with ``s_t`` a reference state on the demonstration, set by grid search. We make the reference part
of the search instead: Dijkstra runs over pairs (roadmap state, demonstration index) inside a
corridor of radius ``radius`` about the demonstration, and the index may only advance. The result
is the cheapest path under the paper's cost over *every* monotone choice of reference states, so it
keeps the demonstration's order by construction.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from cbnirl.sim.errors import RoadmapError
from cbnirl.sim.geometry import arc_length, resample_path
from cbnirl.sim.plane.roadmap import Roadmap


class Demonstration(NamedTuple):
    """A demonstration and its projection: the observations ``(s_i, a_i)``."""

    path: np.ndarray  # (T, d) the continuous demonstration (as given)
    states: np.ndarray  # (N,) int32 observed roadmap states s_i
    actions: np.ndarray  # (N,) int32 observed actions a_i (columns of Roadmap.neighbors)
    visited: np.ndarray  # (N + 1,) int32 the projected state path, its last state included
    reference: (
        np.ndarray
    )  # (N + 1,) reference point of each visited state, as arc length along path
    radius: float  # corridor radius actually used


def _densify(path: np.ndarray, spacing: float) -> np.ndarray:
    n = max(len(path), int(np.ceil(arc_length(path)[-1] / spacing)) + 1)
    return resample_path(path, n)


def _layered_graph(
    states: np.ndarray,
    nb: np.ndarray,
    ref: np.ndarray,
    radius: float,
    weight: float,
    allowed: np.ndarray,
) -> tuple[csr_matrix, list[np.ndarray], np.ndarray]:
    """Sparse graph over (layer t, state v) nodes with allowed v within ``radius`` of ``ref[t]``."""
    members = cKDTree(states).query_ball_point(ref, r=radius)
    layers = [np.asarray(sorted(m), dtype=np.int64) for m in members]
    layers = [m[allowed[m]] for m in layers]
    offsets = np.concatenate([[0], np.cumsum([len(m) for m in layers])])
    n_states = len(states)
    rows, cols, costs = [], [], []
    lookup = np.full(n_states, -1, dtype=np.int64)
    for t, layer in enumerate(layers):
        if len(layer) == 0:
            continue
        targets = [t] if t + 1 == len(layers) else [t, t + 1]
        for tt in targets:
            lookup[:] = -1
            lookup[layers[tt]] = offsets[tt] + np.arange(len(layers[tt]))
            succ = nb[layer]  # (n_t, A)
            dest = lookup[succ]
            src = np.broadcast_to((offsets[t] + np.arange(len(layer)))[:, None], succ.shape)
            move = (dest >= 0) & (succ != layer[:, None])
            dev = np.linalg.norm(states[succ] - ref[tt], axis=-1)
            step = np.linalg.norm(states[succ] - states[layer][:, None], axis=-1)
            c = weight * step + (1.0 - weight) * dev
            rows.append(src[move])
            cols.append(dest[move])
            costs.append(c[move])
            if tt == t + 1:  # stay on a state while the reference advances
                here = lookup[layer]
                keep = here >= 0
                rows.append(offsets[t] + np.flatnonzero(keep))
                cols.append(here[keep])
                costs.append((1.0 - weight) * np.linalg.norm(states[layer[keep]] - ref[tt], axis=1))
    n = int(offsets[-1])
    # Zero-cost edges would vanish in a sparse matrix; a tiny floor keeps them.
    data = np.maximum(np.concatenate(costs), 1e-12) if costs else np.zeros(0)
    graph = csr_matrix(
        (data, (np.concatenate(rows), np.concatenate(cols))) if costs else ([], ([], [])),
        shape=(n, n),
    )
    return graph, layers, offsets


def _without_loops(visited: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut every cycle out of the visited path (a state seen again rewinds to its first visit).

    The remaining moves are still actions (the state's outgoing edge after the cycle is its own),
    and the reference stays non-decreasing (a subsequence of it is kept).
    """
    out: list[int] = []
    where: dict[int, int] = {}
    for pos, s in enumerate(visited.tolist()):
        if s in where:
            for dropped in out[where[s] + 1 :]:
                del where[visited[dropped]]
            del out[where[s] + 1 :]
        else:
            where[s] = len(out)
            out.append(pos)
    idx = np.asarray(out)
    return visited[idx].astype(np.int32), reference[idx]


def _observations(nb: np.ndarray, visited: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, ...]:
    """Actions along the visited path; repeated (state, action) pairs are dropped (paper Sec. 3)."""
    seen: set[tuple[int, int]] = set()
    states, actions = [], []
    for s, nxt in zip(visited[:-1], visited[1:], strict=True):
        a = int(np.flatnonzero(nb[s] == nxt)[0])
        if (s, a) not in seen:
            seen.add((int(s), a))
            states.append(s)
            actions.append(a)
    return np.asarray(states, np.int32), np.asarray(actions, np.int32)


def project_demo(
    roadmap: Roadmap,
    path: np.ndarray,
    weight: float = 0.3,
    radius: float | None = None,
    source: str = "demo",
    allowed: np.ndarray | None = None,
) -> Demonstration:
    """Project ``path (T, 2)`` onto ``roadmap``, giving the observed state-action pairs.

    Parameters
    ----------
    roadmap : Roadmap
    path : (T, d) array
        The continuous demonstration.
    weight : float
        The paper's gamma in [0, 1]: 1 is the shortest path, 0 follows the demonstration only.
    radius : float, optional
        Corridor radius (default: 1.5 x the longest roadmap edge). Doubled at most twice if
        the corridor does not link the demonstration's ends.
    source : str
        Name used in error messages.
    allowed : (S,) bool, optional
        States the projection may use (e.g. the collision-free ones, for a demonstration that
        touched nothing); default all.

    Raises
    ------
    RoadmapError
        If no corridor links the demonstration's ends.
    """
    if not 0.0 <= weight <= 1.0:
        raise RoadmapError(source, "weight", f"expected a number in [0, 1], got {weight}")
    states, nb = roadmap.states, roadmap.neighbors
    free = np.ones(len(states), bool) if allowed is None else np.asarray(allowed, bool)
    edge = np.linalg.norm(states[nb] - states[:, None], axis=-1)
    radius = 1.5 * float(edge.max()) if radius is None else float(radius)
    ref = _densify(np.asarray(path, float), 0.25 * float(np.median(edge[edge > 0])))
    # Arc length along ``path`` itself (the resampled points lie on it, evenly spaced), not along
    # the resampled polyline, which cuts corners and would fall behind at every bend.
    ref_s = np.linspace(0.0, arc_length(np.asarray(path, float))[-1], len(ref))
    usable = np.flatnonzero(free)
    tree = cKDTree(states[usable])
    first, last = (int(usable[tree.query(ref[j])[1]]) for j in (0, -1))
    for _ in range(3):
        graph, layers, offsets = _layered_graph(states, nb, ref, radius, weight, free)
        src = np.searchsorted(layers[0], first)
        dst = np.searchsorted(layers[-1], last)
        ok = len(layers[0]) and len(layers[-1])
        ok = ok and layers[0][min(src, len(layers[0]) - 1)] == first
        ok = ok and layers[-1][min(dst, len(layers[-1]) - 1)] == last
        if ok:
            source_node, target_node = offsets[0] + src, offsets[-2] + dst
            dist, pred = dijkstra(graph, indices=source_node, return_predecessors=True)
            if np.isfinite(dist[target_node]):
                break
        radius *= 2.0
    else:
        raise RoadmapError(
            source,
            "path",
            f"the roadmap has no path within {radius / 2:.3g} of the demonstration: it is too "
            "sparse there (use more states or a larger d_max)",
        )
    nodes = [target_node]
    while nodes[-1] != source_node:
        nodes.append(pred[nodes[-1]])
    nodes = np.asarray(nodes[::-1])
    layer_of = np.searchsorted(offsets, nodes, side="right") - 1
    state_of = np.concatenate(layers)[nodes]
    keep = np.concatenate([[True], state_of[1:] != state_of[:-1]])
    visited, reference = _without_loops(state_of[keep], ref_s[layer_of[keep]])
    obs_states, obs_actions = _observations(nb, visited, reference)
    return Demonstration(
        np.asarray(path, float), obs_states, obs_actions, visited, reference, radius
    )
