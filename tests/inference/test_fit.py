"""Fitting: determinism and bad settings."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from cbnirl.inference.fit import FitConfig, fit
from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.models.errors import ModelInputError
from cbnirl.models.qtables import precompute_qtables
from cbnirl.sim.builtins import sinusoid
from cbnirl.sim.roadmap import RoadmapConfig

SMALL = FitConfig(samples=150, warmup=50, chains=2)


@functools.cache
def _small_problem():
    prep = prepare(
        sinusoid(),
        config=ProblemConfig(roadmap=RoadmapConfig(n_states=900, seed=2)),
        progress=False,
    )
    return prep.problem, precompute_qtables(prep.problem, progress=False)


@pytest.mark.parametrize("chain_method", ["vectorized", "sequential"])
def test_same_seed_same_chains(chain_method: str) -> None:
    problem, qt = _small_problem()
    cfg = dataclasses.replace(SMALL, chain_method=chain_method, seed=4)
    a, b = fit(problem, qt, cfg, progress=False), fit(problem, qt, cfg, progress=False)
    for key in a.samples:
        np.testing.assert_array_equal(a.samples[key], b.samples[key])
    c = fit(problem, qt, dataclasses.replace(cfg, seed=5), progress=False)
    assert not np.array_equal(a.samples["z"], c.samples["z"])


def test_chains_differ_from_each_other() -> None:
    problem, qt = _small_problem()
    res = fit(problem, qt, SMALL, progress=False)
    assert not np.array_equal(res.samples["z"][0], res.samples["z"][1])


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"eta": 0.0}, "eta"),
        ({"eta": -1.0}, "eta"),
        ({"alpha": 0.0}, "alpha"),
        ({"chains": 0}, "chains"),
        ({"samples": 0}, "samples"),
        ({"num_slots": 0}, "num_slots"),
        ({"anneal_final_temperature": 0.0}, "anneal"),
        ({"method": "nope"}, "method"),
    ],
)
def test_bad_settings_are_named(change: dict, name: str) -> None:
    problem, qt = _small_problem()
    with pytest.raises(ModelInputError, match=name):
        fit(problem, qt, dataclasses.replace(SMALL, **change), progress=False)


def test_variant_needs_matching_tables() -> None:
    problem, qt = _small_problem()
    with pytest.raises(ModelInputError, match="family"):
        fit(problem, qt, dataclasses.replace(SMALL, method="cbnirl-subsets"), progress=False)
