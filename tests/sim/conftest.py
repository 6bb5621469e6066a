"""Fixtures shared by the arm tests."""

from __future__ import annotations

import pytest

from cbnirl.sim.arm.kinematics import ArmKinematics


@pytest.fixture(scope="session")
def kin() -> ArmKinematics:
    """The UR5e's differentiable kinematics (pytorch-kinematics), built once: it holds no state
    a test could change."""
    return ArmKinematics()
