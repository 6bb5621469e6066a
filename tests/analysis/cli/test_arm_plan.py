"""``cbnirl arm plan``: a results file with provenance, the summary as the last output line,
chunks of a sample that are the same poses, and bad input exiting 2 with nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cbnirl.analysis.cli.main import main
from cbnirl.analysis.jobs.arm_plan import initial_poses, plan_initial_poses, summarise

TINY = ["--n-states", "2000", "--chains", "1", "--warmup", "20", "--samples", "40",
        "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("arm") / "run"
    assert main(["arm", "fit", "--pipe", "straight", *TINY, "--out", str(out)]) == 0
    return out


def _plan(*args: str) -> int:
    return main(["arm", "plan", *args, "--no-progress"])


def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_learned_plan_writes_results_and_prints_a_json_line(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "plans.json"
    args = [str(run_dir), "--pipe", "straight", "--initial-poses", "3", "--poses", "1"]
    assert _plan(*args, "--out", str(out)) == 0
    line = _last_json(capsys)
    assert line["method"] == "learned" and line["label"] == "TO+CBN-IRL"
    assert line["pipe"] == "straight" and line["n"] == 1 and 0 <= line["successes"] <= 1
    data = json.loads(out.read_text())
    (pose,) = data["poses"]
    assert pose["index"] == 1 and pose["legs"] == len(pose["leg_sqp_seconds"]) > 0
    assert len(pose["leg_qp_solves"]) == pose["legs"] and min(pose["leg_qp_solves"]) >= 1
    assert pose["success"] == (pose["reason"] == "")
    assert data["summary"]["successes"] == line["successes"]
    assert data["fit"]["method"] == "cbnirl-subsets" and data["fit"]["n_subgoals"] >= 1
    assert data["config"]["n_poses"] == 3 and data["config"]["pose_indices"] == [1]
    prov = data["provenance"]
    assert prov["seed"] == 0 and prov["versions"]["numpy"] and "git_commit" in prov
    # The pose planned is pose 1 of the 3-pose sample.
    _, poses = initial_poses("straight", 3, 0)
    np.testing.assert_allclose(pose["start"], poses.states[1])


def test_dijkstra_needs_no_run(tmp_path, capsys) -> None:
    out = tmp_path / "dij.json"
    args = ["--pipe", "straight", "--initial-poses", "1", "--method", "dijkstra"]
    cache = tmp_path / "roadmaps"
    assert _plan(*args, "--n-states", "1500", "--roadmap-cache", str(cache), "--out", str(out)) == 0
    line = _last_json(capsys)
    assert line["label"] == "Dijkstra" and line["n"] == 1
    assert len(list(cache.glob("*.npz"))) == 1  # the pose's roadmap, for the other methods
    assert json.loads(out.read_text())["poses"][0]["legs"] == 0  # no SQP legs: IK along a path


def test_existing_out_needs_force(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "plans.json"
    out.write_text("{}")
    args = [str(run_dir), "--pipe", "straight", "--initial-poses", "1", "--out", str(out)]
    assert _plan(*args) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "--force" in err
    assert out.read_text() == "{}"


def _not_a_run(tmp_path: Path) -> Path:
    folder = tmp_path / "empty_run"
    folder.mkdir()
    return folder


BAD = {
    "unknown pipe": (["--pipe", "zigzag"], "zigzag"),
    "no poses": (["--initial-poses", "0"], "--initial-poses"),
    "unknown method": (["--method", "astar"], "--method"),
    "pose out of range": (["--initial-poses", "3", "--poses", "0,3"], "--poses"),
    "not a json out": (["--out-suffix", ".csv"], "--out"),
    "tiny roadmap": (["--n-states", "10"], "--n-states"),
    "reward without maxent": (["--reward", "r.json"], "--reward"),
    "roadmap cache is a file": (["--roadmap-cache", __file__], "--roadmap-cache"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_options_exit_2_and_write_nothing(case, run_dir, tmp_path, capsys) -> None:
    extra, word = BAD[case]
    suffix = extra[1] if extra[0] == "--out-suffix" else ".json"
    extra = [] if extra[0] == "--out-suffix" else extra
    out = tmp_path / f"plans{suffix}"
    args = [str(run_dir), "--pipe", "straight", "--initial-poses", "2", "--out", str(out)]
    assert _plan(*args, *extra) == 2
    assert word in capsys.readouterr().err
    assert not out.exists()


def test_run_dir_that_is_not_a_run_exits_2(tmp_path, capsys) -> None:
    folder, out = _not_a_run(tmp_path), tmp_path / "plans.json"
    assert _plan(str(folder), "--pipe", "straight", "--out", str(out)) == 2
    assert str(folder) in capsys.readouterr().err
    assert not out.exists()


def test_the_method_choices_are_the_registrys(tmp_path, capsys) -> None:
    from cbnirl.analysis.methods import arm_plan_methods

    out = tmp_path / "plans.json"
    assert _plan("--pipe", "straight", "--method", "astar", "--out", str(out)) == 2
    assert f"expected one of {', '.join(arm_plan_methods())}" in capsys.readouterr().err


def test_2d_run_is_not_an_arm_run(tmp_path, capsys) -> None:
    run = tmp_path / "run2d"
    fit = ["fit", "--world", "semicircle", "--n-states", "800", "--chains", "1", "--warmup",
           "5", "--samples", "10", "--no-progress", "--out", str(run)]  # fmt: skip
    assert main(fit) == 0
    capsys.readouterr()
    out = tmp_path / "plans.json"
    assert _plan(str(run), "--pipe", "straight", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert str(run) in err and "2D" in err
    assert not out.exists()


def test_maxent_reward_that_is_not_one_exits_2(tmp_path, capsys) -> None:
    reward, out = tmp_path / "reward.json", tmp_path / "plans.json"
    reward.write_text(json.dumps({"weights": [1.0]}))
    args = ["--pipe", "straight", "--method", "maxent", "--reward", str(reward)]
    assert _plan(*args, "--out", str(out)) == 2
    assert str(reward) in capsys.readouterr().err
    assert not out.exists()


def test_learned_without_a_run_exits_2(tmp_path, capsys) -> None:
    out = tmp_path / "plans.json"
    assert _plan("--pipe", "straight", "--out", str(out)) == 2
    assert "RUN_DIR" in capsys.readouterr().err
    assert not out.exists()


def test_summary_of_records() -> None:
    rec = {"success": True, "reason": "", "seconds": 2.0, "reached_far_end": True,
           "threaded": True, "leg_sqp_seconds": [0.5, 1.5]}  # fmt: skip
    bad = {**rec, "success": False, "reason": "leg 2 (band): not converged (iteration limit): x",
           "seconds": 4.0, "leg_sqp_seconds": [3.0]}  # fmt: skip
    s = summarise([rec, bad, bad])
    assert (s["successes"], s["n"], s["median_seconds"], s["legs"]) == (1, 3, 4.0, 4)
    assert s["median_leg_sqp_seconds"] == 2.25
    assert s["failures"] == {"leg 2 (band): not converged (iteration limit)": 2}
    assert s["widened"] == 0  # records without leg_zeta_scale count as not widened
    wide = {**rec, "leg_zeta_scale": [1.0, 1.5]}
    failed_wide = {**bad, "leg_zeta_scale": [1.5]}  # only successes count
    assert (
        summarise([rec, wide, failed_wide, {**rec, "leg_zeta_scale": [1.0, 1.0]}])["widened"] == 1
    )


def test_table1_rows_and_markdown_say_which_successes_were_widened() -> None:
    from cbnirl.analysis.experiments.table1 import markdown, table_rows

    cells = {("cbnirl_eta=10", "bend180"): {"summary": {"successes": 90, "n": 100, "widened": 7}},
             ("human", "bend180"): {"summary": {"successes": 3, "n": 100}}}  # fmt: skip
    rows = table_rows(cells, [("human", None), ("cbnirl", 10.0)], ("bend180",), {})
    assert [r["bend180_widened"] for r in rows] == [0, 7]
    text = markdown(rows, ("bend180",), "note")
    assert "widened (PlanConfig.widen): TO+CBN-IRL 10.0 on bend180: 7" in text
    assert "widened (PlanConfig.widen): none" in markdown(rows[:1], ("bend180",), "note")


def test_job_rejects_a_changed_run(run_dir) -> None:
    with pytest.raises(ValueError, match="digest"):
        plan_initial_poses(str(run_dir), "straight", 1, 0, digest="0" * 64)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["human", "maxent"])
def test_baselines_plan(method, run_dir, tmp_path, capsys) -> None:
    out = tmp_path / f"{method}.json"
    args = [str(run_dir), "--pipe", "bend90", "--initial-poses", "2", "--method", method]
    assert _plan(*args, "--out", str(out)) == 0
    line = _last_json(capsys)
    assert line["n"] == 2 and line["label"] in ("TO+Human", "TO+MaxEnt")
    data = json.loads(out.read_text())
    if method == "maxent":  # the fitted reward is kept, and reused with --reward
        assert data["reward"]["format"].startswith("cbnirl-tool-reward")
        again = tmp_path / "again.json"
        args = ["--pipe", "bend90", "--initial-poses", "2", "--poses", "0", "--method", method]
        assert _plan(*args, "--reward", str(out), "--out", str(again)) == 0
        first = json.loads(again.read_text())["poses"][0]
        assert first["success"] == data["poses"][0]["success"]
