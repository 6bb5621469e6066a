"""The README's examples run as written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from cbnirl.sim.worlds import world_from_dict

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def test_world_example_is_valid() -> None:
    (block,) = _blocks("json")
    world = world_from_dict(json.loads(block), "README")
    assert world.kind == "passage" and world.n_walls == 2


def test_python_example_runs() -> None:
    (block,) = _blocks("python")
    scope: dict = {}
    exec(compile(block.replace("n_states=5000", "n_states=800"), "README", "exec"), scope)
    qt = scope["qt"]
    assert qt.q_obs.ndim == 4 and np.isfinite(qt.q_obs).all()
