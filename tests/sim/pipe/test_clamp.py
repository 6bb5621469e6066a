"""The clamp's collision check in MuJoCo against the geometry of ring and tube."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_SEGMENTS, CLAMP_TUBE, ClampPipeScene
from cbnirl.sim.pipe.tube import builtin_pipe
from cbnirl.sim.tool.scene import axis_quat, axis_quats


@pytest.fixture(scope="module")
def straight():
    pipe = builtin_pipe("straight")
    return pipe, ClampPipeScene(pipe)


def test_axis_quat_turns_z_onto_the_axis() -> None:
    import mujoco

    rng = np.random.default_rng(3)
    axes = np.vstack([rng.normal(size=(20, 3)), [[0, 0, -1.0], [0, 0, 1.0]]])
    batch = axis_quats(axes)
    for u, q in zip(axes, batch, strict=True):
        assert np.array_equal(axis_quat(u), q)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        assert np.allclose(mat.reshape(3, 3)[:, 2], u / np.linalg.norm(u), atol=1e-12)
        assert np.isclose(np.linalg.norm(q), 1.0)


def test_contact_iff_the_ring_comes_closer_to_the_axis_than_tube_plus_pipe(straight) -> None:
    pipe, scene = straight
    # The ring is a 16-gon: its sides come closest to the centre, at R cos(pi / 16).
    clearance = CLAMP_RADIUS * np.cos(np.pi / CLAMP_SEGMENTS) - CLAMP_TUBE - pipe.radius
    mid = pipe.centerline.mean(axis=0)
    axis = np.array([0.0, 1.0, 0.0])
    rng = np.random.default_rng(0)
    angles = rng.uniform(0, 2 * np.pi, 40)
    radial = np.stack([np.cos(angles), np.zeros(40), np.sin(angles)], axis=1)
    inside = scene.in_collision(mid + 0.8 * clearance * radial, np.tile(axis, (40, 1)))
    outside = scene.in_collision(mid + 1.3 * clearance * radial, np.tile(axis, (40, 1)))
    assert not inside.any() and outside.all()


def test_a_crossing_axis_collides_and_a_clamp_past_the_end_does_not(straight) -> None:
    pipe, scene = straight
    mid = pipe.centerline.mean(axis=0)
    hit = scene.in_collision([mid, mid], [[1.0, 0, 0], [0, 0, 1.0]])
    free = scene.in_collision([pipe.centerline[-1] + [0, 0.2, 0]], [[0, 1.0, 0]])
    assert hit.all() and not free.any()


@pytest.mark.parametrize("name", ["bend90", "bend180", "multibend"])
def test_a_clamp_sliding_along_a_bent_pipe_stays_free(name) -> None:
    pipe = builtin_pipe(name)
    scene = ClampPipeScene(pipe)
    line = pipe.centerline
    mids, tangents = 0.5 * (line[:-1] + line[1:]), np.diff(line, axis=0)
    assert not scene.in_collision(mids, tangents).any()
