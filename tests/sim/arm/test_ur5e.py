"""The UR5e model: MuJoCo's kinematics equal the DH ones; the pytorch-kinematics chain equals
MuJoCo's flange site; Jacobians equal finite differences. Fresh random configurations."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.ur5e import UR5E_DH, UR5E_LIMITS, dh_forward, ur5e_mjcf

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    m = mujoco.MjModel.from_xml_string(ur5e_mjcf())
    return m, mujoco.MjData(m)


def _site_pose(model, q: np.ndarray) -> np.ndarray:
    m, d = model
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    sid = m.site("flange").id
    out = np.eye(4)
    out[:3, :3] = d.site_xmat[sid].reshape(3, 3)
    out[:3, 3] = d.site_xpos[sid]
    return out


def _configs(seed: int, n: int) -> np.ndarray:
    lo, hi = np.array(UR5E_LIMITS).T
    return np.random.default_rng(seed).uniform(
        np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, 6)
    )


def test_zero_pose_is_ur_s_published_one() -> None:
    d, a = UR5E_DH.d, UR5E_DH.a
    expected = [a[1] + a[2], -(d[3] + d[5]), d[0] - d[4]]
    assert dh_forward(np.zeros(6))[:3, 3] == pytest.approx(expected, abs=1e-12)


def test_model_has_six_limited_hinges(model) -> None:
    m, _ = model
    assert m.njnt == 6 and all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    assert np.allclose(m.jnt_range, np.array(UR5E_LIMITS)) and all(m.jnt_limited)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mujoco_forward_kinematics_equal_dh(model, seed: int) -> None:
    for q in _configs(seed, 20):
        assert np.abs(_site_pose(model, q) - dh_forward(q)).max() < 1e-12


def test_differentiable_chain_equals_mujoco_flange(model) -> None:
    q = _configs(7, 50)
    poses = ArmKinematics().forward(q).numpy()
    assert poses.shape == (50, 4, 4)
    for qi, pose in zip(q, poses, strict=True):
        ref = _site_pose(model, qi)
        assert np.abs(pose[:3, 3] - ref[:3, 3]).max() <= 1e-6
        assert np.abs(pose[:3, :3] - ref[:3, :3]).max() <= 1e-6


def test_jacobian_equals_finite_differences(model) -> None:
    q = _configs(11, 5)
    jac = ArmKinematics().jacobian(q).numpy()
    eps = 1e-6
    for qi, ji in zip(q, jac, strict=True):
        num = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            hi, lo = _site_pose(model, qi + dq), _site_pose(model, qi - dq)
            num[:3, j] = (hi[:3, 3] - lo[:3, 3]) / (2 * eps)
            # Angular velocity from the rotation's derivative: skew(w) = dR R^T.
            skew = (hi[:3, :3] - lo[:3, :3]) / (2 * eps) @ _site_pose(model, qi)[:3, :3].T
            num[3:, j] = [skew[2, 1], skew[0, 2], skew[1, 0]]
        assert np.abs(ji - num).max() < 1e-6
