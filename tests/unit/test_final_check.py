"""The last check before any plan leaves the core rejects what it must: a missed waypoint, motion at an end, a limit
exceeded anywhere on a span's hull; and passes the plan the planner returns."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline, make_interp_spline
from trajplan.core.evaluate import evaluate, time_scaled
from trajplan.core.planner import final_check
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.warm_start import heuristic_start
from trajplan.errors import TrajplanError

WAYPOINTS = np.array([[0.0] * 6, [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]])


@pytest.fixture
def problem(gen3: RobotProfile) -> PlanProblem:
    return PlanProblem.create(gen3, WAYPOINTS, 0.5)


def test_a_feasible_start_passes(problem: PlanProblem) -> None:
    ratios = final_check(problem, heuristic_start(problem))
    assert max(ratios.values()) <= 1.0 + 1e-9


def test_a_missed_waypoint_is_refused(problem: PlanProblem) -> None:
    start = heuristic_start(problem)
    coefficients = start.spline.c.copy()
    coefficients[4, 2] += 1e-4  # an inner control point: the curve misses waypoint 1 by about that
    moved = dataclasses.replace(start, spline=BSpline(start.spline.t, coefficients, 5))
    with pytest.raises(TrajplanError, match="misses a waypoint"):
        final_check(problem, moved)


def test_motion_at_an_end_is_refused(problem: PlanProblem) -> None:
    start = heuristic_start(problem)
    zero, moving = np.zeros(6), np.full(6, 1e-3)  # 1 mrad/s at the start, every waypoint still passed exactly
    spline = make_interp_spline(start.times, WAYPOINTS, k=5, bc_type=([(1, moving), (2, zero)], [(1, zero), (2, zero)]))
    with pytest.raises(TrajplanError, match="requested states"):
        final_check(problem, dataclasses.replace(start, spline=BSpline(spline.t, spline.c, 5)))


def test_a_limit_exceeded_between_samples_is_refused(problem: PlanProblem) -> None:
    fast = time_scaled(evaluate(problem, heuristic_start(problem).intervals), 0.5, problem.jerk_weight)
    with pytest.raises(TrajplanError, match="exceeds its"):
        final_check(problem, fast)
