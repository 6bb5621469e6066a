"""The dependency graph (docs/architecture.md, "Layers"): imports only go down the layers, the
command line is a leaf that nothing imports, the pegboard worlds stand on the tool-pose code
without the pipe's, and the registries import nothing heavy."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIM = Path(importlib.import_module("cbnirl.sim").__path__[0])
CLI = "cbnirl.analysis.cli"
# The CLI and the tests of the CLI itself (the packaging test runs the entry point's --version).
CLI_USERS = ("analysis/cli/", "tests/analysis/cli/", "tests/test_packaging.py")


def _under(name: str, packages: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def _violations(imports_of, files, banned: tuple[str, ...]) -> list[str]:
    return [
        f"{path.relative_to(ROOT)}:{line}: {module}"
        for path in files
        for line, module in imports_of(path)
        if _under(module, banned)
    ]


@pytest.mark.parametrize(
    ("layer", "banned"),
    [
        ("sim", ("cbnirl.models", "cbnirl.inference", "cbnirl.analysis")),
        ("models", ("cbnirl.sim", "cbnirl.inference", "cbnirl.analysis")),
        ("inference", ("cbnirl.analysis",)),
    ],
)
def test_layers_import_only_downwards(imports_of, layer, banned) -> None:
    """sim and models never import each other; nothing imports a layer above it."""
    files = sorted((ROOT / layer).rglob("*.py"))
    assert files
    assert not _violations(imports_of, files, banned)


def test_nothing_outside_the_cli_imports_it(imports_of) -> None:
    scanned = ("analysis", "inference", "models", "sim", "paper_repro", "benchmarks", "tests")
    files = [p for top in scanned for p in sorted((ROOT / top).rglob("*.py"))]
    files = [p for p in files if not p.relative_to(ROOT).as_posix().startswith(CLI_USERS)]
    names = {p.relative_to(ROOT).as_posix() for p in files}
    assert {"analysis/experiments/table1.py", "paper_repro/table1.py",
            "benchmarks/bench_arm.py", "tests/test_layering.py"} <= names  # fmt: skip
    assert not _violations(imports_of, files, (CLI,))


@pytest.mark.parametrize(
    ("package", "banned"),
    [("peg", ("cbnirl.sim.pipe",)), ("tool", ("cbnirl.sim.pipe", "cbnirl.sim.peg"))],
)
def test_tool_worlds_do_not_borrow_from_each_other(imports_of, package, banned) -> None:
    files = sorted((SIM / package).glob("*.py"))
    assert files
    assert not _violations(imports_of, files, banned)


def test_importing_the_peg_modules_loads_no_pipe_module(modules_after) -> None:
    mods = [f"cbnirl.sim.peg.{p.stem}" for p in sorted((SIM / "peg").glob("*.py"))]
    loaded = modules_after("\n".join(f"import {m}" for m in mods))
    assert set(mods) <= loaded
    assert not [m for m in loaded if _under(m, ("cbnirl.sim.pipe",))]


@pytest.mark.parametrize(
    ("statements", "heavy"),
    [
        (
            "import cbnirl.sim.registry as r\nr.world_kind('pipe').help",
            ("numpy", "cbnirl.sim.plane", "cbnirl.sim.pipe", "cbnirl.sim.peg", "cbnirl.sim.tool"),
        ),
        ("import cbnirl.analysis.methods", ("numpy", "jax", "matplotlib")),
    ],
)
def test_the_registries_import_nothing_heavy(modules_after, statements, heavy) -> None:
    """The CLI builds its choices and help from the registries at start-up."""
    loaded = modules_after(statements)
    assert not [m for m in loaded if _under(m, heavy)]
