"""The packaging guard: every cbnirl.* module imports, and no top-level layer module appears."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

LAYERS = ("models", "inference", "sim", "analysis")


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


def test_layers_import_only_downwards() -> None:
    """sim and models never import each other; models imports nothing above it (DESIGN.md)."""
    root = Path(importlib.import_module("cbnirl.sim").__path__[0]).parent
    forbidden = {
        "sim": ("cbnirl.models", "cbnirl.inference", "cbnirl.analysis"),
        "models": ("cbnirl.sim", "cbnirl.inference", "cbnirl.analysis"),
        "inference": ("cbnirl.analysis",),
    }
    for layer, banned in forbidden.items():
        for path in (root / layer).rglob("*.py"):
            text = path.read_text()
            for name in banned:
                assert f"import {name}" not in text and f"from {name}" not in text, (path, name)
