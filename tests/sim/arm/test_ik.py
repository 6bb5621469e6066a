"""IK of the clamp's 5D pose: the tool Jacobian equals finite differences; random reachable
poses are solved, every reported success checked against MuJoCo; unreachable poses fail;
tracking a line stays continuous. The null-space posture term: the task still converges to
tolerance, the solutions come closer to the posture, a start at the target stays put, tracking
stays continuous; the home posture turns the ring axis and keeps the tool down. Fresh random
inputs, fixed seeds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cbnirl.sim.arm.ik import (
    home_posture,
    posture_distance,
    solve_ik,
    tool_forward,
    tool_jacobian,
    track_poses,
)
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT, HOME_Q, ArmScene
from cbnirl.sim.arm.ur5e import UR5E_LIMITS

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def scene() -> ArmScene:
    return ArmScene()


def _configs(seed: int, n: int) -> np.ndarray:
    lo, hi = np.array(UR5E_LIMITS).T
    return np.random.default_rng(seed).uniform(
        np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, 6)
    )


def _tool_pose(kin: ArmKinematics, q: np.ndarray) -> np.ndarray:
    return (kin.forward(q) @ torch.as_tensor(CLAMP_MOUNT)).numpy()[0]


def test_tool_jacobian_equals_finite_differences(kin) -> None:
    q = _configs(41, 5)
    jac = tool_jacobian(kin, q).numpy()
    assert jac.shape == (5, 6, 6)
    eps = 1e-6
    for qi, ji in zip(q, jac, strict=True):
        num = np.zeros((6, 6))
        rot = _tool_pose(kin, qi)[:3, :3]
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            hi, lo = _tool_pose(kin, qi + dq), _tool_pose(kin, qi - dq)
            num[:3, j] = (hi[:3, 3] - lo[:3, 3]) / (2 * eps)
            skew = (hi[:3, :3] - lo[:3, :3]) / (2 * eps) @ rot.T  # skew(omega) = dR R^T
            num[3:, j] = [skew[2, 1], skew[0, 2], skew[1, 0]]
        assert np.abs(ji - num).max() < 1e-6


def test_ik_reaches_random_reachable_poses(kin, scene) -> None:
    p, u = (t.numpy() for t in tool_forward(kin, _configs(43, 100)))
    res = solve_ik(kin, p, u, _configs(47, 100), rng=np.random.default_rng(53))
    assert res.success.mean() >= 0.95
    assert np.all(res.position_error[res.success] <= 1e-5)
    assert np.all(res.angle_error[res.success] <= 1e-4)
    lo, hi = np.array(UR5E_LIMITS).T
    assert np.all((res.q >= lo) & (res.q <= hi))
    # Every success checked independently, on MuJoCo's clamp site.
    for qi, pi, ui in zip(res.q[res.success], p[res.success], u[res.success], strict=True):
        site_p, site_u = scene.clamp_pose(qi)
        assert np.linalg.norm(site_p - pi) <= 1e-5 + 1e-9
        assert np.arccos(np.clip(site_u @ ui, -1.0, 1.0)) <= 1e-4 + 1e-9


def test_the_axis_sign_matters(kin, scene) -> None:
    q = _configs(59, 10)
    p, u = (t.numpy() for t in tool_forward(kin, q))
    res = solve_ik(kin, p, -u, q)  # start at a solution of +u: it is far from one of -u
    assert res.success.all()
    for qi, ui in zip(res.q, u, strict=True):
        assert scene.clamp_pose(qi)[1] @ ui == pytest.approx(-1.0, abs=1e-8)


def test_unreachable_pose_fails(kin) -> None:
    res = solve_ik(kin, [2.0, 0.0, 0.3], [0.0, 1.0, 0.0], HOME_Q, restarts=2)
    assert not res.success[0] and res.position_error[0] > 0.5  # reach is about 1.1 m


def test_track_poses_along_a_line_is_continuous(kin, scene) -> None:
    p0, u0 = scene.clamp_pose(HOME_Q)
    steps = np.linspace(0.0, 0.1, 21)[:, None]  # 5 mm apart
    direction = np.array([0.6, 0.0, -0.8])
    q, ok = track_poses(kin, p0 + steps * direction, np.tile(u0, (21, 1)), HOME_Q)
    assert q.shape == (21, 6) and ok.all()
    assert np.abs(np.diff(q, axis=0)).max() < 0.05
    assert np.abs(q[0] - HOME_Q).max() < 1e-6


@pytest.mark.parametrize("start", ["home", "random"])
def test_posture_keeps_the_tolerance_and_pulls_towards_the_posture(kin, scene, start) -> None:
    p, u = (t.numpy() for t in tool_forward(kin, _configs(61, 50)))
    q0 = HOME_Q if start == "home" else _configs(67, 50)
    plain = solve_ik(kin, p, u, q0, rng=np.random.default_rng(5))
    pulled = solve_ik(kin, p, u, q0, rng=np.random.default_rng(5), posture=HOME_Q)
    assert pulled.success.mean() >= plain.success.mean() >= 0.95
    assert np.all(pulled.position_error[pulled.success] <= 1e-5)
    assert np.all(pulled.angle_error[pulled.success] <= 1e-4)
    lo, hi = np.array(UR5E_LIMITS).T
    assert np.all((pulled.q >= lo) & (pulled.q <= hi))
    for qi, pi, ui in zip(
        pulled.q[pulled.success], p[pulled.success], u[pulled.success], strict=True
    ):
        site_p, site_u = scene.clamp_pose(qi)
        assert np.linalg.norm(site_p - pi) <= 1e-5 + 1e-9
        assert np.arccos(np.clip(site_u @ ui, -1.0, 1.0)) <= 1e-4 + 1e-9
    both = plain.success & pulled.success
    near_plain = posture_distance(plain.q[both], HOME_Q).mean()
    near_pulled = posture_distance(pulled.q[both], HOME_Q).mean()
    assert near_pulled < near_plain - 0.1


def test_posture_leaves_a_start_at_the_target_alone(kin) -> None:
    q = _configs(81, 20)
    p, u = (t.numpy() for t in tool_forward(kin, q))
    res = solve_ik(kin, p, u, q, posture=HOME_Q)
    assert res.success.all()
    np.testing.assert_array_equal(res.q, q)


def test_posture_distance_wraps_full_turn_joints() -> None:
    q = HOME_Q + np.array([2 * np.pi, 0.0, 0.0, -2 * np.pi, 0.0, 2 * np.pi])
    assert posture_distance(q[None], HOME_Q)[0] == pytest.approx(0.0, abs=1e-12)
    elbow = HOME_Q + np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])  # +-pi only: no wrap, plain diff
    assert posture_distance(elbow[None], HOME_Q)[0] == pytest.approx(0.5)


def test_posture_distance_takes_the_elbow_between_its_stops() -> None:
    # The elbow's range is one turn between hard stops: from -3 to 3 rad the arm must swing
    # through 0 (6 rad), not cross the stop at +-pi (0.28 rad).
    q, posture = HOME_Q.copy(), HOME_Q.copy()
    q[2], posture[2] = -3.0, 3.0
    assert posture_distance(q[None], posture)[0] == pytest.approx(6.0)


def test_track_poses_with_posture_is_continuous_and_drifts_to_it(kin, scene) -> None:
    p0, u0 = scene.clamp_pose(HOME_Q)
    steps = np.linspace(0.0, 0.1, 21)[:, None]  # 5 mm apart
    p, u = p0 + steps * np.array([0.6, 0.0, -0.8]), np.tile(u0, (21, 1))
    posture = HOME_Q + np.array([0.0, 0.0, 0.0, 0.5, 0.5, 0.0])
    plain, ok_plain = track_poses(kin, p, u, HOME_Q)
    q, ok = track_poses(kin, p, u, HOME_Q, posture=posture)
    assert q.shape == (21, 6) and ok.all() and ok_plain.all()
    assert np.abs(np.diff(q, axis=0)).max() < 0.05
    assert np.abs(q[0] - HOME_Q).max() < 1e-6
    for qi, pi, ui in zip(q, p, u, strict=True):
        site_p, site_u = scene.clamp_pose(qi)
        assert np.linalg.norm(site_p - pi) <= 1e-5 + 1e-9
        assert site_u @ ui >= np.cos(1e-4 + 1e-9)
    near = posture_distance(q, posture)
    assert near[-1] < posture_distance(plain[-1:], posture)[0]
    assert near[-1] < near[0]
    # One posture per pose is accepted too.
    again, ok_again = track_poses(kin, p, u, HOME_Q, posture=np.tile(posture, (21, 1)))
    assert ok_again.all()
    np.testing.assert_array_equal(again, q)


def test_home_posture_turns_the_ring_axis_and_keeps_the_tool_down(kin) -> None:
    u = np.random.default_rng(83).normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    home = home_posture(kin, u)
    np.testing.assert_array_equal(home[:, :5], np.tile(HOME_Q[:5], (20, 1)))
    _, axis = (t.numpy() for t in tool_forward(kin, home))
    flat = u[:, :2] / np.linalg.norm(u[:, :2], axis=1, keepdims=True)
    np.testing.assert_allclose(axis[:, :2], flat, atol=1e-9)
    np.testing.assert_allclose(kin.forward(home).numpy()[:, 2, 2], -1.0, atol=1e-9)
    # HOME_Q's own axis gives HOME_Q back; a vertical axis too.
    u_home = tool_forward(kin, HOME_Q[None])[1].numpy()
    np.testing.assert_allclose(home_posture(kin, u_home), HOME_Q[None], atol=1e-12)
    np.testing.assert_array_equal(home_posture(kin, [0.0, 0.0, 1.0]), HOME_Q[None])
