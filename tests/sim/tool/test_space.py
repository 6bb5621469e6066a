"""The 5D tool-pose space: embedding, the pose distance, interpolation, axes from angles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cbnirl.sim.tool.space import (
    ORIENTATION_WEIGHT,
    POSE_DIM,
    embed,
    interpolate,
    polar_axes,
    pose_distance,
    quat_axes,
    split,
)


def _random_poses(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(n, 3)`` and unit axes ``(n, 3)``."""
    p = rng.uniform(-1.0, 1.0, (n, 3))
    u = rng.normal(size=(n, 3))
    return p, u / np.linalg.norm(u, axis=1, keepdims=True)


@pytest.mark.parametrize("weight", [ORIENTATION_WEIGHT, 0.37])
def test_embed_and_split_round_trip(weight) -> None:
    rng = np.random.default_rng(10)
    p, u = _random_poses(rng, 50)
    scale = rng.uniform(0.1, 5.0, (50, 1))  # axes of any length embed as unit axes
    states = embed(p, scale * u, weight)
    assert states.shape == (50, POSE_DIM)
    assert np.allclose(states[:, :3], p) and np.allclose(states[:, 3:], weight * u)
    back_p, back_u = split(states, weight)
    assert np.allclose(back_p, p, atol=1e-12) and np.allclose(back_u, u, atol=1e-12)
    assert np.allclose(embed(back_p, back_u, weight), states, atol=1e-12)
    single = embed(p[0], u[0], weight)
    assert single.shape == (POSE_DIM,) and np.allclose(single, states[0])


def test_pose_distance_is_position_distance_plus_weighted_angle() -> None:
    rng = np.random.default_rng(11)
    pa, ua = _random_poses(rng, 40)
    pb, ub = _random_poses(rng, 40)
    for weight in (ORIENTATION_WEIGHT, 0.5):
        got = pose_distance(embed(pa, ua, weight), embed(pb, ub, weight), weight)
        want = [
            np.sqrt(np.sum((a - b) ** 2)) + weight * np.arccos(np.clip(x @ y, -1.0, 1.0))
            for a, b, x, y in zip(pa, pb, ua, ub, strict=True)
        ]
        assert np.allclose(got, want, atol=1e-12)
    same = embed(pa, ua)
    assert np.allclose(pose_distance(same, same), 0.0, atol=1e-7)
    flipped = embed(pa, -ua)  # direction counts: a flipped axis is pi away
    assert np.allclose(pose_distance(same, flipped), ORIENTATION_WEIGHT * np.pi, atol=1e-7)


def test_interpolate_gives_unit_axes_and_points_on_the_segment() -> None:
    rng = np.random.default_rng(12)
    pa, ua = _random_poses(rng, 30)
    pb, ub = _random_poses(rng, 30)
    ub = np.where((np.sum(ua * ub, axis=1) < -0.9)[:, None], -ub, ub)  # no near-antipodal pairs
    a, b = embed(pa, ua), embed(pb, ub)
    n = 7
    mid = interpolate(a, b, n)
    assert mid.shape == (30, n, POSE_DIM)
    p, u = split(mid.reshape(-1, POSE_DIM))
    p, u = p.reshape(30, n, 3), u.reshape(30, n, 3)
    assert np.allclose(np.linalg.norm(mid[..., 3:], axis=-1), ORIENTATION_WEIGHT)
    assert np.allclose(np.linalg.norm(u, axis=-1), 1.0)
    t = np.arange(1, n + 1) / (n + 1)
    want = pa[:, None] + t[None, :, None] * (pb - pa)[:, None]
    assert np.allclose(p, want, atol=1e-12)  # evenly spaced, ends excluded
    # Axes lie on the great circle from ua to ub, in order from ua to ub.
    normal = np.cross(ua, ub)
    assert np.allclose(np.einsum("mni,mi->mn", u, normal), 0.0, atol=1e-12)
    angle_a = np.arccos(np.clip(np.einsum("mni,mi->mn", u, ua), -1, 1))
    total = np.arccos(np.clip(np.sum(ua * ub, axis=1), -1, 1))
    assert np.all(np.diff(angle_a, axis=1) > 0) and np.all(angle_a < total[:, None] + 1e-12)


def test_polar_axes_match_spherical_coordinates() -> None:
    rng = np.random.default_rng(13)
    _, u = _random_poses(rng, 60)
    polar, azimuth = np.arccos(u[:, 2]), np.arctan2(u[:, 1], u[:, 0])
    assert np.allclose(polar_axes(polar, azimuth), u, atol=1e-12)
    poles = polar_axes(np.array([0.0, np.pi]), np.array([1.0, 2.0]))
    assert np.allclose(poles, [[0, 0, 1], [0, 0, -1]])
    assert np.allclose(polar_axes(np.pi / 2, np.pi / 2), [0, 1, 0])


def test_quat_axes_is_the_z_column_of_the_rotation() -> None:
    rng = np.random.default_rng(14)
    rot = Rotation.random(80, random_state=rng)
    xyzw = rot.as_quat()
    wxyz = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    want = rot.as_matrix()[:, :, 2]
    assert np.allclose(quat_axes(wxyz), want, atol=1e-12)
    # Neither the quaternion's length nor its sign matters.
    scale = rng.choice([-1.0, 1.0], (80, 1)) * rng.uniform(0.2, 3.0, (80, 1))
    assert np.allclose(quat_axes(scale * wxyz), want, atol=1e-12)
    assert np.allclose(quat_axes(np.array([1.0, 0, 0, 0])), [0, 0, 1])


@pytest.mark.parametrize("width", [3, 5, 7])
def test_split_rejects_other_widths(width) -> None:
    with pytest.raises(ValueError, match="width 6"):
        split(np.zeros((4, width)))
