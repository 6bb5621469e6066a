"""Random initial clamp poses: reproducible, inside the box, collision free, reached by the arm."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.sim.arm_scene import ArmScene
from cbnirl.sim.initial_poses import MIN_HEIGHT, sample_initial_poses
from cbnirl.sim.pipe_world import load_pipe_world
from cbnirl.sim.tool_space import split


@pytest.mark.parametrize("name", ["straight", "multibend"])
def test_poses_are_free_reachable_and_repeatable(name: str) -> None:
    world = load_pipe_world(name)
    poses = sample_initial_poses(world, 12, seed=3)
    again = sample_initial_poses(world, 12, seed=3)
    np.testing.assert_array_equal(poses.states, again.states)
    assert not np.array_equal(poses.states, sample_initial_poses(world, 12, seed=4).states)
    p, u = split(poses.states, world.weight)
    c0, t0 = world.pipe.centerline[0], world.tangents[0]
    assert (np.abs(p - c0) <= 0.15 + 1e-12).all() and (p[:, 2] >= MIN_HEIGHT).all()
    assert (u @ t0 >= 0).all()
    assert not world.in_collision(poses.states).any()
    scene = ArmScene(world.pipe)
    for q, pj, uj in zip(poses.q, p, u, strict=True):
        got_p, got_u = scene.clamp_pose(q)
        np.testing.assert_allclose(got_p, pj, atol=1e-4)
        np.testing.assert_allclose(got_u, uj, atol=1e-3)
        assert not scene.in_collision(q)


def test_impossible_box_gives_up_with_a_message() -> None:
    world = load_pipe_world("straight")
    with pytest.raises(RuntimeError, match="initial poses"):
        sample_initial_poses(world, 5, seed=0, half_width=1e-4, max_draws=2)
