"""The command line: outputs, provenance, and bad input (exit 2, a clear message, no output)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cbnirl.analysis.cli.main import main
from cbnirl.sim.plane.builtins import semicircle_dict, sinusoid

SMALL = ["--n-states", "2500", "--no-progress"]


def _write(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data))
    return path


def test_world_make_writes_a_loadable_builtin(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    assert (
        main(
            [
                "world",
                "make",
                "sinusoid",
                "--h",
                "2",
                "--w",
                "1",
                "--theta0",
                "0.5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    ref = sinusoid(2, 1, 0.5)
    np.testing.assert_allclose(data["walls"][0], ref.walls[0])
    assert data["type"] == "passage"


def test_world_make_refuses_to_overwrite(tmp_path: Path, capsys) -> None:
    out = tmp_path / "s.json"
    out.write_text("keep me")
    assert main(["world", "make", "semicircle", "--out", str(out)]) == 2
    assert out.read_text() == "keep me"
    assert "exists" in capsys.readouterr().err


def test_world_show_writes_png(tmp_path: Path) -> None:
    out = tmp_path / "w.png"
    assert main(["world", "show", "semicircle", *SMALL, "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_precompute_writes_summary_with_provenance(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert (
        main(
            ["precompute", "semicircle", *SMALL, "--seed", "3", "--save-tables", "--out", str(out)]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    prov = summary["provenance"]
    assert prov["seed"] == 3
    assert prov["config"]["problem"]["roadmap"]["n_states"] == 2500
    assert prov["versions"]["numpy"] == np.__version__
    assert "git_commit" in prov
    assert (
        summary["qstar"]["solves"] == summary["qstar"]["constraints"] * summary["qstar"]["subgoals"]
    )
    assert summary["constraints"]["candidates"] == ["wall0_min_dist", "wall0_dist_centre"]
    assert (out / "overview.png").stat().st_size > 10_000
    tables = np.load(out / "qtables.npz")
    assert tables["q_obs"].shape[:2] == (
        summary["qstar"]["constraints"],
        summary["qstar"]["subgoals"],
    )
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_precompute_is_deterministic(tmp_path: Path) -> None:
    runs = []
    for name in ("a", "b"):
        assert (
            main(
                [
                    "precompute",
                    "sinusoid",
                    *SMALL,
                    "--seed",
                    "5",
                    "--save-tables",
                    "--out",
                    str(tmp_path / name),
                ]
            )
            == 0
        )
        runs.append(np.load(tmp_path / name / "qtables.npz"))
    np.testing.assert_array_equal(runs[0]["q_obs"], runs[1]["q_obs"])
    np.testing.assert_array_equal(runs[0]["masks"], runs[1]["masks"])


def test_precompute_refuses_existing_output(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    assert main(["precompute", "semicircle", *SMALL, "--out", str(out)]) == 2
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    assert "--force" in capsys.readouterr().err


def _bad_worlds() -> dict[str, tuple[dict, str]]:
    base = semicircle_dict()
    passage = sinusoid().to_dict()

    def edit(data: dict, **changes) -> dict:
        return {**data, **changes}

    missing = dict(base)
    del missing["goal"]
    typo = dict(base)
    typo["strat"] = typo.pop("start")
    return {
        "missing": (missing, "goal"),
        "typo": (typo, "strat"),
        "three_walls": (edit(passage, walls=passage["walls"] + passage["walls"][:1]), "walls"),
        "nan": (edit(base, start=[math.nan, 15.0]), "start"),
        "inf_bounds": (edit(base, bounds=[0, 0, math.inf, 60]), "bounds"),
        "start_in_wall": (edit(base, start=[30.0, 41.4]), "start"),
        "goal_outside": (edit(base, goal=[70.0, 15.0]), "goal"),
        "start_is_goal": (edit(base, goal=[8.0, 15.0]), "goal"),
        "bad_type": (edit(base, type="maze"), "type"),
    }


@pytest.mark.parametrize("case", sorted(_bad_worlds()))
def test_bad_world_file_exit_2_and_nothing_written(case: str, tmp_path: Path, capsys) -> None:
    data, field = _bad_worlds()[case]
    path = _write(tmp_path / f"{case}.json", data)
    out = tmp_path / "run"
    assert main(["precompute", str(path), *SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and f"'{field}'" in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


@pytest.mark.parametrize(
    ("name", "content", "field"),
    [
        ("one.csv", "x,y\n8,15\n", "<shape>"),
        ("three.csv", "x,y,z\n8,15,0\n9,16,0\n", "<shape>"),
        ("nan.csv", "x,y\n8,15\nnan,16\n", "row 1"),
        ("header.csv", "a,b\n8,15\n9,16\n", "<header>"),
        ("outside.csv", "x,y\n8,15\n99,16\n", "row 1"),
        ("demo.txt", "x,y\n8,15\n9,16\n", "<file>"),
    ],
)
def test_bad_demo_file_exit_2(name: str, content: str, field: str, tmp_path: Path, capsys) -> None:
    demo = tmp_path / name
    demo.write_text(content)
    out = tmp_path / "run"
    assert main(["precompute", "semicircle", "--demo", str(demo), *SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(demo) in err and field in err
    assert not out.exists()


def test_unconnectable_world_exit_2(tmp_path: Path, capsys) -> None:
    data = semicircle_dict()
    data["walls"] = [[[30.0, -1.0], [30.0, 61.0]]]
    data["bounds"] = [0.0, 0.0, 60.0, 60.0]
    data.pop("demo")
    data["demo"] = [[8.0, 15.0], [52.0, 15.0]]
    path = _write(tmp_path / "split.json", data)
    out = tmp_path / "run"
    assert main(["world", "show", str(path), *SMALL, "--out", str(out / "x.png")]) == 2
    assert "could not be connected" in capsys.readouterr().err
    assert not out.exists()


def test_console_script_exit_code(tmp_path: Path) -> None:
    """The installed ``cbnirl`` entry point returns 2 on bad input, with no traceback."""
    exe = Path(sys.executable).with_name("cbnirl")
    bad = _write(tmp_path / "bad.json", {"type": "walls"})
    run = subprocess.run([str(exe), "world", "show", str(bad)], capture_output=True, text=True)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert "bad.json" in run.stderr and "required field is missing" in run.stderr
