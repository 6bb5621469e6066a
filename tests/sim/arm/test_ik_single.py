"""The numpy single-target IK on MuJoCo's kinematics against the batched torch solver."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch

from cbnirl.sim.arm import ik, ik_single
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import CLAMP_MOUNT, HOME_Q


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def _poses(kin: ArmKinematics, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    jac, pose = kin.tool_jacobian(torch.as_tensor(q), CLAMP_MOUNT)
    return jac.numpy(), pose[:, :3, 3].numpy(), pose[:, :3, 2].numpy()


def test_the_clamp_site_matches_torch_and_finite_differences(kin) -> None:
    tk = ik_single.tool_kinematics()
    q = np.random.default_rng(20).uniform(-2.5, 2.5, (8, 6))
    jac_t, p_t, u_t = _poses(kin, q)
    for i in range(len(q)):
        jac, p, u = tk.jacobian(q[i])
        # pytorch-kinematics and MuJoCo read the same MJCF; they agree to ~1e-8 m.
        np.testing.assert_allclose(p, p_t[i], atol=1e-7)
        np.testing.assert_allclose(u, u_t[i], atol=1e-12)
        np.testing.assert_allclose(jac, jac_t[i], atol=1e-7)
        h = 1e-6
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            (_, pp, up), (_, pm, um) = tk.jacobian(q[i] + dq), tk.jacobian(q[i] - dq)
            np.testing.assert_allclose((pp - pm) / (2 * h), jac[:3, j], atol=1e-7)
            # The axis turns as omega x u.
            np.testing.assert_allclose((up - um) / (2 * h), np.cross(jac[3:, j], u), atol=1e-7)


@pytest.mark.parametrize("posture", [False, True])
def test_solve_one_is_solve_ik_without_restarts(kin, posture) -> None:
    rng = np.random.default_rng(21 + posture)
    tk = ik_single.tool_kinematics()
    target_q = np.array(HOME_Q) + rng.normal(0, 0.4, (12, 6))
    _, p, u = _poses(kin, target_q)
    starts = target_q + rng.normal(0, 0.3, target_q.shape)
    pulls = ik.home_posture(kin, u) if posture else [None] * len(p)
    reached = 0
    for k in range(len(p)):
        ref = ik.solve_ik(kin, p[k], u[k], starts[k], restarts=0, posture=pulls[k])
        q, ok, e_pos, e_ang, iterations = ik_single.solve_one(
            tk, p[k], u[k], starts[k], posture=pulls[k]
        )
        assert ok == bool(ref.success[0])
        assert iterations == int(ref.iterations[0])
        np.testing.assert_allclose(q, ref.q[0], atol=1e-6)
        if ok:
            assert e_pos <= 1e-5 and e_ang <= 1e-4
        reached += ok
    assert reached >= 8  # the comparison covers converged answers, not only failures


def test_track_poses_runs_on_mujoco_and_falls_back_to_torch_for_restarts(kin) -> None:
    rng = np.random.default_rng(23)
    q_path = np.array(HOME_Q) + np.cumsum(rng.normal(0, 0.05, (20, 6)), axis=0)
    _, p, u = _poses(kin, q_path)
    posture = ik.home_posture(kin, u)
    fast, ok_fast = ik.track_poses(kin, p, u, HOME_Q, posture=posture)
    ref, ok_ref = [], []
    q_prev = np.array(HOME_Q, float)
    for k in range(len(p)):
        r = ik.solve_ik(kin, p[k], u[k], q_prev, restarts=0, posture=posture[k])
        ref.append(r.q[0])
        ok_ref.append(bool(r.success[0]))
        q_prev = r.q[0] if r.success[0] else q_prev
    assert ok_fast.all() and ok_fast.tolist() == ok_ref
    np.testing.assert_allclose(fast, np.array(ref), atol=1e-6)
    # solve_ik's other arguments are accepted too (rng draws only restarts).
    again, _ = ik.track_poses(kin, p, u, HOME_Q, posture=posture, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(again, fast)
    slow, ok_slow = ik.track_poses(kin, p, u, HOME_Q, posture=posture, restarts=1)
    assert ok_slow.all()
    np.testing.assert_allclose(slow, fast, atol=1e-6)


def test_each_thread_has_its_own_model() -> None:
    seen = []
    worker = threading.Thread(target=lambda: seen.append(ik_single.tool_kinematics()))
    worker.start()
    worker.join()
    assert ik_single.tool_kinematics() is ik_single.tool_kinematics()
    assert seen[0] is not ik_single.tool_kinematics()
