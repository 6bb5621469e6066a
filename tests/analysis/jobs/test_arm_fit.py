"""The arm's fit settings: ``arm fit``'s defaults in one place, the tempering text parsed, and bad
values raising the one usage error (exit 2 at the command line)."""

from __future__ import annotations

import pytest

from cbnirl.analysis.errors import UsageError
from cbnirl.analysis.jobs.arm_fit import (
    ARM_ALPHA,
    ARM_BETAS,
    ARM_SPLIT_MERGE,
    ARM_TEMPERING,
    arm_fit_config,
    check_n_states,
    parse_tempering,
)
from cbnirl.models.errors import ModelInputError


def test_parse_tempering() -> None:
    assert parse_tempering("1,0.5,0.25") == (1.0, 0.5, 0.25)
    assert parse_tempering(ARM_TEMPERING) == ARM_BETAS == (1.0, 0.5, 0.25, 0.1)
    assert parse_tempering("none") is parse_tempering(" Off ") is parse_tempering("") is None
    with pytest.raises(UsageError, match="--tempering 'hot'"):
        parse_tempering("hot")


def test_the_default_config_is_the_arms() -> None:
    cfg = arm_fit_config()
    assert (cfg.method, cfg.eta, cfg.alpha, cfg.num_slots) == ("cbnirl-subsets", 0.001, 1000.0, 10)
    assert cfg.alpha == ARM_ALPHA and cfg.tempering == ARM_BETAS
    assert cfg.split_merge == ARM_SPLIT_MERGE == 1
    assert (cfg.chains, cfg.warmup, cfg.samples, cfg.seed) == (4, 500, 3000, 0)
    assert arm_fit_config(tempering="none").tempering is None


def test_bad_values_raise() -> None:
    with pytest.raises(UsageError, match="--n-states 99: expected at least 100"):
        check_n_states(99)
    check_n_states(100)
    with pytest.raises(ModelInputError):
        arm_fit_config(chains=0)
