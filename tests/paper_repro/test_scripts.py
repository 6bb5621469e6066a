"""Smoke runs of every paper_repro script with tiny arguments (as a user runs them: a
subprocess), checking the files they promise and that a rerun resumes instead of recomputing."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

TINY_FIT = ["--chains", "1", "--warmup", "20", "--samples", "40", "--no-progress"]


def test_fig4_left_smoke(tmp_path: Path, run_script: Callable, csv_rows: Callable) -> None:
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--etas", "0.1", "1", "--methods", "cbnirl", "bnirl", "maxent", "--seeds", "1",
            "--n-states", "2500", "--out", str(out), "--results", str(res), "--workers", "1",
            *TINY_FIT]  # fmt: skip
    run_script("fig4_left.py", args)
    rows = csv_rows(res / "fig4_left.csv")
    assert {(r["method"], r["eta"]) for r in rows} == {
        ("cbnirl", "0.1"),
        ("cbnirl", "1.0"),
        ("bnirl", "0.1"),
        ("bnirl", "1.0"),
        ("maxent", ""),
    }
    assert all(float(r["dtw_total_mean"]) > 0 and float(r["floor_dtw_mean"]) > 0 for r in rows)
    assert (res / "fig4_left.png").stat().st_size > 10_000
    summary = json.loads((res / "fig4_left.json").read_text())
    assert summary["sweep"]["done"] == 5 and summary["provenance"]["versions"]
    again = run_script("fig4_left.py", args)  # resumes: every task skipped
    assert json.loads((res / "fig4_left.json").read_text())["sweep"]["skipped"] == 5, again.stdout


def test_fig4_right_smoke(tmp_path: Path, run_script: Callable, csv_rows: Callable) -> None:
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--passages", "3", "--etas", "0.1", "--n-states", "2000", "--out", str(out),
            "--results", str(res), "--workers", "1", *TINY_FIT]  # fmt: skip
    run_script("fig4_right.py", args)
    rows = csv_rows(res / "fig4_right.csv")
    assert {r["method"] for r in rows} == {"cbnirl", "bnirl"}
    assert all(r["passages"] == "3" for r in rows)
    assert (res / "fig4_right.png").stat().st_size > 10_000
    assert len(list((out / "passages" / "tasks").glob("*.json"))) == 3


def test_fig3_smoke(tmp_path: Path, run_script: Callable) -> None:
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--n-states", "2500", "--out", str(out), "--results", str(res), "--workers", "1",
            *TINY_FIT]  # fmt: skip
    proc = run_script("fig3.py", args)
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(summary) == {"semicircle_bnirl", "semicircle_cbnirl", "passage_bnirl",
                            "passage_cbnirl"}  # fmt: skip
    assert (res / "fig3.png").stat().st_size > 10_000


@pytest.mark.slow
def test_fig4_left_on_local_ray(tmp_path: Path, run_script: Callable, csv_rows: Callable) -> None:
    """The same script through the Ray executor (a local Ray with 2 CPUs)."""
    out, res = tmp_path / "runs", tmp_path / "results"
    args = ["--etas", "0.1", "--methods", "cbnirl", "bnirl", "--seeds", "1", "--n-states", "2500",
            "--out", str(out), "--results", str(res), "--executor", "ray", "--workers", "2",
            *TINY_FIT]  # fmt: skip
    run_script("fig4_left.py", args)
    assert len(csv_rows(res / "fig4_left.csv")) == 2
