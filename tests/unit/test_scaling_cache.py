"""`sqp._Scaling.of`: the per-problem constants are made once for the problem planned last, and never handed to
another problem (one with the same waypoints and other limits included)."""

from __future__ import annotations

import numpy as np
from trajplan.core import sqp
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile


def test_the_same_problem_reuses_its_scaling_and_another_gets_its_own() -> None:
    profile = load_profile("kinova_gen3_6dof")
    waypoints = np.array([[0.0] * 6, [0.5, -0.3, 0.2, 0.4, 0.1, -0.6]])
    first = PlanProblem.create(profile, waypoints, 0.4)
    slower = PlanProblem.create(profile, waypoints, 0.4, {"velocity": (0.5 * profile.limits.velocity).tolist()})
    scaling = sqp._Scaling.of(first)
    assert sqp._Scaling.of(first) is scaling
    other = sqp._Scaling.of(slower)
    assert other is not scaling and other.problem is slower
    np.testing.assert_allclose(other.velocity, 0.5 * scaling.velocity)
    assert sqp._Scaling.of(first) is not scaling  # one entry: the last problem's
    np.testing.assert_array_equal(sqp._Scaling.of(first).velocity, scaling.velocity)
