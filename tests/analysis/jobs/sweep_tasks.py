"""Task functions for test_sweep.py, run in worker processes (not a test module).

Workers cannot import this file by name (pytest's importlib mode puts nothing on sys.path), so
test_sweep.py imports it from its path and registers it with cloudpickle to be sent by value.
Every execution leaves a marker file, so tests can count how often each task ran.
"""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path


def _mark(markers: str, x: int) -> None:
    Path(markers).mkdir(parents=True, exist_ok=True)
    (Path(markers) / f"{x}.{uuid.uuid4().hex}").touch()


def square(x: int, markers: str, delay: float = 0.0, fail_if: str | None = None) -> dict:
    """``{"y": x * x, "pid": ...}`` after ``delay`` seconds; raises if file ``fail_if`` exists."""
    _mark(markers, x)
    time.sleep(delay)
    if fail_if is not None and Path(fail_if).exists():
        raise RuntimeError(f"boom {x}")
    return {"y": x * x, "pid": os.getpid()}


def markers(folder: Path) -> dict[int, int]:
    """How many times each ``x`` ran."""
    counts: dict[int, int] = {}
    for path in Path(folder).glob("*.*"):
        x = int(path.name.split(".")[0])
        counts[x] = counts.get(x, 0) + 1
    return counts


def threads() -> dict:
    """The worker's thread settings: the OpenMP variable and torch's pool size."""
    import torch

    return {"omp": os.environ.get("OMP_NUM_THREADS"), "torch": torch.get_num_threads()}
