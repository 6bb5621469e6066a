"""Errors of the analysis layer (kept import-light: the CLI catches them before heavy imports)."""

from __future__ import annotations


class RunError(ValueError):
    """A run directory that is missing, incomplete, corrupt or not a cbnirl run."""


class SweepError(ValueError):
    """A sweep that cannot run as asked: bad tasks, executor options or existing results."""


class UsageError(ValueError):
    """A command or job asked for something it cannot do: a bad option value, a missing optional
    dependency, an output that exists. The CLI prints the message and exits with code 2."""
