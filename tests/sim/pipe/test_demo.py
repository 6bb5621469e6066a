"""Clamp demonstrations: pose arrays of three widths, demonstration files, the expert."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cbnirl.sim.errors import DemoError
from cbnirl.sim.pipe.demo import expert_tool_demo
from cbnirl.sim.pipe.tube import BUILTIN_PIPES, builtin_pipe
from cbnirl.sim.pipe.world import load_pipe_world, pipe_world
from cbnirl.sim.tool.demo import DEMO_STEP, load_tool_demo, tool_poses
from cbnirl.sim.tool.space import embed

HEADERS = {5: "x,y,z,polar,azimuth", 6: "x,y,z,ux,uy,uz", 7: "x,y,z,qw,qx,qy,qz"}


@pytest.fixture(scope="module")
def world():
    return pipe_world(builtin_pipe("straight"), weight=0.2)


def _three_forms(rng: np.random.Generator, n: int):
    """The same ``n`` poses as T x 5, T x 6 and T x 7 arrays, and their centres and unit axes."""
    p = rng.uniform(0.2, 0.6, (n, 3))
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    polar, azimuth = np.arccos(u[:, 2]), np.arctan2(u[:, 1], u[:, 0])
    # A rotation turning z onto u, after a random roll about z (the roll does not matter).
    z = np.array([0.0, 0.0, 1.0])
    turn = np.cross(z, u)
    turn /= np.linalg.norm(turn, axis=1, keepdims=True)
    rot = Rotation.from_rotvec(turn * np.arccos(u[:, 2])[:, None])
    rot = rot * Rotation.from_rotvec(np.outer(rng.uniform(0, 2 * np.pi, n), z))
    assert np.allclose(rot.as_matrix()[:, :, 2], u)
    xyzw = rot.as_quat()
    wxyz = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    wxyz *= rng.choice([-1.0, 1.0], (n, 1)) * rng.uniform(0.5, 2.0, (n, 1))
    forms = {
        5: np.column_stack([p, polar, azimuth]),
        6: np.column_stack([p, rng.uniform(0.1, 3.0, (n, 1)) * u]),
        7: np.column_stack([p, wxyz]),
    }
    return forms, p, u


def _write(path, array: np.ndarray, header: str | None = None):
    if path.suffix == ".npy":
        np.save(path, array)
    else:
        rows = [",".join(repr(float(v)) for v in row) for row in np.atleast_2d(array)]
        path.write_text("\n".join([header or HEADERS[array.shape[1]], *rows]) + "\n")
    return path


def test_the_three_widths_give_the_same_poses() -> None:
    rng = np.random.default_rng(30)
    forms, p, u = _three_forms(rng, 25)
    for weight in (0.1, 0.3):
        want = embed(p, u, weight)
        for width, array in forms.items():
            got = tool_poses(array, weight)
            assert got.shape == (25, 6)
            assert np.allclose(got, want, atol=1e-12), width


@pytest.mark.parametrize("width", [5, 6, 7])
@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_demo_files_load(world, tmp_path, width, suffix) -> None:
    rng = np.random.default_rng(31)
    forms, p, u = _three_forms(rng, 12)
    path = _write(tmp_path / f"demo{suffix}", forms[width])
    poses = load_tool_demo(path, world)
    assert np.allclose(poses, embed(p, u, world.weight), atol=1e-12)
    assert np.allclose(load_tool_demo(str(path), world), poses)


def test_csv_headers_need_x_then_y(world, tmp_path) -> None:
    rng = np.random.default_rng(32)
    forms, p, u = _three_forms(rng, 5)
    ok = _write(tmp_path / "ok.csv", forms[6], "x, y ,cz,a,b,c")  # only x, y are checked
    assert np.allclose(load_tool_demo(ok, world), embed(p, u, world.weight))
    bad = _write(tmp_path / "bad.csv", forms[6], "y,x,z,ux,uy,uz")
    with pytest.raises(DemoError, match="header") as err:
        load_tool_demo(bad, world)
    assert str(bad) in str(err.value)


def _bad_files(tmp_path):
    """(field, path) of files that must be refused: T x 4, T x 8, 1-D, fewer than 2 poses, NaN,
    a zero axis or quaternion, poses that do not move, a missing file, a wrong suffix."""
    rng = np.random.default_rng(33)
    forms, _, _ = _three_forms(rng, 6)
    zero_axis, zero_quat, nan = forms[6].copy(), forms[7].copy(), forms[6].copy()
    zero_axis[3, 3:] = 0.0
    zero_quat[2, 3:] = 0.0
    nan[4, 1] = np.nan
    still = np.tile(forms[6][:1], (5, 1))
    return [
        ("<shape>", _write(tmp_path / "w4.csv", forms[6][:, :4], "x,y,z,a")),
        ("<shape>", _write(tmp_path / "w4.npy", forms[6][:, :4])),
        ("<shape>", _write(tmp_path / "w8.npy", np.column_stack([forms[7], forms[7][:, :1]]))),
        ("<shape>", _write(tmp_path / "flat.npy", forms[6][0])),
        ("<shape>", _write(tmp_path / "one.csv", forms[6][:1])),
        ("<shape>", _write(tmp_path / "one.npy", forms[7][:1])),
        ("<shape>", _write(tmp_path / "none.csv", np.zeros((0, 6)), HEADERS[6])),
        ("row 4", _write(tmp_path / "nan.csv", nan)),
        ("row 4", _write(tmp_path / "nan.npy", nan)),
        ("row 3", _write(tmp_path / "zero.csv", zero_axis)),
        ("row 2", _write(tmp_path / "zeroq.npy", zero_quat)),
        ("<rows>", _write(tmp_path / "still.npy", still)),
        ("<file>", tmp_path / "missing.csv"),
        ("<file>", _write(tmp_path / "demo.npy", forms[6]).rename(tmp_path / "demo.txt")),
    ]


def test_bad_demo_files_are_named(world, tmp_path) -> None:
    for field, path in _bad_files(tmp_path):
        with pytest.raises(DemoError) as err:
            load_tool_demo(path, world)
        assert err.value.source == str(path) and str(path) in str(err.value)
        assert err.value.field == field, path.name


def test_bad_rows_name_the_row(world, tmp_path) -> None:
    rng = np.random.default_rng(34)
    forms, _, _ = _three_forms(rng, 6)
    array = forms[7].copy()
    array[4, 3:] = 0.0
    with pytest.raises(DemoError) as err:
        load_tool_demo(_write(tmp_path / "q.csv", array), world)
    assert err.value.field == "row 4"
    array = forms[5].copy()
    array[2, 0] = np.inf
    with pytest.raises(DemoError) as err:
        load_tool_demo(_write(tmp_path / "inf.npy", array), world)
    assert err.value.field == "row 2"


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_expert_demo_runs_from_start_to_goal(name) -> None:
    world = load_pipe_world(name)
    demo = expert_tool_demo(world)
    assert demo.ndim == 2 and demo.shape[1] == 6 and len(demo) > 50
    assert np.allclose(demo[0], world.start) and np.allclose(demo[-1], world.goal)
    assert np.allclose(np.linalg.norm(demo[:, 3:], axis=1), world.weight)
    steps = np.diff(demo, axis=0)
    # Positions move on straight legs, every DEMO_STEP at most (axes are renormalised chords:
    # see the strict xfail below for the pose-vector step).
    assert np.all(np.linalg.norm(steps[:, :3], axis=1) <= DEMO_STEP + 1e-9)
    assert np.all(np.linalg.norm(steps, axis=1) <= 1.05 * DEMO_STEP)
    assert np.all(np.linalg.norm(steps, axis=1) > 0.25 * DEMO_STEP)

    progress = world.features(demo)[:, 0]
    approach, opening = (
        int(np.argmin(np.linalg.norm(demo - pose, axis=1)))
        for pose in (world.approach, world.opening)
    )
    assert np.allclose(demo[approach], world.approach) and np.allclose(demo[opening], world.opening)
    assert 0 < approach < opening
    assert np.allclose(progress[approach : opening + 1], 0.0, atol=1e-12)
    assert np.all(np.diff(progress[opening:]) >= -1e-12)
    assert np.all(progress[opening + 1 :] > 0) and np.isclose(progress[-1], 1.0)


@pytest.mark.xfail(
    strict=True,
    reason="_segment interpolates the weighted axis on the chord and renormalises it, which "
    "stretches the middle steps of a turn by up to 1 / cos(turn / 2): about 4.4% over "
    "DEMO_STEP on the first leg (START_TILT 1.2 rad)",
)
def test_expert_demo_pose_steps_are_at_most_demo_step() -> None:
    demo = expert_tool_demo(load_pipe_world("straight"))
    assert np.linalg.norm(np.diff(demo, axis=0), axis=1).max() <= DEMO_STEP + 1e-9
