"""A run's config.json records its world's JSON form; every kind of world reads back from it,
including the forms saved runs already hold."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbnirl.analysis.store.run import world_from_config
from cbnirl.sim.errors import WorldError
from cbnirl.sim.registry import load_world, world_kinds

# The world of a clamp run as config.json records it (`cbnirl arm fit --pipe straight`).
PIPE_CONFIG = {
    "type": "pipe",
    "name": "straight",
    "pipe": {
        "name": "straight",
        "centerline": [[0.45, -0.2, 0.25], [0.45, 0.2, 0.25]],
        "radius": 0.03,
    },
    "start": [0.45, -0.1, 0.4, 0.0, 0.3623577544766736, 0.9320390859672263],
    "orientation_weight": 0.1,
}


@pytest.mark.parametrize(
    ("kind", "name"), [(kind.name, name) for kind in world_kinds() for name in kind.builtins]
)
def test_every_kind_reads_back_from_a_run_config(kind, name) -> None:
    world = load_world(name, kind)
    back = world_from_config(json.loads(json.dumps(world.to_dict())))
    assert type(back) is type(world) and back.kind == world.kind and back.name == world.name
    # Exactly; a tilted pegboard to an ulp (reading re-orthogonalises its x axis).
    tol = 1e-12 if kind == "pegboard" else 0.0
    f, g = back.features(world.guidance), world.features(world.guidance)
    assert np.allclose(f, g, rtol=0, atol=tol)


def test_a_saved_pipe_config_reads_back() -> None:
    world = world_from_config(PIPE_CONFIG)
    assert world.kind == "pipe" and world.name == "straight"
    assert world.to_dict() == PIPE_CONFIG
    assert world.source == "run config"


def test_a_pegboard_config_is_a_peg_world() -> None:
    world = world_from_config(load_world("test", "pegboard").to_dict())
    assert world.kind == "peg" and world.board.target == 1


def test_an_unknown_world_type_names_the_config() -> None:
    with pytest.raises(WorldError, match="run config.*'type'.*'blob'"):
        world_from_config({**PIPE_CONFIG, "type": "blob"})
