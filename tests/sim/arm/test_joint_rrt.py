"""The joint-space RRT: its paths join the two configurations without contact (checked densely,
independently of the RRT's own checks), the same seed gives the same path, and a goal in
contact gives none."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.inference.planning import dense_path
from cbnirl.sim.arm.joint_rrt import PERIODIC, TAU, connect, nearest_turn, shortcut, wrapped_delta
from cbnirl.sim.arm.scene import HOME_Q, ArmScene
from cbnirl.sim.arm.ur5e import UR5E_LIMITS
from cbnirl.sim.pipe.tube import load_pipe


@pytest.fixture(scope="module")
def scene() -> ArmScene:
    return ArmScene(load_pipe("bend180"))


def _free_configuration(scene: ArmScene, rng: np.random.Generator) -> np.ndarray:
    while True:
        q = rng.uniform(-np.pi, np.pi, 6)
        if not scene.in_collision(q):
            return q


def test_wrapped_delta_takes_periodic_joints_the_short_way() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-6, 6, (2, 50, 6))
    d = wrapped_delta(a, b)
    assert (np.abs(d[:, PERIODIC]) <= np.pi + 1e-12).all()
    turns = (b - a - d) / TAU
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    np.testing.assert_array_equal(d[:, ~PERIODIC], (b - a)[:, ~PERIODIC])  # the elbow


def test_only_joints_wider_than_a_turn_are_periodic() -> None:
    # The elbow (-pi, pi) has hard stops one turn apart: crossing +-pi is not a short way round.
    assert PERIODIC.tolist() == [True, True, False, True, True, True]
    a, b = np.zeros(6), np.zeros(6)
    a[2], b[2] = -3.0, 3.0
    assert wrapped_delta(a, b)[2] == pytest.approx(6.0)


def test_paths_join_the_ends_without_contact(scene) -> None:
    rng = np.random.default_rng(4)
    for seed in range(3):
        q0, q1 = _free_configuration(scene, rng), _free_configuration(scene, rng)
        path = connect(scene, q0, q1, seed=seed)
        assert path is not None
        np.testing.assert_array_equal(path[0], q0)
        turns = (path[-1] - q1) / TAU
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        assert (np.round(turns)[~PERIODIC] == 0).all()
        # Densely, at a finer step than the RRT's own checks: no contact anywhere.
        assert not any(scene.in_collision(q) for q in dense_path(path, 0.02))
        np.testing.assert_array_equal(path, connect(scene, q0, q1, seed=seed))


def test_goal_in_contact_gives_no_path(scene) -> None:
    folded = np.array([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])  # the elbow folded onto the base
    assert scene.in_collision(folded)
    assert connect(scene, HOME_Q, folded, seed=0) is None


def test_shortcut_keeps_the_ends_and_never_lengthens(scene) -> None:
    rng = np.random.default_rng(1)
    line = np.linspace(HOME_Q, HOME_Q + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.5]), 12)
    wiggly = line + np.r_[0, rng.normal(0, 0.05, 10), 0][:, None] * [0, 1, 1, 0, 0, 0]
    assert not any(scene.in_collision(q) for q in dense_path(wiggly, 0.02))
    short = shortcut(scene, wiggly, np.random.default_rng(2))
    np.testing.assert_array_equal(short[[0, -1]], wiggly[[0, -1]])
    length = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum()  # noqa: E731
    assert len(short) < len(wiggly) and length(short) <= length(wiggly) + 1e-12


def test_nearest_turn_is_the_same_arm_without_a_needless_turn() -> None:
    lo, hi = np.array(UR5E_LIMITS).T
    rng = np.random.default_rng(7)
    for _ in range(200):
        q, ref = rng.uniform(lo, hi), rng.uniform(lo, hi)
        got = nearest_turn(q, ref)
        turns = (got - q) / (2 * np.pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)  # whole turns only
        assert got[2] == q[2]  # the elbow turns less than a full turn: left alone
        assert (got >= lo).all() and (got <= hi).all()
        # No equivalent angle inside the limits is nearer the reference.
        for j in (0, 1, 3, 4, 5):
            for k in (-2, -1, 1, 2):
                alt = got[j] + 2 * np.pi * k
                if lo[j] <= alt <= hi[j]:
                    assert abs(got[j] - ref[j]) <= abs(alt - ref[j]) + 1e-12
