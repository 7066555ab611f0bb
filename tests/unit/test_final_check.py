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


@pytest.mark.parametrize("seed", range(6))
def test_the_reported_ratios_are_the_splines_own_on_the_sampled_grid(gen3: RobotProfile, seed: int) -> None:
    """`max_limit_ratio` comes from Bernstein sums of each span's ordinates: it must equal the spline evaluated by
    scipy at the same 65 instants of every span (ends included), and lie below the hull bound."""
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.normal(0.0, 0.4, (int(rng.integers(2, 14)), 6)), axis=0)
    waypoints = np.clip(waypoints, gen3.limits.position_lower * 0.9, gen3.limits.position_upper * 0.9)
    problem = PlanProblem.create(gen3, waypoints, float(rng.uniform(0, 0.95)))
    start = heuristic_start(problem)
    ratios = final_check(problem, start)
    knots = np.unique(start.spline.t)
    fractions = np.arange(65) / 64
    grid = (knots[:-1, None] + np.diff(knots)[:, None] * fractions[None, :]).ravel()
    limits = problem.limits
    by_scipy = {
        "velocity": np.max(np.abs(start.spline(grid, 1)) / limits.velocity),
        "acceleration": np.max(np.abs(start.spline(grid, 2)) / limits.acceleration),
        "jerk": np.max(np.abs(start.spline(grid, 3)) / limits.jerk),
    }
    bounded = limits.bounded
    upper, lower = limits.position_upper[bounded], limits.position_lower[bounded]
    by_scipy["position"] = np.max(np.abs(start.spline(grid)[:, bounded] - (upper + lower) / 2) / ((upper - lower) / 2))
    for kind, value in by_scipy.items():
        assert ratios[kind] == pytest.approx(value, rel=1e-10, abs=1e-12), kind
        assert ratios[kind] <= start.hull_ratio[kind] + 1e-12, kind
