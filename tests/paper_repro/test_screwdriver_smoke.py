"""Smoke run of paper_repro/screwdriver.py with tiny arguments (a subprocess, as a user runs
it): the files it promises, both methods fitted and replayed, and a rerun that resumes."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--n-poses", "2", "--chunk", "1", "--figure-paths", "2", "--n-states", "1500",
        "--chains", "1", "--warmup", "20", "--samples", "40", "--workers", "1",
        "--no-progress"]  # fmt: skip


def _run(args: list[str]) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "paper_repro" / "screwdriver.py"), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_screwdriver_smoke(tmp_path: Path) -> None:
    out, res = tmp_path / "runs", tmp_path / "results"
    args = [*TINY, "--out", str(out), "--results", str(res)]
    proc = _run(args)
    short = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(short) == {"cbnirl-subsets", "bnirl"}
    assert all(v["n_subgoals"] >= 1 and v["test"].endswith("/2") for v in short.values())
    with (res / "screwdriver.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 and {r["method"] for r in rows} == set(short)
    assert {r["board"] for r in rows} == {"test", "train"}  # 2 poses x 2 methods on each
    assert (res / "screwdriver.png").stat().st_size > 10_000
    summary = json.loads((res / "screwdriver.json").read_text())
    assert summary["provenance"]["versions"]["numpy"] and summary["config"]["n_poses"] == 2
    tests = summary["summary"]["tests"]["test"]
    assert {m: tests[m]["poses"] for m in short} == {m: 2 for m in short}
    fits = summary["summary"]["fits"]
    assert all(fits[m]["partitions"] for m in short)
    assert summary["sweep"]["done"] == 6  # 2 fits, 2 test chunks on each board
    _run(args)  # resumes: every task skipped
    assert json.loads((res / "screwdriver.json").read_text())["sweep"]["skipped"] == 6
