"""A folder of tool-pose roadmaps shared between the plans of one initial pose.

Every Table 1 row that replays or searches a roadmap (TO+CBN-IRL and TO+BN-IRL at both etas,
and Dijkstra) builds pose ``k``'s roadmap from the same world and settings, seeded
``seed + k``: the same roadmap five times, and reading one back is far cheaper than building it
(``benchmarks/bench_roadmap_cache.py``). With a cache folder the first plan that needs a
roadmap writes it there and the others read it back, bit for bit the same arrays
(:func:`save_roadmap` keeps every dtype), so the plans do not change.

A file is named by the SHA-256 of the world (its JSON form and the start's bytes), the roadmap
settings and the code that builds it: every file of the ``cbnirl.sim`` package (sources and
assets), so a roadmap written by other code is never read back. Files are written atomically;
two workers that build the same roadmap at once write the same bytes. A roadmap of 5000 states
takes about 0.7 MB (Table 1 writes 400 of them).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

from cbnirl.analysis.store.io import atomic_write
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.tool.roadmap import (
    RoadmapBuilder,
    ToolRoadmap,
    ToolRoadmapConfig,
    build_tool_roadmap,
)

_ARRAYS = ("states", "neighbors", "features", "collision")


@lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of every file of the ``cbnirl.sim`` package (names and contents)."""
    import cbnirl.sim

    root = Path(cbnirl.sim.__file__).parent
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def roadmap_key(world: PipeWorld, config: ToolRoadmapConfig) -> str:
    """The cache file name (without suffix) of ``world``'s roadmap with ``config``."""
    h = hashlib.sha256(code_digest().encode())
    h.update(json.dumps({"world": world.to_dict(), "config": config.to_dict()}, sort_keys=True)
             .encode())  # fmt: skip
    h.update(np.ascontiguousarray(world.start, dtype=float).tobytes())
    h.update(np.float64(world.weight).tobytes())
    return h.hexdigest()


def save_roadmap(path: str | Path, roadmap: ToolRoadmap) -> Path:
    """Write ``roadmap`` to ``path`` (``.npz``), atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a name
            np.savez(
                f,
                **{name: getattr(roadmap, name) for name in _ARRAYS},
                feature_names=np.array(roadmap.feature_names, dtype=str),
                ends=np.array([roadmap.start, roadmap.goal], dtype=np.int64),
            )

    return atomic_write(path, write)


def load_roadmap(path: str | Path) -> ToolRoadmap:
    """A roadmap written by :func:`save_roadmap`.

    Raises
    ------
    OSError, ValueError, KeyError
        If the file is missing, not an ``.npz`` or lacks a field.
    """
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in _ARRAYS}
        names = tuple(str(x) for x in data["feature_names"])
        start, goal = (int(x) for x in data["ends"])
    return ToolRoadmap(arrays["states"], arrays["neighbors"], arrays["features"], names, start,
                       goal, arrays["collision"])  # fmt: skip


def cached_builder(folder: str | Path) -> RoadmapBuilder:
    """A drop-in for :func:`~cbnirl.sim.tool.roadmap.build_tool_roadmap` that reads each
    roadmap from ``folder`` where it is there and writes it there where not. An unreadable file
    (a disk that filled, say) is rebuilt and replaced, with a warning."""
    folder = Path(folder)

    def build(
        world: PipeWorld, config: ToolRoadmapConfig | None = None, progress: bool = True
    ) -> ToolRoadmap:
        cfg = config or ToolRoadmapConfig()
        path = folder / f"{roadmap_key(world, cfg)}.npz"
        if path.is_file():
            try:
                return load_roadmap(path)
            except (OSError, ValueError, KeyError) as exc:
                warnings.warn(f"{path}: unreadable cached roadmap ({exc!r}); rebuilding it",
                              stacklevel=2)  # fmt: skip
        roadmap = build_tool_roadmap(world, cfg, progress=progress)
        save_roadmap(path, roadmap)
        return roadmap

    return build
