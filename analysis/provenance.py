"""What every result file records: config, seed, package versions and the git commit."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "cbnirl", "numpy", "scipy", "jax", "jaxlib", "numpyro", "matplotlib", "torch", "mujoco",
    "proxsuite",
)  # fmt: skip
# cbnirl.sim.proxqp.BUILD_VARIABLE, read here without loading the QP solver (a 2D run has none).
PROXSUITE_BUILD_VARIABLE = "CBNIRL_PROXSUITE_BUILD"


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


def provenance(config: dict[str, Any], seed: int) -> dict[str, Any]:
    """The provenance block of a result file."""
    return {
        "config": config,
        "seed": seed,
        "versions": package_versions(),
        # Which proxsuite build the arm planner asks for (its vectorised builds are not
        # reproducible in the last bit: cbnirl.sim.proxqp).
        "proxsuite_build": os.environ.get(PROXSUITE_BUILD_VARIABLE, "plain"),
        "python": platform.python_version(),
        "git_commit": git_commit(),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }
