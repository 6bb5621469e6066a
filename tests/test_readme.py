"""The README's examples run as written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from cbnirl.sim.plane.worlds import world_from_dict

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def test_world_example_is_valid() -> None:
    (block,) = _blocks("json")
    world = world_from_dict(json.loads(block), "README")
    assert world.kind == "passage" and world.n_walls == 2


def test_python_examples_run(tmp_path, monkeypatch) -> None:
    """All Python blocks, in order, in one namespace (scaled down to test size)."""
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    small = {
        "n_states=5000": "n_states=2500",
        "ProblemConfig()": "ProblemConfig(roadmap=RoadmapConfig(n_states=2500))",
        "chains=4))": "chains=1, samples=20, warmup=5))",
        '"cbnirl-py05"': '"cbnirl-py05-readme"',
    }
    for block in _blocks("python"):
        for old, new in small.items():
            block = block.replace(old, new)
        exec(compile(block, "README", "exec"), scope)
    qt = scope["qt"]
    assert qt.q_obs.ndim == 4 and np.isfinite(qt.q_obs).all()
    assert (tmp_path / "runs" / "mine" / "report.html").is_file()
    from cbnirl.models.variants import get_variant

    assert get_variant("cbnirl-py05-readme").discount == 0.5
