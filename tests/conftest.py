"""Shared test options: slow cases run only with --run-slow, scaled by CBNIRL_SLOW_SCALE."""

from __future__ import annotations

import os

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (make test does, scaled down)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def slow_scale() -> float:
    """Size factor of slow tests: 1 is full size; CI uses less."""
    return float(os.environ.get("CBNIRL_SLOW_SCALE", "1"))
