"""IK of the clamp's 5D pose: the tool Jacobian equals finite differences; random reachable
poses are solved, every reported success checked against MuJoCo; unreachable poses fail;
tracking a line stays continuous. Fresh random inputs, fixed seeds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cbnirl.sim.arm_scene import CLAMP_MOUNT, HOME_Q, ArmScene
from cbnirl.sim.ik import solve_ik, tool_forward, tool_jacobian, track_poses
from cbnirl.sim.kinematics import ArmKinematics
from cbnirl.sim.ur5e import UR5E_LIMITS

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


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
