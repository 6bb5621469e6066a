"""Sweeps: many independent tasks, each result its own file, resumable, on a process pool or Ray.

Layout of ``out_dir``::

    tasks/<key>.json    {"key", "kwargs", "options", "seconds", "result", "provenance"} per
                        finished task
    failed/<key>.json   {"key", "kwargs", "options", "seconds", "error", "traceback",
                        "provenance"}

Results are written by this (the parent) process, atomically, as each task finishes, so a killed
sweep loses only the tasks that were running, and Ray workers need no shared file system. A
rerun skips the tasks that have a result file with the same kwargs and retries failed ones. One
sweep at a time per ``out_dir``.
"""

from __future__ import annotations

import json
import os
import re
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cloudpickle
from tqdm.auto import tqdm

from cbnirl.analysis.errors import SweepError
from cbnirl.analysis.jobs import executors

# Re-exported: scripts take everything about sweeps from here.
from cbnirl.analysis.jobs.executors import EXECUTORS as EXECUTORS
from cbnirl.analysis.jobs.executors import add_executor_args as add_executor_args
from cbnirl.analysis.jobs.executors import executor_kwargs as executor_kwargs
from cbnirl.analysis.store.io import _default, atomic_write_json
from cbnirl.analysis.store.provenance import provenance

_KEY = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=+-]{0,199}")


@dataclass(frozen=True)
class Task:
    """One unit of a sweep: ``fn(**kwargs)`` must return a JSON-serialisable dict.

    ``key`` names the result file (letters, digits and ``._=+-``). ``fn`` is a callable, sent
    to workers with cloudpickle: functions of importable modules by reference, lambdas, closures
    and functions of ``__main__`` by value (see ``cloudpickle.register_pickle_by_value`` for a
    module workers cannot import). Or a ``"module:function"`` string, imported only in workers,
    which keeps heavy imports (JAX) out of the parent. ``kwargs`` must be JSON-serialisable.

    ``options`` are passed to ``fn`` with ``kwargs`` but are not part of the task's identity: a
    rerun with other options still skips the finished task. They are for settings that do not
    change the result, e.g. a cache folder shared between tasks; JSON-serialisable too, and
    recorded in the result file.
    """

    key: str
    fn: Callable[..., dict[str, Any]] | str
    kwargs: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Failure:
    """A task that raised: its key and ``"ErrorType: message"``."""

    key: str
    error: str


@dataclass
class SweepReport:
    """What one :func:`run_sweep` call did; ``failures`` are sorted by key."""

    done: int
    skipped: int
    failures: list[Failure]
    seconds: float

    @property
    def failed(self) -> int:
        return len(self.failures)

    @property
    def ok(self) -> bool:
        return not self.failures


def _canon(data: Any) -> str:
    return json.dumps(data, sort_keys=True, default=_default)


def _check_tasks(tasks: list[Task]) -> None:
    for task in tasks:
        if not isinstance(task.key, str) or not _KEY.fullmatch(task.key):
            raise SweepError(
                f"task key {task.key!r} is not filename-safe: use 1-200 letters, digits and "
                "'._=+-', starting with a letter or digit"
            )
        try:
            _canon(task.kwargs), _canon(task.options)
        except (TypeError, ValueError) as exc:
            raise SweepError(
                f"task {task.key!r}: kwargs and options must be JSON-serialisable ({exc})"
            ) from None
        if both := sorted(set(task.kwargs) & set(task.options)):
            raise SweepError(f"task {task.key!r}: {', '.join(both)} both in kwargs and options")
    # Case-folded: keys that differ only in case are one file on macOS and Windows.
    counts = Counter(task.key.casefold() for task in tasks)
    if dupes := sorted(key for key, n in counts.items() if n > 1):
        raise SweepError(f"duplicate task keys (case-insensitive): {', '.join(dupes[:10])}")


def _finished(out: Path, task: Task) -> bool:
    path = out / "tasks" / f"{task.key}.json"
    if not path.exists():
        return False
    try:
        stored = json.loads(path.read_text())["kwargs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(f"{path}: unreadable result ({exc!r}); recomputing it", stacklevel=2)
        return False
    if _canon(stored) != _canon(task.kwargs):
        raise SweepError(
            f"{path}: exists with kwargs {_canon(stored)}, but task {task.key!r} now has "
            f"{_canon(task.kwargs)}; use another key or out_dir, or delete the file to recompute"
        )
    return True


def _ship(fn: Callable[..., Any] | str, cache: dict[int, bytes | str]) -> bytes | str:
    if isinstance(fn, str):
        if ":" not in fn:
            raise SweepError(f"task function {fn!r}: expected 'module:function'")
        return fn
    if not callable(fn):
        raise SweepError(f"task function must be callable or 'module:function', got {fn!r}")
    if id(fn) not in cache:  # pickle each function once, not once per task
        try:
            cache[id(fn)] = cloudpickle.dumps(fn)
        except Exception as exc:
            raise SweepError(f"task function {fn!r} cannot be pickled: {exc}") from None
    return cache[id(fn)]


def _tidy(out: Path) -> None:
    # Temporary files of atomic writes that a killed sweep left behind.
    for folder in (out / "tasks", out / "failed"):
        for tmp in folder.glob(".*.json.*.tmp"):
            tmp.unlink(missing_ok=True)


def run_sweep(
    tasks: Iterable[Task],
    out_dir: str | Path,
    executor: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    desc: str = "sweep",
) -> SweepReport:
    """Run the tasks that have no result in ``out_dir`` yet, writing each result as it finishes.

    Parameters
    ----------
    tasks
        The sweep; keys unique. Tasks with a result file of the same kwargs are skipped
        (whatever their options).
    out_dir
        Folder of ``tasks/<key>.json`` and ``failed/<key>.json`` (created if missing).
    executor
        ``"local"``: a pool of ``workers`` spawned processes (default ``os.cpu_count()``);
        ``workers=1`` runs the tasks in this process, one after the other, for debugging.
        ``"ray"``: Ray tasks on the cluster at ``ray_address``, or on a local Ray of ``workers``
        CPUs started (and shut down) by this call.
    workers
        Number of tasks at a time.
    ray_address
        Address of a Ray cluster (``"auto"``: the one this machine is part of); ray only.
    progress
        Show a tqdm progress bar (on stderr).
    desc
        Label of the progress bar.

    Returns
    -------
    SweepReport
        Counts of done, skipped and failed tasks, seconds, and the failures.

    Raises
    ------
    SweepError
        Before any task runs: bad executor options, a key that is not filename-safe or not
        unique, kwargs or options that are not JSON-serialisable or share a name, a result file
        with other kwargs.
    UsageError
        Before any task runs: the Ray executor asked for without Ray installed.
    """
    start = time.perf_counter()
    tasks = list(tasks)
    executors.check_executor(executor, workers, ray_address)
    _check_tasks(tasks)
    out = Path(out_dir)
    todo = [task for task in tasks if not _finished(out, task)]
    _tidy(out)
    kwargs = {task.key: json.loads(_canon(task.kwargs)) for task in todo}
    options = {task.key: json.loads(_canon(task.options)) for task in todo}
    if executor == "local":
        workers = workers or os.cpu_count() or 1
    # In-process tasks get the function itself: no pickling, breakpoints and module state work.
    inprocess = executor == "local" and workers == 1
    cache: dict[int, bytes | str] = {}
    jobs = [
        (task.key, task.fn if inprocess else _ship(task.fn, cache), {**task.kwargs, **task.options})
        for task in todo
    ]
    # Once per sweep: git and package metadata cost milliseconds, tasks can be many.
    prov = (
        {k: v for k, v in provenance({}, 0).items() if k not in ("config", "seed")} if jobs else {}
    )
    failures: list[Failure] = []
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc=desc,
        unit="task",
        disable=not progress,
    )

    def on_outcome(key: str, outcome: dict[str, Any]) -> None:
        record = {"key": key, "kwargs": kwargs[key], "options": options[key], **outcome}
        record.pop("ok")
        record["provenance"] = {**prov, "created": datetime.now(UTC).isoformat(timespec="seconds")}
        if outcome["ok"]:
            atomic_write_json(out / "tasks" / f"{key}.json", record)
            (out / "failed" / f"{key}.json").unlink(missing_ok=True)
        else:
            atomic_write_json(out / "failed" / f"{key}.json", record)
            failures.append(Failure(key, outcome["error"]))
            bar.set_postfix(failed=len(failures))
        bar.update()

    try:
        if executor == "ray" and jobs:
            executors.run_ray(jobs, workers, ray_address, on_outcome)
        elif inprocess:
            executors.run_inprocess(jobs, on_outcome)
        elif jobs:
            executors.run_local(jobs, workers, on_outcome)
    finally:
        bar.close()
    failures.sort(key=lambda f: f.key)
    seconds = time.perf_counter() - start
    return SweepReport(len(todo) - len(failures), len(tasks) - len(todo), failures, seconds)


def collect(out_dir: str | Path) -> list[dict[str, Any]]:
    """All result records of a sweep (``key``, ``kwargs``, ``seconds``, ``result``, ...) by key.

    Raises
    ------
    SweepError
        If ``out_dir`` has no ``tasks`` folder or a result file is unreadable.
    """
    folder = Path(out_dir) / "tasks"
    if not folder.is_dir():
        raise SweepError(f"{out_dir}: not a sweep folder (no tasks/ in it)")
    records = []
    for path in folder.glob("[!.]*.json"):
        try:
            records.append(json.loads(path.read_text()))
        except (OSError, ValueError) as exc:
            raise SweepError(f"{path}: unreadable result file ({exc})") from None
    return sorted(records, key=lambda record: record["key"])
