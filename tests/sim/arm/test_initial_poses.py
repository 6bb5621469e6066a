"""Random initial clamp poses: reproducible, inside the box, collision free, reached by the arm;
the arm elbow up with the tool down (near the home posture); the arm clearance agrees with the
collision check."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.sim.arm.collision import CollisionDistance
from cbnirl.sim.arm.ik import home_posture, posture_distance
from cbnirl.sim.arm.initial_poses import (
    MIN_HEIGHT,
    arm_clearance,
    encircles,
    sample_initial_poses,
)
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.pipe.world import load_pipe_world
from cbnirl.sim.tool.space import split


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
    assert not encircles(world.pipe.centerline, p, u).any()
    scene = ArmScene(world.pipe)
    for q, pj, uj in zip(poses.q, p, u, strict=True):
        got_p, got_u = scene.clamp_pose(q)
        np.testing.assert_allclose(got_p, pj, atol=1e-4)
        np.testing.assert_allclose(got_u, uj, atol=1e-3)
        assert not scene.in_collision(q)
        links = [scene.model.body(f"link{i}").id for i in range(2, 7)]
        assert (scene.data.xpos[links, 2] > 0).all()  # the arm above the table's top
    # Tool down (the flange's z axis, from flange to clamp, points below the horizon: the
    # handle stands above the ring) for every pose.
    kin = ArmKinematics()
    assert (kin.forward(poses.q).numpy()[:, 2, 2] < 0).all()
    assert posture_distance(poses.q, home_posture(kin, u)).mean() < 2.2


def test_impossible_box_gives_up_with_a_message() -> None:
    world = load_pipe_world("straight")
    with pytest.raises(RuntimeError, match="initial poses"):
        sample_initial_poses(world, 5, seed=0, half_width=1e-4, max_draws=2)


def _ring_on_environment(a: str, b: str) -> bool:
    ring = {a, b} & {f"clamp{i}" for i in range(64)}
    env = {n for n in (a, b) if n == "table" or n.startswith("pipe")}
    return bool(ring) and bool(env)


def test_arm_clearance_agrees_with_the_collision_check() -> None:
    world = load_pipe_world("straight")
    scene = ArmScene(world.pipe)
    distance = CollisionDistance(scene, cutoff=0.05)
    qs = np.random.default_rng(89).uniform(-np.pi, np.pi, (60, 6))
    seen = set()
    for q in [HOME_Q, *qs]:
        c = arm_clearance(distance, q)
        assert c <= 0.05
        # The ring on the table or pipe is the pose's, not the arm's: left out of the clearance.
        arm_hits = [h for h in scene.collisions(q) if not _ring_on_environment(h[0], h[1])]
        assert (c <= 0.0) == bool(arm_hits)
        seen.add(bool(arm_hits))
    assert seen == {True, False}
    assert arm_clearance(distance, HOME_Q) > 0.02


def test_encircles_is_the_line_through_the_ring_disc() -> None:
    rng = np.random.default_rng(21)
    world = load_pipe_world("bend90")
    line = world.pipe.centerline
    seg = rng.integers(0, len(line) - 1, 200)
    s = rng.uniform(0.1, 0.9, (200, 1))
    on = line[seg] + s * (line[seg + 1] - line[seg])
    # Tilted up to 0.7 rad, centre 3 cm off the line: it crosses the disc within 4.3 cm.
    u = line[seg + 1] - line[seg]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    normal = np.cross(u, rng.normal(size=(200, 3)))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    other = np.cross(u, normal)
    angle = rng.uniform(0.0, 0.7, (200, 1))
    u_tilted = np.cos(angle) * u + np.sin(angle) * np.where(
        rng.random((200, 1)) < 0.5, normal, other
    )
    assert encircles(line, on + 0.03 * normal, u_tilted).all()
    # The same rings 12 cm off the line (beyond the 5.8 cm radius) and in line with it do not.
    assert not encircles(line, on + 0.12 * normal, u).any()
    # A ring whose plane holds the line (axis normal to it) is beside it, never round it.
    beside = on + 0.1 * normal
    assert not encircles(line, beside, np.cross(u, normal)).any()
    # Beyond the pipe's end the line does not continue.
    end, t_end = line[-1], world.tangents[-1]
    assert not encircles(line, end[None] + 0.05 * t_end, t_end[None]).any()
