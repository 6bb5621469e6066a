"""Geometry helpers against brute-force references."""

import numpy as np
import pytest

from cbnirl.sim.geometry import (
    SegmentIndex,
    arc_length,
    cross_pairs,
    nearest_on_segments,
    point_at_fraction,
    polyline_segments,
    resample_path,
    segments_cross,
)


def random_segments(rng: np.random.Generator, m: int) -> np.ndarray:
    a = rng.uniform(0.0, 20.0, (m, 2))
    return np.stack([a, a + rng.normal(0.0, 3.0, (m, 2))], axis=1)


def dense_nearest(points: np.ndarray, segments: np.ndarray, n: int = 4001) -> np.ndarray:
    """Distance to the segments, by sampling each one at ``n`` points."""
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    samples = segments[:, None, 0] + t * (segments[:, None, 1] - segments[:, None, 0])
    samples = samples.reshape(-1, 2)
    return np.linalg.norm(points[:, None] - samples[None], axis=-1).min(axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_nearest_on_segments_matches_dense_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    segments = random_segments(rng, 7)
    points = rng.uniform(-5.0, 25.0, (60, 2))
    near = nearest_on_segments(points, segments, chunk=17)
    sampled = dense_nearest(points, segments)
    longest = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1).max()
    # The exact distance is a lower bound of the sampled one and within half a sample gap of it.
    assert np.all(near.distance <= sampled + 1e-12)
    assert np.all(sampled - near.distance <= 0.5 * longest / 4000 + 1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_nearest_point_lies_on_its_segment_at_its_distance(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    segments = random_segments(rng, 5)
    points = rng.uniform(-5.0, 25.0, (40, 2))
    near = nearest_on_segments(points, segments)
    np.testing.assert_allclose(np.linalg.norm(points - near.point, axis=1), near.distance)
    a, b = segments[near.segment, 0], segments[near.segment, 1]
    # On the segment: |a - p| + |p - b| == |a - b|.
    np.testing.assert_allclose(
        np.linalg.norm(near.point - a, axis=1) + np.linalg.norm(b - near.point, axis=1),
        np.linalg.norm(b - a, axis=1),
        atol=1e-9,
    )


def test_nearest_on_a_degenerate_segment_is_its_point() -> None:
    segments = np.array([[[1.0, 1.0], [1.0, 1.0]]])
    near = nearest_on_segments(np.array([[4.0, 5.0]]), segments)
    assert near.distance[0] == pytest.approx(5.0)
    np.testing.assert_array_equal(near.point[0], [1.0, 1.0])


def grid_walls() -> np.ndarray:
    """Axis-aligned walls on an integer grid: exact vertices and exact collinearity."""
    return np.array(
        [
            [[2.0, 2.0], [6.0, 2.0]],
            [[6.0, 2.0], [6.0, 7.0]],
            [[9.0, 0.0], [9.0, 4.0]],
            [[1.0, 8.0], [4.0, 8.0]],
            [[3.0, 5.0], [5.0, 5.0]],
        ]
    )


def special_moves() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Moves with known answers: ending on a vertex, collinear overlap, collinear disjoint."""
    moves = [
        ([0.0, 0.0], [2.0, 2.0], True),  # ends exactly on a wall vertex
        ([6.0, 2.0], [7.0, 1.0], True),  # starts on a shared vertex
        ([0.0, 2.0], [3.0, 2.0], True),  # collinear, overlapping
        ([7.0, 2.0], [8.0, 2.0], False),  # collinear, disjoint
        ([0.0, 2.0], [1.9, 2.0], False),  # collinear, stops short
        ([9.0, 4.0], [9.0, 5.0], True),  # collinear, touches the end point
        ([4.0, 5.0], [4.0, 9.0], True),  # crosses two walls
        ([8.0, 5.0], [10.0, 5.0], False),  # passes beyond a wall's end
        ([7.0, 3.0], [8.0, 4.0], False),  # free space
        ([4.0, 4.0], [4.0, 4.0], False),  # no move, free
        ([4.0, 5.0], [4.0, 5.0], True),  # no move, on a wall
    ]
    p0 = np.array([m[0] for m in moves])
    p1 = np.array([m[1] for m in moves])
    return p0, p1, np.array([m[2] for m in moves])


def test_cross_pairs_special_cases() -> None:
    p0, p1, expected = special_moves()
    np.testing.assert_array_equal(segments_cross(p0, p1, grid_walls()), expected)


def test_segment_index_special_cases_match_dense() -> None:
    p0, p1, expected = special_moves()
    index = SegmentIndex(grid_walls())
    np.testing.assert_array_equal(index.crosses(p0, p1), expected)


def test_crossing_is_symmetric_in_move_and_wall() -> None:
    rng = np.random.default_rng(5)
    p, q, a, b = (rng.integers(0, 4, (500, 2)).astype(float) for _ in range(4))
    np.testing.assert_array_equal(cross_pairs(p, q, a, b), cross_pairs(a, b, p, q))
    np.testing.assert_array_equal(cross_pairs(p, q, a, b), cross_pairs(q, p, b, a))


@pytest.mark.parametrize("seed", range(4))
def test_segment_index_matches_dense_on_random_moves(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # Integer vertices and quarter steps along them keep collinear moves exactly collinear.
    walls = np.concatenate(
        [polyline_segments(np.cumsum(rng.integers(-3, 4, (12, 2)), axis=0)) for _ in range(3)]
    ).astype(float)
    vertices = walls.reshape(-1, 2)
    start = rng.uniform(-8.0, 8.0, (3000, 2))
    end = start + rng.normal(0.0, 1.5, (3000, 2))
    # Some moves end exactly on a wall vertex, some run along a wall (collinear overlaps).
    end[:200] = vertices[rng.integers(0, len(vertices), 200)]
    j = rng.integers(0, len(walls), 200)
    t0, t1 = rng.integers(-2, 7, (2, 200, 1)) / 4.0
    ab = walls[j, 1] - walls[j, 0]
    start[200:400], end[200:400] = walls[j, 0] + t0 * ab, walls[j, 0] + t1 * ab
    index = SegmentIndex(walls)
    dense = segments_cross(start, end, walls, chunk=333)
    np.testing.assert_array_equal(index.crosses(start, end), dense)
    assert dense[:200].all()
    assert 0 < dense.sum() < len(dense)


def test_segment_index_of_no_moves() -> None:
    index = SegmentIndex(grid_walls())
    assert index.crosses(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("n", [2, 7, 50])
def test_resample_path_even_spacing_and_endpoints(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 1.0, (9, 2)), axis=0)
    out = resample_path(path, n)
    assert out.shape == (n, 2)
    np.testing.assert_allclose(out[0], path[0])
    np.testing.assert_allclose(out[-1], path[-1])
    # Every point lies on the path, at arc length i / (n - 1) of the whole.
    near = nearest_on_segments(out, polyline_segments(path))
    np.testing.assert_allclose(near.distance, 0.0, atol=1e-9)
    length = arc_length(path)
    seg = near.segment
    along = length[seg] + np.linalg.norm(out - path[seg], axis=1)
    np.testing.assert_allclose(along, np.linspace(0.0, length[-1], n), atol=1e-9)


def test_resample_straight_line_spacing() -> None:
    path = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])
    out = resample_path(path, 12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(out, axis=0), axis=1), 1.0, atol=1e-12)


def test_arc_length() -> None:
    path = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])
    np.testing.assert_allclose(arc_length(path), [0.0, 5.0, 11.0])


@pytest.mark.parametrize(
    ("fraction", "expected"),
    [(0.0, [0, 0]), (0.25, [1.5, 2.0]), (0.5, [3, 4]), (0.75, [3.0, 6.5]), (1.0, [3, 9])],
)
def test_point_at_fraction(fraction: float, expected: list) -> None:
    path = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 9.0]])  # length 10
    np.testing.assert_allclose(point_at_fraction(path, fraction), expected, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_point_at_fraction_agrees_with_resample(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 1.0, (6, 3)), axis=0)
    out = resample_path(path, 5)
    for i, f in enumerate(np.linspace(0.0, 1.0, 5)):
        np.testing.assert_allclose(point_at_fraction(path, f), out[i], atol=1e-12)
