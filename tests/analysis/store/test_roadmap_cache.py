"""The roadmap cache: a roadmap read back is the built one bit for bit, the key tells worlds,
settings and code apart, a bad file is rebuilt, and plans with the cache equal plans without."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import cbnirl.analysis.store.roadmap_cache as rc
from cbnirl.analysis.jobs.arm_fit import arm_fit_config, fit_arm
from cbnirl.analysis.jobs.arm_plan import initial_poses, plan_initial_poses
from cbnirl.analysis.store.run import save_run
from cbnirl.sim.pipe.world import load_pipe_world
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig, build_tool_roadmap

SMALL = ToolRoadmapConfig(n_states=800, seed=5)
FIELDS = ("states", "neighbors", "features", "collision")


@pytest.fixture(scope="module")
def world():
    return load_pipe_world("bend90")


@pytest.fixture(scope="module")
def built(world):
    return build_tool_roadmap(world, SMALL, progress=False)


def _same(a, b) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert (a.feature_names, a.start, a.goal) == (b.feature_names, b.start, b.goal)


def test_a_saved_roadmap_loads_back_bit_for_bit(built, tmp_path) -> None:
    path = rc.save_roadmap(tmp_path / "r.npz", built)
    _same(rc.load_roadmap(path), built)
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left nothing behind


def test_the_second_call_reads_the_file(world, built, tmp_path, monkeypatch) -> None:
    build = rc.cached_builder(tmp_path / "cache")
    _same(build(world, SMALL, progress=False), built)
    (path,) = (tmp_path / "cache").glob("*.npz")

    def fail(*args, **kwargs):
        raise AssertionError("built again")

    monkeypatch.setattr(rc, "build_tool_roadmap", fail)
    _same(build(world, SMALL, progress=False), built)
    assert list((tmp_path / "cache").glob("*.npz")) == [path]


def test_the_key_tells_worlds_settings_and_code_apart(world, monkeypatch) -> None:
    key = rc.roadmap_key(world, SMALL)
    assert key == rc.roadmap_key(load_pipe_world("bend90"), SMALL)
    assert key != rc.roadmap_key(world, ToolRoadmapConfig(n_states=800, seed=6))
    assert key != rc.roadmap_key(load_pipe_world("straight"), SMALL)
    moved = world.start.copy()
    moved[0] = np.nextafter(moved[0], np.inf)  # one ulp: another world
    assert key != rc.roadmap_key(dataclasses.replace(world, start=moved), SMALL)
    monkeypatch.setattr(rc, "code_digest", lambda: "other code")
    assert key != rc.roadmap_key(world, SMALL)


def test_an_unreadable_file_is_rebuilt_with_a_warning(world, built, tmp_path) -> None:
    folder = tmp_path / "cache"
    folder.mkdir()
    path = folder / f"{rc.roadmap_key(world, SMALL)}.npz"
    path.write_bytes(b"not a roadmap")
    with pytest.warns(UserWarning, match="unreadable cached roadmap"):
        again = rc.cached_builder(folder)(world, SMALL, progress=False)
    _same(again, built)
    _same(rc.load_roadmap(path), built)


def _plans(result: dict) -> list[dict]:
    drop = ("seconds", "plan_seconds", "leg_sqp_seconds")
    return [{k: v for k, v in pose.items() if k not in drop} for pose in result["poses"]]


def test_plans_with_the_cache_equal_plans_without(tmp_path) -> None:
    run = tmp_path / "run"
    cfg = arm_fit_config(chains=1, warmup=20, samples=40)  # `arm fit`'s, tiny
    save_run(fit_arm(load_pipe_world("straight"), None, cfg, 2000, progress=False), run)
    cache = tmp_path / "roadmaps"
    args = (str(run), "bend90", 2, 0)
    plain = plan_initial_poses(*args, "learned", [1], 1500)
    cached = plan_initial_poses(*args, "learned", [1], 1500, roadmap_cache=str(cache))
    assert len(list(cache.glob("*.npz"))) == 1
    # Dijkstra with the same roadmap settings reads the learned plan's roadmap.
    dij = plan_initial_poses(*args, "dijkstra", [1], 1500, roadmap_cache=str(cache))
    assert len(list(cache.glob("*.npz"))) == 1
    again = plan_initial_poses(*args, "learned", [1], 1500, roadmap_cache=str(cache))
    assert json.dumps(_plans(plain)) == json.dumps(_plans(cached)) == json.dumps(_plans(again))
    assert json.dumps(_plans(dij)) == json.dumps(
        _plans(plan_initial_poses(*args, "dijkstra", [1], 1500))
    )
    _, poses = initial_poses("bend90", 2, 0)
    assert cached["poses"][0]["start"] == poses.states[1].tolist()
