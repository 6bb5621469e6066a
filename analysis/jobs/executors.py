"""Where sweep tasks run: in-process, a local process pool, or Ray.

Every executor takes ``jobs``, ``(key, fn, kwargs)`` with ``fn`` a cloudpickle blob, a
``"module:function"`` string or (in-process) the function itself, and calls
``on_outcome(key, outcome)`` in the parent as each task finishes; ``outcome`` is what
:func:`execute` returns. Writing files is the caller's business, so Ray workers need no shared
file system.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import json
import logging
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from types import ModuleType
from typing import Any

import cloudpickle

from cbnirl.analysis.errors import SweepError, UsageError
from cbnirl.analysis.store.io import _default

EXECUTORS = ("local", "ray")
RAY_MISSING = "the ray executor needs Ray, which is not installed: pip install 'cbnirl[ray]'"
Job = tuple[str, bytes | str | Callable[..., Any], dict[str, Any]]
OnOutcome = Callable[[str, dict[str, Any]], None]


@functools.lru_cache(maxsize=64)
def _resolve(fn: bytes | str | Callable[..., Any]) -> Callable[..., Any]:
    # Cached: a worker runs many tasks of the same function; unpickling it once is enough.
    if callable(fn):
        return fn
    if isinstance(fn, bytes):
        return cloudpickle.loads(fn)
    module, _, name = fn.partition(":")
    return functools.reduce(getattr, name.split("."), importlib.import_module(module))


def _failure(exc: BaseException, seconds: float, tb: str | None = None) -> dict[str, Any]:
    error = f"{type(exc).__name__}: {exc}"
    return {"ok": False, "error": error, "traceback": tb or error, "seconds": seconds}


def execute(fn: bytes | str | Callable[..., Any], kwargs: dict[str, Any]) -> dict[str, Any]:
    """Run one task and catch what it raises (in a worker, or in-process with one worker).

    Returns
    -------
    dict
        ``{"ok": True, "result", "seconds"}`` or ``{"ok": False, "error", "traceback", "seconds"}``.
    """
    start = time.perf_counter()
    try:
        result = _resolve(fn)(**kwargs)
        if not isinstance(result, dict):
            raise TypeError(f"a task must return a dict, got {type(result).__name__}")
        # Fail here, with the task's own traceback, rather than when the parent writes the file.
        json.dumps(result, default=_default)
    except Exception as exc:
        return _failure(exc, time.perf_counter() - start, traceback.format_exc())
    return {"ok": True, "result": result, "seconds": time.perf_counter() - start}


def run_inprocess(jobs: Iterable[Job], on_outcome: OnOutcome) -> None:
    """Run the tasks one after the other in this process (debuggers and breakpoints work)."""
    for key, fn, kwargs in jobs:
        on_outcome(key, execute(fn, kwargs))


THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def worker_threads(workers: int, cpus: int | None = None) -> int:
    """Threads each of ``workers`` pool processes may use: the CPUs shared out, at least 1."""
    return max(1, (cpus or os.cpu_count() or 1) // max(1, workers))


def limit_threads(threads: int) -> None:
    """Cap this process's OpenMP, BLAS and torch thread pools at ``threads``.

    A pool worker's libraries each start one thread per core by default, so ``workers``
    workers oversubscribe the machine ``workers``-fold and their OpenMP threads compete for
    the cores (``benchmarks/bench_sweep_threads.py`` measures the cost). The variables reach
    libraries loaded later; torch's pool, which proxsuite's OpenMP shares, is set directly where
    torch is already loaded (a spawned worker imports the parent's main module, and with it
    often torch, before this runs).
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(threads)


def run_local(
    jobs: Sequence[Job], workers: int, on_outcome: OnOutcome, share_threads: bool = True
) -> None:
    """Run the tasks in a pool of ``workers`` fresh ("spawn") processes, each with its share
    of the CPUs' threads (:func:`limit_threads`; ``share_threads=False``: the libraries'
    defaults, a reference for ``benchmarks/bench_sweep_threads.py``).

    Spawned, not forked: a parent that imported JAX (threads, locks) can deadlock its forked
    children. A worker that dies (segfault, out of memory) breaks the pool: every task still
    running or queued is then reported as failed, and a rerun retries them.
    """
    ctx = multiprocessing.get_context("spawn")
    n = min(workers, len(jobs)) or 1
    init = {"initializer": limit_threads, "initargs": (worker_threads(n),)} if share_threads else {}
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, **init)
    try:
        futures: dict[Future, str] = {pool.submit(execute, fn, kw): key for key, fn, kw in jobs}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                exc = future.exception()
                if isinstance(exc, BrokenProcessPool):
                    exc = RuntimeError(
                        "a worker died (crash or out of memory) with this task queued"
                    )
                outcome = _failure(exc, 0.0) if exc else future.result()
                on_outcome(futures[future], outcome)
    except BaseException:
        # Without this, shutdown would first run every queued task (Ctrl-C would not stop it).
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def run_ray(
    jobs: Sequence[Job], workers: int | None, address: str | None, on_outcome: OnOutcome
) -> None:
    """Run the tasks as Ray tasks of one CPU each, collecting them as they complete.

    Connects to ``address`` if given (``"auto"`` for the cluster this machine belongs to), else
    starts a local Ray with ``workers`` CPUs (all if ``None``); a Ray that was already initialised
    is used as it is. Ray is shut down only if this call started it. At most ``workers`` tasks
    (twice the cluster's CPUs if ``None``) are in flight, which keeps ``ray.wait`` cheap.
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started and address:
        ray.init(address=address, logging_level=logging.WARNING)
    elif started:
        ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
    try:
        remote = ray.remote(num_cpus=1)(execute)
        limit = workers or max(1, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(jobs)
        in_flight: dict[Any, str] = {}
        while True:
            for key, fn, kwargs in queue:
                in_flight[remote.remote(fn, kwargs)] = key
                if len(in_flight) >= limit:
                    break
            if not in_flight:
                break
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in ready:
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # a crashed worker or lost node, after Ray's retries
                    outcome = _failure(exc, 0.0)
                on_outcome(in_flight.pop(ref), outcome)
    finally:
        if started:
            ray.shutdown()


def import_ray() -> ModuleType:
    """Ray, imported here on first use (slow and heavy: only the sweeps that ask for it load it).

    Raises
    ------
    UsageError
        If Ray is not installed (it is cbnirl's ``ray`` extra).
    """
    try:
        import ray
    except ModuleNotFoundError as exc:
        if exc.name != "ray":  # Ray is there, something it needs is not: Ray's own error
            raise
        raise UsageError(RAY_MISSING) from None
    return ray


def check_executor(executor: str, workers: int | None, ray_address: str | None) -> None:
    """Check that the executor options go together, and that Ray is installed if asked for.

    Raises
    ------
    SweepError
        An unknown executor, ``workers`` not a positive integer, or a Ray address without Ray.
    UsageError
        The ray executor without Ray installed (found without importing it).
    """
    if executor not in EXECUTORS:
        raise SweepError(f"unknown executor {executor!r}: choose one of {', '.join(EXECUTORS)}")
    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise UsageError(RAY_MISSING)
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers must be a positive integer, got {workers!r}")
    if ray_address and executor != "ray":
        raise SweepError(
            f"a Ray address ({ray_address!r}) needs the ray executor, not {executor!r}"
        )


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return int(text)


def add_executor_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--executor {local,ray}``, ``--workers N`` and ``--ray-address ADDR`` to ``parser``."""
    group = parser.add_argument_group("sweep executor")
    group.add_argument(
        "--executor", choices=EXECUTORS, default="local", help="process pool or Ray (default local)"
    )
    group.add_argument(
        "--workers",
        type=_positive_int,
        help="tasks at a time (default: all CPUs; 1 with local: in-process, for debugging)",
    )
    group.add_argument(
        "--ray-address", metavar="ADDR", help="Ray cluster to use ('auto': this machine's)"
    )


def executor_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The ``run_sweep`` keyword arguments of parsed :func:`add_executor_args` options.

    Raises
    ------
    SweepError
        If the options do not go together (a Ray address with the local executor).
    UsageError
        ``--executor ray`` without Ray installed.
    """
    kwargs = {"executor": args.executor, "workers": args.workers, "ray_address": args.ray_address}
    check_executor(**kwargs)
    return kwargs
