"""The planner's pressed split (`planner._pressed_spans_per_interval`): a one-span plan that keeps every limit but
whose Bézier hull holds it at a position limit is planned again with 2 spans in those intervals, from itself, when
the first-order estimate (the position rows' multipliers times the room the hull hides) says it gains ≥ 0.3 %."""

from __future__ import annotations

import time

import numpy as np
import pytest
from seeded_paths import bench_tool_paths
from trajplan.core import planner
from trajplan.core.evaluate import evaluate
from trajplan.core.planner import plan
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_time_law

from tests.evaluator import check_response

SOLVER = SqpSolver()


def test_pressed_plans_are_split_where_it_pays_and_never_worse(gen3: RobotProfile) -> None:
    """Ten 24-waypoint tool paths (measured: six split, 0.3–8.4 % lower; the others unchanged)."""
    split_gains = []
    for problem in bench_tool_paths(gen3, 24, 10):
        one_span = plan(problem, SOLVER, include_samples=False, split_pressed=False)
        result = plan(problem, SOLVER, include_samples=False)
        assert result.objective <= one_span.objective * (1 + 1e-9)
        if len(result.knots) > len(one_span.knots):
            split_gains.append(1 - result.objective / one_span.objective)
            check_response(result.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
        else:
            assert result.objective == one_span.objective
    assert len(split_gains) >= 4
    assert min(split_gains) >= 1e-3 and max(split_gains) >= 0.02


def test_no_split_without_active_position_rows_or_after_a_split(gen3: RobotProfile) -> None:
    problem = bench_tool_paths(gen3, 24, 1)[0]
    best = evaluate(problem, heuristic_time_law(problem).intervals)
    ones = np.ones(problem.n_waypoints - 1, dtype=np.int64)
    quiet = np.zeros((problem.n_waypoints - 1, problem.dof))
    assert planner._pressed_spans_per_interval(problem, best, quiet, ones, SolverSettings()) is None
    assert planner._pressed_spans_per_interval(problem, best, quiet + 1.0, ones * 2, SolverSettings()) is None


def test_past_the_condensed_size_only_a_large_estimate_splits(gen3: RobotProfile) -> None:
    """The estimate is linear in the multipliers: the smallest uniform multiplier m₀ at which the split is asked for
    puts the estimate at `_PRESSED_GAIN` (0.3 %). Where the split spline's QP would not be condensed, it is asked for
    only from `_PRESSED_PAST_BOUND` (1 %) on: just below (f = 1 % / 0.3 %, 0.9 f m₀) not, just above (1.1 f m₀)
    yes; and never where the one-span plan's own QP was not condensed either (a longer path, whose retry grows with
    it)."""
    problem = bench_tool_paths(gen3, 24, 1)[0]
    best = evaluate(problem, heuristic_time_law(problem).intervals)
    ones = np.ones(problem.n_waypoints - 1, dtype=np.int64)
    uniform = np.ones((problem.n_waypoints - 1, problem.dof))
    roomy = SolverSettings(condense_free_below=10**6)
    tight = SolverSettings(condense_free_below=0)
    sparse = SolverSettings(condense_free_below=0, condense_below=problem.n_waypoints - 2)

    def asked(multiplier: float, settings: SolverSettings) -> bool:
        return planner._pressed_spans_per_interval(problem, best, multiplier * uniform, ones, settings) is not None

    low, high = 1e-12, 1e6
    assert not asked(low, roomy) and asked(high, roomy)
    for _ in range(60):
        middle = np.sqrt(low * high)
        low, high = (low, middle) if asked(middle, roomy) else (middle, high)
    factor = planner._PRESSED_PAST_BOUND / planner._PRESSED_GAIN
    assert asked(0.9 * factor * high, roomy) and not asked(0.9 * factor * high, tight)
    assert asked(1.1 * factor * high, tight) and not asked(1.1 * factor * high, sparse)
    assert not asked(1e6, sparse)


class _RetryOutOfTime(SqpSolver):
    """Every solve after the first starts past its deadline (as a request whose time ran out in the first)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def solve(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self.calls += 1
        if self.calls > 1:
            args = (*args[:4], time.monotonic() - 1.0)
            kwargs.pop("deadline", None)
        return super().solve(*args, **kwargs)


def test_a_split_the_deadline_stops_at_once_leaves_the_one_span_plan(gen3: RobotProfile) -> None:
    for problem in bench_tool_paths(gen3, 24, 10):
        one_span = plan(problem, SOLVER, include_samples=False, split_pressed=False)
        solver = _RetryOutOfTime()
        result = plan(problem, solver, include_samples=False)
        if solver.calls > 1:  # it was to be split
            break
    else:
        pytest.fail("no path of ten was split")
    assert result.objective == one_span.objective
    assert len(result.knots) == len(one_span.knots)
    assert (result.status, result.solver_status) == (one_span.status, one_span.solver_status)
