"""What the paper_repro smoke tests share: running a script as a user does, reading its CSVs.

Fixtures, not importable helpers: with ``--import-mode=importlib`` the test modules cannot
import each other.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

RunScript = Callable[..., subprocess.CompletedProcess]


def run_paper_script(
    script: str, args: list[str], timeout: int = 600
) -> subprocess.CompletedProcess:
    """Run ``paper_repro/<script>`` with ``args`` in a subprocess from the repository root.

    Parameters
    ----------
    script : str
        The script's file name, e.g. ``"table1.py"``.
    args : list of str
        Its command-line arguments.
    timeout : int
        Seconds before the run is killed (and the test fails).

    Returns
    -------
    subprocess.CompletedProcess
        The finished run (text output captured); the test fails unless it exited with 0,
        showing the end of its stderr.
    """
    proc = subprocess.run(
        [sys.executable, str(ROOT / "paper_repro" / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def read_csv_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file with a header, as dicts of strings."""
    with path.open() as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="session")
def run_script() -> RunScript:
    """:func:`run_paper_script`: ``run_script(script, args, timeout=600)``."""
    return run_paper_script


@pytest.fixture(scope="session")
def csv_rows() -> Callable[[Path], list[dict[str, str]]]:
    """:func:`read_csv_rows`: ``csv_rows(path)``."""
    return read_csv_rows
