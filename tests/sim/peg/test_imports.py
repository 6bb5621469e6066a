"""The pegboard worlds stand on the shared tool-pose code alone: no peg module imports the pipe
package, and the tool package (beneath both) imports neither."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

SIM = Path(importlib.import_module("cbnirl.sim").__path__[0])


def imported_modules(path: Path) -> set[str]:
    """Every module an ``import`` or ``from ... import`` in ``path`` names (absolute names)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{alias.name}" for alias in node.names}
    return out


def _banned(names: set[str], packages: tuple[str, ...]) -> list[str]:
    return sorted(n for n in names if any(n == p or n.startswith(p + ".") for p in packages))


@pytest.mark.parametrize(
    ("package", "banned"),
    [("peg", ("cbnirl.sim.pipe",)), ("tool", ("cbnirl.sim.pipe", "cbnirl.sim.peg"))],
)
def test_no_module_imports_the_banned_packages(package, banned) -> None:
    files = sorted((SIM / package).glob("*.py"))
    assert files
    for path in files:
        assert not _banned(imported_modules(path), banned), path


def test_importing_the_peg_modules_loads_no_pipe_module() -> None:
    mods = [f"cbnirl.sim.peg.{p.stem}" for p in sorted((SIM / "peg").glob("*.py"))]
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = [m for m in sys.modules if m.startswith('cbnirl.sim.pipe')]\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
