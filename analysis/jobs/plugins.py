"""Variant plugins: the user's Python files that call
:func:`cbnirl.models.variants.register_variant`, imported before ``--method`` is read
(``cbnirl fit --variants FILE.py``, ``cbnirl arm fit --variants FILE.py``; docs/variants.md).

Each file is imported once per process, keyed by its absolute path and the SHA-256 of its
bytes: a second load of the same file (tests fit twice in one process) returns the names it
registered the first time instead of registering them again, which would be refused.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from cbnirl.analysis.errors import UsageError
from cbnirl.analysis.store.io import file_sha256

# (absolute path, SHA-256) -> the variant names the file registered
_LOADED: dict[tuple[str, str], list[str]] = {}


def _module_name(path: Path, digest: str) -> str:
    stem = re.sub(r"\W", "_", path.stem)
    return f"cbnirl_variant_plugin_{stem}_{digest[:16]}"


def _checked(given: Path) -> Path:
    if given.suffix != ".py":
        raise UsageError(f"--variants {given}: expected a Python file (.py)")
    if not given.is_file():
        raise UsageError(f"--variants {given}: no such file")
    return given.resolve()


def _load_one(given: Path, path: Path, digest: str) -> list[str]:
    """Import ``path`` (``given`` as the user wrote it, for the messages)."""
    from cbnirl.models.variants import REGISTRY

    before = dict(REGISTRY)
    name = _module_name(path, digest)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise UsageError(f"--variants {given}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look a module up by name
    try:
        spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:  # the user's code: bad input, named with the file
        del sys.modules[name]
        # A file that fails half-way registers nothing: put the registry back as it was.
        REGISTRY.clear()
        REGISTRY.update(before)
        raise UsageError(
            f"--variants {given}: importing it raised {type(exc).__name__}: {exc}"
        ) from None
    names = [k for k, v in REGISTRY.items() if before.get(k) is not v]
    if not names:
        raise UsageError(
            f"--variants {given}: registers no variant (expected a call of "
            "cbnirl.models.register_variant)"
        )
    return names


def load_variant_files(paths: Iterable[str | Path]) -> list[str]:
    """Import each plugin file in ``paths``, in order; the variant names they registered.

    Parameters
    ----------
    paths : iterable of str or Path
        Python files that call :func:`cbnirl.models.register_variant`.

    Returns
    -------
    list of str
        The names the files registered (a file loaded earlier in this process with the same
        bytes gives its names again without being re-imported).

    Raises
    ------
    UsageError
        A path that is missing or not a ``.py`` file, a file whose import raises (the message
        holds the exception's type and text), or one that registers no variant.
    """
    from cbnirl.models.variants import REGISTRY

    names: list[str] = []
    for given in map(Path, paths):
        path = _checked(given)
        digest = file_sha256(path)
        key = (str(path), digest)
        # Loaded before, unless what it registered has since left the registry.
        if key not in _LOADED or not set(_LOADED[key]) & set(REGISTRY):
            _LOADED[key] = _load_one(given, path, digest)
        names += [n for n in _LOADED[key] if n not in names]
    return names


def variant_file_records(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """``[{"path": absolute path, "sha256": ...}]`` of plugin files (each once), for a run's
    config.json."""
    resolved = dict.fromkeys(Path(p).resolve() for p in paths)
    return [{"path": str(p), "sha256": file_sha256(p)} for p in resolved]
