"""proxsuite's ProxQP from the build that gives the same answer twice.

``import proxsuite`` loads the most vectorised build the CPU has (AVX-512 or AVX2). Those builds
can return solutions 1 ulp apart for identical data, depending on where the solver's buffers
are allocated, and the SQP's step acceptance amplifies such a difference into visibly different
trajectories for the same pose. The plain build (SSE2, always aligned) gives the same answer
every time, so the planner loads that build.

The plain build is slower per leg. Set ``CBNIRL_PROXSUITE_BUILD=vectorised`` (before the first
import) for the faster, last-bit irreproducible one.

Only one build may live in a process (their nanobind types clash, and the second aborts it), so
the loaded build is also registered as ``proxsuite``: a later ``import proxsuite`` (qpsolvers',
say) gets the same one. Where ``proxsuite`` was imported before this module, that build is used
as it is.

Hand-written because proxsuite offers no switch for its build choice.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

PLAIN_BUILD = "proxsuite_pywrap"
BUILD_VARIABLE = "CBNIRL_PROXSUITE_BUILD"
BUILDS = ("plain", "vectorised")


def _plain_build() -> ModuleType | None:
    spec = importlib.util.find_spec("proxsuite")
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = Path(folder) / f"{PLAIN_BUILD}{suffix}"
            if path.is_file():
                name = f"proxsuite.{PLAIN_BUILD}"
                loader = importlib.machinery.ExtensionFileLoader(name, str(path))
                mod_spec = importlib.util.spec_from_file_location(name, path, loader=loader)
                module = importlib.util.module_from_spec(mod_spec)
                loader.exec_module(module)
                return module
    return None


def load_proxsuite() -> ModuleType:
    """The proxsuite module the planner uses: the plain build where it can be loaded first
    (unless :data:`BUILD_VARIABLE` says ``vectorised``), otherwise whatever ``import proxsuite``
    gives.

    Raises
    ------
    ValueError
        If :data:`BUILD_VARIABLE` is set to something else than one of :data:`BUILDS`.
    """
    if "proxsuite" in sys.modules:
        return sys.modules["proxsuite"]
    build = os.environ.get(BUILD_VARIABLE, "plain")
    if build not in BUILDS:
        raise ValueError(f"{BUILD_VARIABLE}: expected one of {BUILDS}, got {build!r}")
    if build == "vectorised":
        import proxsuite

        return proxsuite
    # As proxsuite's own __init__ does: numpy first (OpenMP linkage), duplicate OpenMP allowed.
    import numpy  # noqa: F401

    os.environ.setdefault("KMP_DUPLICATE_LIB_OK", "True")
    module = _plain_build()
    if module is None:
        import proxsuite

        return proxsuite
    sys.modules["proxsuite"] = sys.modules[module.__name__] = module
    return module


proxsuite = load_proxsuite()


def is_plain_build() -> bool:
    """Whether the planner's proxsuite is the plain (deterministic) build."""
    return proxsuite.__name__.endswith(PLAIN_BUILD)
