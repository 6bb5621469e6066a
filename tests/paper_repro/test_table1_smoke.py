"""``paper_repro/table1.py`` with tiny arguments, run as a user runs it (a subprocess): the table
files it promises, the rows in Table 1's order, and a rerun that resumes instead of planning
again."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY_FIT = ["--n-states", "2000", "--chains", "1", "--warmup", "20", "--samples", "40",
            "--workers", "1", "--no-progress"]  # fmt: skip


def test_table1_smoke(tmp_path: Path, run_script: Callable, csv_rows: Callable) -> None:
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--n-poses", "1", "--pipes", "straight", "--methods", "human", "cbnirl", "dijkstra",
            "--etas", "0.001", "--chunk", "1", "--no-filmstrip", "--out", str(out),
            "--results", str(res), *TINY_FIT]  # fmt: skip
    run_script("table1.py", args)
    rows = csv_rows(res / "table1.csv")
    assert [r["method"] for r in rows] == ["TO+Human", "TO+CBN-IRL", "Dijkstra"]
    assert all(r["straight_n"] == "1" and r["straight"] in ("0/1", "1/1") for r in rows)
    assert rows[1]["subgoals"] and int(rows[1]["subgoals"]) >= 1
    assert rows[1]["straight_paper"] == "100/100"
    summary = json.loads((res / "table1.json").read_text())
    assert summary["sweep"]["done"] == 3 and summary["provenance"]["git_commit"] is not None
    assert set(summary["summary"]["fits"]) == {"cbnirl_eta=0.001"}
    assert "| TO+CBN-IRL | 0.001 |" in (res / "table1.md").read_text()
    assert (res / "table1.png").stat().st_size > 10_000
    assert (out / "fits" / "runs" / "cbnirl_eta=0.001" / "mode.json").is_file()
    run_script("table1.py", args)  # resumes: every fit and plan skipped
    assert json.loads((res / "table1.json").read_text())["sweep"]["skipped"] == 3


def test_table1_rejects_an_unknown_method(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "paper_repro" / "table1.py"), "--methods", "astar",
         "--out", str(tmp_path / "runs"), "--results", str(tmp_path / "res")],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "astar" in proc.stderr
    assert not (tmp_path / "runs").exists() and not (tmp_path / "res").exists()


@pytest.mark.slow
def test_table1_every_row_and_the_filmstrip(
    tmp_path: Path, run_script: Callable, csv_rows: Callable
) -> None:
    """Every method (MaxEnt and BN-IRL too) on two pipes, chunks of 2 poses, the filmstrip."""
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--n-poses", "3", "--pipes", "straight", "bend90", "--etas", "0.001", "--chunk", "2",
            "--maxent-iterations", "20", "--out", str(out), "--results", str(res),
            *TINY_FIT]  # fmt: skip
    run_script("table1.py", args, timeout=1800)
    rows = csv_rows(res / "table1.csv")
    labels = ["TO+Human", "TO+MaxEnt", "TO+BN-IRL", "TO+CBN-IRL", "Dijkstra"]
    assert [r["method"] for r in rows] == labels
    assert all(r["bend90_n"] == "3" for r in rows)
    assert (res / "table1_multibend.png").stat().st_size > 10_000
    assert (out / "maxent_reward.json").is_file()
    # 5 rows x 2 pipes x 2 chunks of the 3 poses
    assert len(list((out / "plans" / "tasks").glob("*.json"))) == 20


def test_table1_no_plan_without_plans_says_so(tmp_path: Path) -> None:
    """``--no-plan`` on a sweep folder that never planned: the fits run and are kept, and the
    script exits 2 naming the empty plans folder instead of a traceback."""
    out = tmp_path / "runs"
    args = ["--n-poses", "1", "--pipes", "straight", "--methods", "cbnirl", "--etas", "0.001",
            "--no-plan", "--no-filmstrip", "--out", str(out), "--results",
            str(tmp_path / "res"), *TINY_FIT]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, str(ROOT / "paper_repro" / "table1.py"), *args],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "--no-plan" in proc.stderr and "plans" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert (out / "fits" / "runs" / "cbnirl_eta=0.001" / "mode.json").is_file()
    assert not (tmp_path / "res").exists()
