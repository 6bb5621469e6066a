"""Shared test options: slow cases run only with --run-slow, scaled by CBNIRL_SLOW_SCALE."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (make test does, scaled down)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def slow_scale() -> float:
    """Size factor of slow tests: 1 is full size; CI uses less."""
    return float(os.environ.get("CBNIRL_SLOW_SCALE", "1"))


def _imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in ``path``, lazy ones inside functions too;
    ``from X import Y`` gives ``X`` and ``X.Y`` (``Y`` may be a submodule)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return out


def _modules_after(statements: str, cwd: Path | None = None) -> set[str]:
    """The names in ``sys.modules`` after a fresh interpreter runs ``statements``."""
    code = statements + "\nimport sys\nprint('\\n'.join(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


@pytest.fixture(scope="session")
def imports_of():
    """``imports_of(path)``: every absolute import of a source file, as (line, module)."""
    return _imports_of


@pytest.fixture(scope="session")
def modules_after():
    """``modules_after(statements)``: what a fresh interpreter has imported after them."""
    return _modules_after
