"""What every result file records: config, seed, package versions and the git commit."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "cbnirl", "numpy", "scipy", "jax", "jaxlib", "numpyro", "matplotlib", "torch", "mujoco",
    "proxsuite",
)  # fmt: skip
# cbnirl.sim.sqp.proxqp.BUILD_VARIABLE, read here without loading the QP solver (a 2D run has none).
PROXSUITE_BUILD_VARIABLE = "CBNIRL_PROXSUITE_BUILD"
PLAIN_BUILD_MODULE = "proxsuite_pywrap"  # cbnirl.sim.sqp.proxqp.PLAIN_BUILD, likewise


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    """Installed versions of ``names`` (``None`` where not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


# Where results are written: a rerun that rewrites a committed summary does not change the code
# that made it, so these do not count as modifications (else every republished summary says
# "-dirty").
OUTPUT_FOLDERS = ("paper_repro/results", "benchmarks/results")


def git_commit() -> str | None:
    """The commit of the source tree this package runs from (``-dirty`` if modified outside
    :data:`OUTPUT_FOLDERS`), if any."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":(top)",
                *(f":(top,exclude){folder}" for folder in OUTPUT_FOLDERS),
            ],  # fmt: skip
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return commit.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def proxsuite_build() -> dict[str, Any]:
    """Which proxsuite build the arm planner runs on (its vectorised builds are not
    reproducible in the last bit: :mod:`cbnirl.sim.sqp.proxqp`): ``proxsuite_build``, the build
    loaded in this process where one is (``proxsuite_loaded``), else the one the planner would
    load. Reading it loads nothing: a 2D run never imports the solver."""
    module = sys.modules.get("proxsuite")
    if module is None:
        return {"proxsuite_build": os.environ.get(PROXSUITE_BUILD_VARIABLE, "plain"),
                "proxsuite_loaded": False}  # fmt: skip
    # The plain build is registered as ``proxsuite`` under its own name (cbnirl.sim.sqp.proxqp).
    plain = module.__name__.endswith(PLAIN_BUILD_MODULE)
    return {"proxsuite_build": "plain" if plain else "vectorised", "proxsuite_loaded": True}


def provenance(config: dict[str, Any], seed: int) -> dict[str, Any]:
    """The provenance block of a result file."""
    return {
        "config": config,
        "seed": seed,
        "versions": package_versions(),
        **proxsuite_build(),
        "python": platform.python_version(),
        "git_commit": git_commit(),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }
