"""Errors for bad user input to the simulation layer (world files, demonstrations, roadmaps)."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: names the source (file or built-in), the field, and what was expected.

    Parameters
    ----------
    source : str
        File path or built-in name the input came from.
    field : str
        The offending field, e.g. ``"walls[1]"`` or ``"start"``.
    problem : str
        What is wrong and what was expected.
    """

    def __init__(self, source: str, field: str, problem: str) -> None:
        self.source = source
        self.field = field
        self.problem = problem
        super().__init__(f"{source}: field '{field}': {problem}")


class WorldError(InputError):
    """A world file or built-in world is invalid."""


class DemoError(InputError):
    """A demonstration file is invalid."""


class RoadmapError(InputError):
    """A roadmap cannot be built as asked (e.g. start and goal cannot be connected)."""


class PipeError(InputError):
    """A pipe file or built-in pipe is invalid."""
