"""``cbnirl predict``: trajectory CSV, a JSON record, metrics as the last output line; the
predicted trajectory runs as an agent in the Gymnasium environment; bad input exits 2."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cbnirl.sim.plane.envs  # noqa: F401 - registers the environments
from cbnirl.analysis.cli.main import main
from cbnirl.sim.plane.agents import WaypointAgent, run_agent

FIT = ["--world", "sinusoid", "--n-states", "1200", "--samples", "60", "--warmup", "20",
       "--chains", "2", "--no-progress"]  # fmt: skip
NEW = "sinusoid:h=2.5,w=2,theta0=1"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fit") / "run"
    assert main(["fit", *FIT, "--seed", "1", "--out", str(out)]) == 0
    return out


def _predict(run_dir: Path, out: Path, *extra: str) -> int:
    args = ["predict", str(run_dir), "--world", NEW, "--n-states", "1200", "--out", str(out)]
    return main([*args, "--no-progress", *extra])


def test_predict_writes_csv_and_record_and_prints_metrics_last(run_dir, tmp_path, capsys):
    out = tmp_path / "pred.csv"
    assert _predict(run_dir, out, "--seed", "4", "--plot", str(tmp_path / "p.png")) == 0
    metrics = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {"steps", "reached_goal", "collisions", "dtw", "dtw_per_point"} <= set(metrics)
    assert metrics["collisions"] == 0 and metrics["dtw"] > 0
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["x", "y"] and len(rows) - 1 == metrics["steps"] + 1
    assert np.allclose([float(v) for v in rows[1]], [5.0, 30.0 + 2.5 * 2.5 * np.sin(1.0)], atol=3)
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["config"]["predict"]["seed"] == 4 and record["provenance"]["versions"]
    assert record["metrics"] == metrics and (tmp_path / "p.png").stat().st_size > 10_000


def test_same_seed_same_trajectory(run_dir, tmp_path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert _predict(run_dir, a) == 0 and _predict(run_dir, b) == 0
    assert a.read_text() == b.read_text()


def test_the_prediction_runs_as_an_agent_in_the_gym_environment(run_dir, tmp_path) -> None:
    out = tmp_path / "pred.csv"
    assert _predict(run_dir, out) == 0
    path = np.loadtxt(out, delimiter=",", skiprows=1)
    env = gym.make("cbnirl/Passage-v0", world=NEW)
    positions, info = run_agent(env, WaypointAgent(path, max_step=2.0), seed=0)
    assert info["blocked"] == 0 and info["reached_goal"]
    assert np.allclose(positions[0], path[0])


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"world": "semicircle"}, "differ from the training"),
        ({"world": "nowhere.json"}, "nowhere.json"),
        ({"run": "missing"}, "not a cbnirl run directory"),
        ({"out": "pred.txt"}, "expected a .csv"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(run_dir, tmp_path, capsys, change, needle):
    run = tmp_path / change["run"] if "run" in change else run_dir
    out = tmp_path / change.get("out", "pred.csv")
    args = ["predict", str(run), "--world", change.get("world", NEW), "--out", str(out)]
    assert main([*args, "--n-states", "600", "--no-progress"]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_an_incomplete_run_directory_is_named(run_dir, tmp_path, capsys) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text((run_dir / "config.json").read_text())
    (broken / "posterior.nc").write_bytes(b"not netcdf")
    assert main(["predict", str(broken), "--world", NEW, "--out", str(tmp_path / "x.csv")]) == 2
    assert "posterior.nc" in capsys.readouterr().err


def test_existing_output_needs_force(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "pred.csv"
    out.write_text("keep me")
    assert _predict(run_dir, out) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "keep me"
