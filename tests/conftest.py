"""Shared fixtures and the independent evaluator used by the planner tests."""

from __future__ import annotations

import pytest
from trajplan.core.robot import RobotProfile, load_profile


@pytest.fixture(scope="session")
def gen3() -> RobotProfile:
    return load_profile("kinova_gen3_6dof")
