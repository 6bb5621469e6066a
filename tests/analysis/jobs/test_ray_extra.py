"""Ray is an extra (``cbnirl[ray]``): without it the ray executor is a usage error that says how
to install it, found before any task runs; the local executor does not need it."""

from __future__ import annotations

import builtins
import re
import sys

import pytest

from cbnirl.analysis.errors import UsageError
from cbnirl.analysis.jobs import executors
from cbnirl.analysis.jobs.sweep import Task, run_sweep

INSTALL = "pip install 'cbnirl[ray]'"


@pytest.fixture
def no_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ray made unimportable: ``import ray`` fails as if it were not installed."""
    monkeypatch.setitem(sys.modules, "ray", None)


def test_import_ray_says_how_to_install_it(no_ray) -> None:
    with pytest.raises(UsageError, match=re.escape(INSTALL)):
        executors.import_ray()


def test_check_executor_finds_it_without_importing(no_ray) -> None:
    with pytest.raises(UsageError) as info:
        executors.check_executor("ray", None, None)
    assert INSTALL in str(info.value)
    executors.check_executor("local", 2, None)  # the local executor needs no Ray


def test_a_ray_sweep_stops_before_any_task(no_ray, tmp_path) -> None:
    tasks = [Task("a", "math:sqrt", {"x": 4.0})]
    with pytest.raises(UsageError) as info:
        run_sweep(tasks, tmp_path / "out", executor="ray", progress=False)
    assert INSTALL in str(info.value)
    assert not (tmp_path / "out" / "tasks").exists()


def test_run_ray_without_ray(no_ray) -> None:
    with pytest.raises(UsageError, match="cbnirl"):
        executors.run_ray([], None, None, lambda key, outcome: None)


def test_a_broken_ray_keeps_its_own_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ray installed but missing one of its own dependencies: that error, not "install Ray"."""
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "ray":
            raise ModuleNotFoundError("No module named 'msgpack'", name="msgpack")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "ray", raising=False)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(ModuleNotFoundError, match="msgpack"):
        executors.import_ray()


def test_a_paper_script_exits_2_without_ray(no_ray, capsys) -> None:
    from dataclasses import dataclass

    from cbnirl.analysis.experiments.scripts import parse_args

    @dataclass(frozen=True)
    class Args:
        seed: int = 0

    with pytest.raises(SystemExit) as info:
        parse_args(Args, ["--executor", "ray"], "a paper script")
    assert info.value.code == 2
    assert INSTALL in capsys.readouterr().err
