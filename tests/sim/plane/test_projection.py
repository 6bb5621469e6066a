"""Projecting a demonstration onto a roadmap (modified Dijkstra over a corridor)."""

import numpy as np
import pytest

from cbnirl.sim.errors import RoadmapError
from cbnirl.sim.geometry import arc_length, nearest_on_segments, polyline_segments
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.demos import expert_demo
from cbnirl.sim.plane.projection import Demonstration, project_demo
from cbnirl.sim.plane.roadmap import Roadmap, RoadmapConfig, build_roadmap


def zigzag(world) -> np.ndarray:
    """A sharp-cornered demonstration along the passage (not the world's own expert)."""
    x = np.linspace(world.start[0], world.goal[0], 41)
    centre = np.interp(x, *expert_demo(world).T)
    path = np.stack([x, centre + 1.2 * (-1.0) ** np.arange(41)], axis=1)
    path[0], path[-1] = world.start, world.goal
    return path


CASES = {
    "semicircle": (semicircle, RoadmapConfig(n_states=1200, seed=2), expert_demo),
    "sinusoid": (
        lambda: sinusoid(3.0, 3.0, 1.0),
        RoadmapConfig(n_states=1000, seed=2),
        expert_demo,
    ),
    "zigzag": (sinusoid, RoadmapConfig(n_states=1500, seed=5), zigzag),
}


@pytest.fixture(scope="module", params=list(CASES))
def projected(request) -> tuple[Roadmap, np.ndarray, Demonstration]:
    make, cfg, demo_of = CASES[request.param]
    world = make()
    roadmap = build_roadmap(world, cfg, progress=False)
    path = demo_of(world)
    return roadmap, path, project_demo(roadmap, path)


def test_visited_runs_from_nearest_of_first_to_nearest_of_last(projected) -> None:
    rm, path, demo = projected
    dist = np.linalg.norm(rm.states[None] - path[[0, -1], None], axis=-1)
    assert demo.visited[0] == np.argmin(dist[0])
    assert demo.visited[-1] == np.argmin(dist[1])


def test_consecutive_visited_states_are_joined_by_an_action(projected) -> None:
    rm, _, demo = projected
    v = demo.visited
    assert len(v) >= 2
    assert np.all(v[1:] != v[:-1])
    for s, t in zip(v[:-1], v[1:], strict=True):
        assert t in rm.neighbors[s]


def test_observations_are_the_visited_moves_without_repeats(projected) -> None:
    rm, _, demo = projected
    expected, seen = [], set()
    for s, t in zip(demo.visited[:-1], demo.visited[1:], strict=True):
        a = int(np.flatnonzero(rm.neighbors[s] == t)[0])
        if (s, a) not in seen:
            seen.add((s, a))
            expected.append((s, a))
    assert list(zip(demo.states.tolist(), demo.actions.tolist(), strict=True)) == expected
    assert demo.states.dtype == np.int32 and demo.actions.dtype == np.int32


def test_observed_actions_lead_along_the_path(projected) -> None:
    rm, _, demo = projected
    moves = set(zip(demo.visited[:-1].tolist(), demo.visited[1:].tolist(), strict=True))
    targets = rm.neighbors[demo.states, demo.actions]
    assert all((s, t) in moves for s, t in zip(demo.states.tolist(), targets.tolist(), strict=True))
    assert np.all(targets != demo.states)


def test_observation_pairs_are_unique(projected) -> None:
    _, _, demo = projected
    pairs = set(zip(demo.states.tolist(), demo.actions.tolist(), strict=True))
    assert len(pairs) == len(demo.states)


def test_visited_states_stay_in_the_corridor(projected) -> None:
    rm, path, demo = projected
    dist = nearest_on_segments(rm.states[demo.visited], polyline_segments(path)).distance
    assert dist.max() <= demo.radius + 1e-9
    # The corridor starts at 1.5 x the longest edge and only ever doubles.
    edge = np.linalg.norm(rm.states[rm.neighbors] - rm.states[:, None], axis=-1).max()
    assert demo.radius / (1.5 * edge) in (1.0, 2.0, 4.0, 8.0)


def test_reference_preserves_order(projected) -> None:
    _, path, demo = projected
    assert demo.reference.shape == demo.visited.shape
    assert np.all(np.diff(demo.reference) >= 0)
    assert demo.reference[0] == 0.0
    assert demo.reference[-1] <= arc_length(path)[-1] + 1e-9


def test_reference_points_lie_within_the_corridor_of_their_states(projected) -> None:
    # The reference is arc length along the demonstration as given, not along the resampled
    # polyline, which falls behind at every sharp corner.
    rm, path, demo = projected
    length = arc_length(path)
    points = np.stack([np.interp(demo.reference, length, path[:, j]) for j in range(2)], axis=1)
    gap = np.linalg.norm(points - rm.states[demo.visited], axis=1)
    assert gap.max() <= demo.radius + 1e-9


def test_path_is_kept_as_given(projected) -> None:
    _, path, demo = projected
    np.testing.assert_array_equal(demo.path, path)


def test_default_density_keeps_the_default_corridor() -> None:
    # With the paper's 5000 states the semicircle's arc is followed closely, no corridor widening.
    world = semicircle()
    rm = build_roadmap(world, RoadmapConfig(seed=0), progress=False)
    demo = project_demo(rm, world.demo)
    edge = np.linalg.norm(rm.states[rm.neighbors] - rm.states[:, None], axis=-1).max()
    assert demo.radius == pytest.approx(1.5 * edge)
    dist = nearest_on_segments(rm.states[demo.visited], polyline_segments(world.demo)).distance
    assert dist.max() <= 2.0


@pytest.fixture(scope="module")
def passage_roadmap():
    world = sinusoid()
    return build_roadmap(world, RoadmapConfig(n_states=1000, seed=8), progress=False), world


def test_weight_one_is_a_shortest_path_within_the_corridor(passage_roadmap) -> None:
    rm, world = passage_roadmap
    path = expert_demo(world)
    follow, shortest = project_demo(rm, path, weight=0.0), project_demo(rm, path, weight=1.0)
    assert follow.radius == shortest.radius

    def length(v):
        return np.linalg.norm(np.diff(rm.states[v], axis=0), axis=1).sum()

    # Both are paths through the same layered corridor; weight 1 minimises the step length only.
    assert length(shortest.visited) <= length(follow.visited) + 1e-9
    assert not np.array_equal(shortest.visited, follow.visited)


@pytest.mark.parametrize("weight", [-0.1, 1.5, float("nan")])
def test_weight_outside_unit_interval_raises(weight: float, passage_roadmap) -> None:
    rm, world = passage_roadmap
    with pytest.raises(RoadmapError) as err:
        project_demo(rm, expert_demo(world), weight=weight, source="my_demo.csv")
    assert (err.value.source, err.value.field) == ("my_demo.csv", "weight")
    assert "my_demo.csv" in str(err.value)


@pytest.mark.parametrize("weight", [0.0, 1.0])
def test_weight_bounds_are_allowed(weight: float, passage_roadmap) -> None:
    rm, world = passage_roadmap
    demo = project_demo(rm, expert_demo(world), weight=weight)
    assert demo.visited[0] == rm.start and demo.visited[-1] == rm.goal
