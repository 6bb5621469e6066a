"""The arm scene: the clamp site equals the differentiable tool pose; contacts with table, pipe
and non-adjacent links are reported, adjacent ones are not; headless rendering; arm_xml."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless rendering

import matplotlib.image
import numpy as np
import pytest
import torch

from cbnirl.sim.arm.ik import solve_ik, tool_forward
from cbnirl.sim.arm.scene import (
    CLAMP_MOUNT,
    HOME_Q,
    ArmScene,
    arm_scene_mjcf,
    save_png,
)
from cbnirl.sim.arm.ur5e import UR5E_LIMITS, ur5e_mjcf
from cbnirl.sim.pipe.tube import BUILTIN_PIPES, load_pipe

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def scene() -> ArmScene:
    return ArmScene(load_pipe("straight"))


def _configs(seed: int, n: int) -> np.ndarray:
    lo, hi = np.array(UR5E_LIMITS).T
    return np.random.default_rng(seed).uniform(
        np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, 6)
    )


def test_mount_puts_the_ring_axis_across_the_tool_axis() -> None:
    rot, centre = CLAMP_MOUNT[:3, :3], CLAMP_MOUNT[:3, 3]
    assert np.allclose(rot @ rot.T, np.eye(3)) and np.linalg.det(rot) == pytest.approx(1.0)
    assert np.allclose(rot[:, 2], [1, 0, 0]) and np.allclose(centre, [0, 0, 0.16])


def test_tool_forward_equals_the_clamp_site(scene, kin) -> None:
    q = _configs(23, 50)
    p, u = (t.numpy() for t in tool_forward(kin, q))
    for qi, pi, ui in zip(q, p, u, strict=True):
        site_p, site_u = scene.clamp_pose(qi)
        assert np.linalg.norm(site_p - pi) <= 1e-6
        assert np.arccos(np.clip(site_u @ ui, -1.0, 1.0)) <= 1e-6


def test_home_pose_is_clear_of_table_and_every_built_in_pipe() -> None:
    for name in BUILTIN_PIPES:
        assert ArmScene(load_pipe(name)).collisions(HOME_Q) == [], name


def test_adjacent_links_and_the_clamp_on_its_link_do_not_count(scene) -> None:
    # Stretched out upright, consecutive capsules overlap at every joint: nothing else touches.
    # (Stretched flat, q = 0, the clamp hangs 3 mm into the table top, 0.9 m behind the base.)
    assert not scene.in_collision(np.array([0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0]))


def test_folded_elbow_is_a_self_collision(scene) -> None:
    pairs = {frozenset(c[:2]) for c in scene.collisions([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])}
    assert frozenset({"link1", "link3"}) in pairs or frozenset({"link2", "link4"}) in pairs


def test_clamp_pushed_into_the_table_collides(scene, kin) -> None:
    res = solve_ik(kin, [0.5, 0.0, 0.02], [0.0, 1.0, 0.0], HOME_Q)
    assert res.success[0]
    hits = scene.collisions(res.q[0])
    assert any("table" in pair[:2] and ("clamp" in pair[0] + pair[1]) for pair in hits)
    assert all(dist <= 0 for *_, dist in hits)


def test_no_link_passes_under_the_table(scene) -> None:
    # Shoulder lifted down, elbow folded back up: the elbow is 0.2-0.3 m under the table's top
    # (a configuration IK reaches, which a thin table slab would count as collision free).
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(1.1, 1.4), -2.2, -1.8, 0.4, 2.1])
        scene.set_q(q)
        assert scene.data.xpos[scene.model.body("link3").id, 2] < -0.15
        assert any("table" in pair[:2] for pair in scene.collisions(q)), q


def test_clamp_through_the_pipe_wall_collides(kin) -> None:
    scene = ArmScene(load_pipe("straight"))
    mid = scene.pipe.centerline.mean(axis=0)
    # The ring's axis across the pipe: the ring cuts through it.
    res = solve_ik(kin, mid, [1.0, 0.0, 0.0], HOME_Q)
    assert res.success[0]
    assert any(pair[0].startswith("pipe") for pair in scene.collisions(res.q[0]))


def test_render_is_an_image_of_the_requested_size(scene, tmp_path) -> None:
    image = scene.render(HOME_Q)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    assert image.std() > 5
    path = scene.pipe.centerline + [0.0, 0.0, 0.1]
    small = scene.render(HOME_Q, width=320, height=200, path_points=path)
    assert small.shape == (200, 320, 3) and small.std() > 5
    out = save_png(small, tmp_path / "scene.png")
    assert matplotlib.image.imread(out).shape[:2] == (200, 320)
    assert [p.name for p in tmp_path.iterdir()] == ["scene.png"]  # no temporary file left


def test_the_mjcf_loads_with_sites_and_camera() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(arm_scene_mjcf(load_pipe("bend90")))
    assert {model.site(i).name for i in range(model.nsite)} >= {"flange", "clamp"}
    assert model.camera("workspace").id >= 0 and model.geom("table").id >= 0


def test_arm_xml_is_composed_like_the_built_in_arm(tmp_path, scene) -> None:
    path = tmp_path / "arm.xml"
    path.write_text(ur5e_mjcf())
    other = ArmScene(load_pipe("straight"), arm_xml=path)
    for q in _configs(29, 5):
        assert np.allclose(other.clamp_pose(q)[0], scene.clamp_pose(q)[0], atol=1e-12)


def test_arm_xml_without_a_flange_site_names_the_file(tmp_path) -> None:
    path = tmp_path / "no_flange.xml"
    path.write_text(ur5e_mjcf().replace('name="flange"', 'name="tool"'))
    with pytest.raises(ValueError, match="no_flange.xml"):
        ArmScene(arm_xml=path)
