"""The command line sits on top: no module outside ``analysis/cli/`` (the library, paper_repro,
benchmarks, the tests but the CLI's own) imports ``cbnirl.analysis.cli``. What others need of it
(the arm's fit defaults, the plan methods, the usage error) lives in the library."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("analysis", "inference", "models", "sim", "paper_repro", "benchmarks", "tests")
# The CLI and the tests of the CLI itself (the packaging test runs the entry point's --version).
ALLOWED = ("analysis/cli/", "tests/analysis/cli/", "tests/test_packaging.py")
CLI = "cbnirl.analysis.cli"


def _imports(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, module) of every import statement, ``from X import Y`` as ``X.Y`` too."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return out


def _files() -> list[Path]:
    files = [p for top in SCANNED for p in sorted((ROOT / top).rglob("*.py"))]
    return [p for p in files if not p.relative_to(ROOT).as_posix().startswith(ALLOWED)]


def test_the_scan_sees_the_tree() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in _files()}
    assert {"analysis/experiments/table1.py", "paper_repro/table1.py",
            "benchmarks/bench_arm.py", "tests/analysis/test_layering.py"} <= names  # fmt: skip
    assert not any(n.startswith("analysis/cli/") for n in names)


def test_nothing_outside_the_cli_imports_it() -> None:
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {module}"
        for path in _files()
        for line, module in _imports(ast.parse(path.read_text(), str(path)))
        if module == CLI or module.startswith(CLI + ".")
    ]
    assert not bad, "\n".join(bad)
