"""Sweeps: local pool, in-process, Ray; results on disk as tasks finish; resume; failures."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import cloudpickle
import pytest

from cbnirl.analysis.errors import SweepError
from cbnirl.analysis.jobs.executors import worker_threads
from cbnirl.analysis.jobs.sweep import Task, add_executor_args, collect, executor_kwargs, run_sweep

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def tasks_mod() -> ModuleType:
    # Imported from its path and sent to workers by value: they cannot import it by name.
    name = "cbnirl_test_sweep_tasks"
    spec = importlib.util.spec_from_file_location(name, HERE / "sweep_tasks.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    cloudpickle.register_pickle_by_value(module)
    yield module
    cloudpickle.unregister_pickle_by_value(module)
    del sys.modules[name]


def squares(mod: ModuleType, n: int, markers: Path, **extra: object) -> list[Task]:
    return [Task(f"x{i}", mod.square, {"x": i, "markers": str(markers), **extra}) for i in range(n)]


def test_local_pool_runs_every_task_once_and_a_rerun_skips_them(tmp_path, tasks_mod):
    tasks = squares(tasks_mod, 6, tmp_path / "markers")
    report = run_sweep(tasks, tmp_path / "out", workers=2, progress=False)
    assert (report.done, report.skipped, report.failed, report.ok) == (6, 0, 0, True)
    records = collect(tmp_path / "out")
    assert [r["key"] for r in records] == [f"x{i}" for i in range(6)]
    assert [r["result"]["y"] for r in records] == [i * i for i in range(6)]
    assert {r["result"]["pid"] for r in records}.isdisjoint({os.getpid()})  # ran in workers
    assert records[0]["kwargs"] == tasks[0].kwargs and records[0]["seconds"] >= 0
    assert "git_commit" in records[0]["provenance"]
    # Exactly the result files: no temporary files of the atomic writes left over.
    assert sorted(p.name for p in (tmp_path / "out").rglob("*")) == sorted(
        ["tasks"] + [f"x{i}.json" for i in range(6)]
    )
    assert tasks_mod.markers(tmp_path / "markers") == {i: 1 for i in range(6)}

    again = run_sweep(tasks, tmp_path / "out", workers=2, progress=False)
    assert (again.done, again.skipped, again.failed) == (0, 6, 0)
    assert tasks_mod.markers(tmp_path / "markers") == {i: 1 for i in range(6)}  # none recomputed


def test_one_worker_runs_in_process_with_a_progress_bar(tmp_path, tasks_mod, capsys):
    report = run_sweep(
        squares(tasks_mod, 3, tmp_path / "m"), tmp_path / "out", workers=1, desc="sq"
    )
    assert report.done == 3
    assert {r["result"]["pid"] for r in collect(tmp_path / "out")} == {os.getpid()}
    assert "sq: 100%" in capsys.readouterr().err


def test_lambdas_and_module_function_strings_reach_workers(tmp_path):
    tasks = [
        Task("lambda", lambda x: {"y": x + 1}, {"x": 1}),
        Task("string", "json:loads", {"s": '{"a": 2}'}),
        Task("not-a-dict", lambda: [3]),
    ]
    report = run_sweep(tasks, tmp_path, workers=2, progress=False)
    assert [f.key for f in report.failures] == ["not-a-dict"]
    assert "TypeError: a task must return a dict, got list" in report.failures[0].error
    assert [r["result"] for r in collect(tmp_path)] == [{"y": 2}, {"a": 2}]


def test_local_workers_share_out_the_cpus_threads(tmp_path, tasks_mod):
    # Two workers each with a thread per core oversubscribe the machine (proxsuite's OpenMP
    # spins): each gets its share, at least one.
    assert worker_threads(2, cpus=2) == 1 and worker_threads(3, cpus=8) == 2
    assert worker_threads(4, cpus=2) == 1
    tasks = [Task(f"t{i}", tasks_mod.threads, {}) for i in range(2)]
    run_sweep(tasks, tmp_path, workers=2, progress=False)
    expected = worker_threads(2)
    for record in collect(tmp_path):
        assert record["result"] == {"omp": str(expected), "torch": expected}


def test_limit_threads_sets_a_loaded_torch_and_the_variables(monkeypatch):
    import torch

    from cbnirl.analysis.jobs.executors import THREAD_VARIABLES, limit_threads

    before = torch.get_num_threads()
    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    try:
        limit_threads(1)
        assert torch.get_num_threads() == 1
        assert all(os.environ[name] == "1" for name in THREAD_VARIABLES)
    finally:
        torch.set_num_threads(before)


def test_killed_sweep_resumes_without_recomputing_finished_tasks(tmp_path, tasks_mod):
    n, out, markers = 10, tmp_path / "out", tmp_path / "markers"
    # The first run imports the task module by name (sys.path), so workers get it by reference.
    script = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
import sweep_tasks
from cbnirl.analysis.jobs.sweep import Task, run_sweep
tasks = [Task(f"x{{i}}", sweep_tasks.square, {{"x": i, "markers": {str(markers)!r}, "delay": 0.5}})
         for i in range(10)]
run_sweep(tasks, {str(out)!r}, workers=2, progress=False)
"""
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while len(list(out.glob("tasks/x*.json"))) < 2:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "no results after 30 s"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers
        proc.wait()
    first = {int(p.stem[1:]) for p in out.glob("tasks/x*.json")}
    assert 0 < len(first) < n

    report = run_sweep(squares(tasks_mod, n, markers, delay=0.5), out, workers=2, progress=False)
    assert (report.done, report.skipped, report.failed) == (n - len(first), len(first), 0)
    assert [r["result"]["y"] for r in collect(out)] == sorted(i * i for i in range(n))
    counts = tasks_mod.markers(markers)
    assert all(counts[i] == 1 for i in first)  # finished before the kill: not run again
    assert all(1 <= counts[i] <= 2 for i in range(n))  # at most killed once mid-run
    assert not list(out.rglob(".*"))  # temporary files of interrupted writes tidied


def test_failures_are_recorded_the_sweep_goes_on_and_a_rerun_retries(tmp_path, tasks_mod):
    flag = tmp_path / "fail"
    flag.touch()
    tasks = squares(tasks_mod, 4, tmp_path / "m")
    tasks[2] = Task("x2", tasks_mod.square, {**tasks[2].kwargs, "fail_if": str(flag)})
    report = run_sweep(tasks, tmp_path / "out", workers=2, progress=False)
    assert (report.done, report.failed) == (3, 1)
    assert report.failures[0].key == "x2" and report.failures[0].error == "RuntimeError: boom 2"
    failed = json.loads((tmp_path / "out/failed/x2.json").read_text())
    assert failed["kwargs"] == tasks[2].kwargs
    assert "Traceback" in failed["traceback"] and "boom 2" in failed["traceback"]
    assert not (tmp_path / "out/tasks/x2.json").exists()

    flag.unlink()
    again = run_sweep(tasks, tmp_path / "out", workers=2, progress=False)
    assert (again.done, again.skipped, again.failed) == (1, 3, 0)
    assert not (tmp_path / "out/failed/x2.json").exists()
    assert [r["result"]["y"] for r in collect(tmp_path / "out")] == [0, 1, 4, 9]


def test_a_result_with_other_kwargs_is_an_error_not_reused(tmp_path, tasks_mod):
    run_sweep(squares(tasks_mod, 2, tmp_path / "m"), tmp_path / "out", workers=1, progress=False)
    changed = squares(tasks_mod, 2, tmp_path / "m", delay=0.01)
    with pytest.raises(SweepError, match=r"x0\.json: exists with kwargs .* now has"):
        run_sweep(changed, tmp_path / "out", workers=1, progress=False)
    assert tasks_mod.markers(tmp_path / "m") == {0: 1, 1: 1}  # nothing ran


def test_options_reach_the_task_but_are_not_its_identity(tmp_path, tasks_mod):
    def with_delay(delay: float) -> list[Task]:
        return [Task(t.key, t.fn, t.kwargs, {"delay": delay})
                for t in squares(tasks_mod, 2, tmp_path / "m")]  # fmt: skip

    run_sweep(with_delay(0.0), tmp_path / "out", workers=2, progress=False)
    records = collect(tmp_path / "out")
    assert [r["result"]["y"] for r in records] == [0, 1]
    assert records[0]["options"] == {"delay": 0.0} and "delay" not in records[0]["kwargs"]
    # Other options: the finished tasks are still finished, nothing reruns.
    again = run_sweep(with_delay(0.5), tmp_path / "out", workers=2, progress=False)
    assert (again.done, again.skipped) == (0, 2)
    assert tasks_mod.markers(tmp_path / "m") == {0: 1, 1: 1}


def test_an_unreadable_result_is_recomputed(tmp_path, tasks_mod):
    tasks = squares(tasks_mod, 1, tmp_path / "m")
    (tmp_path / "tasks").mkdir()
    (tmp_path / "tasks/x0.json").write_text("{not json")
    with pytest.warns(UserWarning, match="unreadable result"):
        report = run_sweep(tasks, tmp_path, workers=1, progress=False)
    assert report.done == 1 and collect(tmp_path)[0]["result"]["y"] == 0


@pytest.mark.parametrize(
    ("tasks", "message"),
    [
        ([Task("a", dict), Task("a", dict)], "duplicate task keys"),
        ([Task("Run1", dict), Task("run1", dict)], "duplicate task keys"),
        ([Task("../up", dict)], "not filename-safe"),
        ([Task(".hidden", dict)], "not filename-safe"),
        ([Task("a b", dict)], "not filename-safe"),
        ([Task("", dict)], "not filename-safe"),
        ([Task("a", dict, {"x": object()})], "JSON-serialisable"),
        ([Task("a", dict, {}, {"x": object()})], "JSON-serialisable"),
        ([Task("a", dict, {"x": 1}, {"x": 2})], "x both in kwargs and options"),
        ([Task("a", 3)], "callable"),
        ([Task("a", "json.loads")], "module:function"),
    ],
)
def test_bad_tasks_are_clear_errors(tmp_path, tasks, message):
    with pytest.raises(SweepError, match=message):
        run_sweep(tasks, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"executor": "dask"}, "unknown executor 'dask'"),
        ({"ray_address": "auto"}, "needs the ray executor"),
        ({"workers": 0}, "positive integer"),
    ],
)
def test_bad_executor_options_are_clear_errors(tmp_path, options, message):
    with pytest.raises(SweepError, match=message):
        run_sweep([Task("a", dict)], tmp_path, progress=False, **options)


def test_executor_args():
    parser = argparse.ArgumentParser()
    add_executor_args(parser)
    assert executor_kwargs(parser.parse_args([])) == {
        "executor": "local",
        "workers": None,
        "ray_address": None,
    }
    args = parser.parse_args(["--executor", "ray", "--workers", "3", "--ray-address", "auto"])
    assert executor_kwargs(args) == {"executor": "ray", "workers": 3, "ray_address": "auto"}
    with pytest.raises(SweepError, match="needs the ray executor"):
        executor_kwargs(parser.parse_args(["--ray-address", "auto"]))
    for bad in (["--executor", "dask"], ["--workers", "0"], ["--workers", "two"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)


def test_collect_needs_a_sweep_folder(tmp_path):
    with pytest.raises(SweepError, match="not a sweep folder"):
        collect(tmp_path)


def test_sweep_module_does_not_import_ray():
    code = "import sys, cbnirl.analysis.jobs.sweep; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_ray_executor_on_a_local_ray(tmp_path, tasks_mod):
    ray = pytest.importorskip("ray")
    tasks = squares(tasks_mod, 4, tmp_path / "markers")
    tasks[3] = Task("x3", tasks_mod.square, {**tasks[3].kwargs, "fail_if": str(tmp_path)})
    report = run_sweep(tasks, tmp_path / "out", executor="ray", workers=2, progress=False)
    assert (report.done, report.failed) == (3, 1)
    assert report.failures[0].key == "x3" and report.failures[0].error == "RuntimeError: boom 3"
    assert [r["result"]["y"] for r in collect(tmp_path / "out")] == [0, 1, 4]
    assert tasks_mod.markers(tmp_path / "markers") == {i: 1 for i in range(4)}
    assert not ray.is_initialized()  # this call started Ray, so it shut it down
