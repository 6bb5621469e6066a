"""The packaging guard: every cbnirl.* module imports, no top-level layer module appears, the
declared dependencies are what the code imports, and the layers are typed and versioned."""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import pkgutil
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

LAYERS = ("models", "inference", "sim", "analysis")
ROOT = Path(__file__).resolve().parents[1]
# Declared but never imported by name, each for a reason the test checks where it can.
USED_WITHOUT_IMPORT = {
    "jaxlib": "jax's CPU backend, loaded by jax",
    "h5netcdf": 'xarray\'s engine="h5netcdf" for posterior.nc',
    "h5py": "the HDF5 library under h5netcdf",
}


def _modules() -> list[str]:
    names = []
    for layer in LAYERS:
        pkg = importlib.import_module(f"cbnirl.{layer}")
        names.append(pkg.__name__)
        names += [m.name for m in pkgutil.walk_packages(pkg.__path__, prefix=f"{pkg.__name__}.")]
    return names


def test_every_module_is_found() -> None:
    mods = _modules()
    for expected in (
        "cbnirl.sim.plane.worlds",
        "cbnirl.models.qtables",
        "cbnirl.analysis.cli.main",
    ):
        assert expected in mods


@pytest.mark.parametrize("name", _modules())
def test_module_imports(name: str) -> None:
    importlib.import_module(name)


def test_no_top_level_layer_modules(tmp_path: Path) -> None:
    """Import everything in a fresh interpreter, away from the repo root."""
    code = (
        "import importlib, pkgutil, sys\n"
        f"for layer in {LAYERS!r}:\n"
        "    pkg = importlib.import_module('cbnirl.' + layer)\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        f"bad = [m for m in {LAYERS!r} if m in sys.modules]\n"
        "assert not bad, bad\n"
        "assert not hasattr(importlib.import_module('cbnirl'), '__file__') or "
        "importlib.import_module('cbnirl').__file__ is None\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _requirements(reqs: list[str]) -> dict[str, Requirement]:
    return {_norm(r.name): r for r in map(Requirement, reqs)}


def _third_party_imports() -> set[str]:
    """Top-level names imported anywhere in the four layers (lazy imports in functions too)."""
    names = set()
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split(".")[0])
    return {
        n for n in names if n not in sys.stdlib_module_names and n not in ("cbnirl", "__future__")
    }


def _distributions(module: str) -> set[str]:
    """The installed distributions that provide ``module`` (its own name if none says so)."""
    found = importlib.metadata.packages_distributions().get(module) or [module]
    return {_norm(d) for d in found}


def test_dependencies_are_what_the_code_imports() -> None:
    project = _project()
    core = _requirements(project["dependencies"])
    extras = {k: _requirements(v) for k, v in project["optional-dependencies"].items()}
    imported: dict[str, str] = {}
    for module in _third_party_imports():
        dists = _distributions(module)
        in_core, in_ray = dists & core.keys(), dists & extras["ray"].keys()
        assert in_core or in_ray, f"{module} is imported but not declared (from {dists})"
        imported |= {d: module for d in in_core | in_ray}
    # Ray is an extra (imported lazily, with a usage error naming the extra when missing).
    assert set(extras["ray"]) == {"ray"} and "ray" not in core and "ray" in imported
    unused = set(core) - set(imported)
    assert unused == set(USED_WITHOUT_IMPORT), f"declared, never imported: {unused}"
    # Only the tests use these: the library must not import them.
    for name in ("tslearn", "qpsolvers", "pytest", "irl-maxent"):
        assert name in extras["test"] and name not in core and name not in imported
    assert "arviz" not in core  # arviz-base and arviz-stats are what is imported
    assert 'engine="h5netcdf"' in (ROOT / "analysis/store/run.py").read_text()


def test_installed_versions_are_in_the_declared_ranges() -> None:
    project = _project()
    reqs = [*project["dependencies"], *project["optional-dependencies"]["test"]]
    reqs += project["optional-dependencies"]["ray"]
    for req in map(Requirement, reqs):
        try:
            version = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            assert req.name == "ray", f"{req.name} is not installed"
            continue
        assert req.specifier.contains(version, prereleases=True), (req, version)


def test_version_flag_prints_the_installed_version(capsys) -> None:
    from cbnirl.analysis.cli.main import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"cbnirl {importlib.metadata.version('cbnirl')}"


def test_every_layer_is_marked_typed() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for layer in LAYERS:
        assert (ROOT / layer / "py.typed").is_file(), layer
        assert "py.typed" in data["package-data"][f"cbnirl.{layer}"], layer
