"""A solve that stops before converging (iteration cap, deadline, stall) never returns an iterate outside a limit
when one inside all of them was reached: from a start inside every limit, whatever the cap, the answer keeps
every limit."""

from __future__ import annotations

import numpy as np
from trajplan.core.evaluate import evaluate_knots, refined_knots
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.spline import times_from_intervals
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_start
from trajplan.learn.dataset import tool_path


def test_a_capped_solve_from_a_start_inside_the_limits_stays_inside(gen3: RobotProfile) -> None:
    rng = np.random.default_rng(41)
    checked = 0
    for _ in range(12):
        waypoints = tool_path(gen3, rng, 12)[0]
        problem = PlanProblem.create(gen3, waypoints, float(rng.uniform(0, 0.95)))
        start = heuristic_start(problem)
        if not start.within_limits:
            continue
        counts = np.ones(problem.n_waypoints - 1, dtype=int)
        knot_times, positions = refined_knots(start, waypoints, counts)
        for cap in range(1, 7):
            outcome = SqpSolver(SolverSettings(max_iterations=cap)).solve(
                problem, np.diff(knot_times), positions, counts
            )
            reached = evaluate_knots(problem, times_from_intervals(outcome.spans), outcome.knot_positions, counts)
            assert max(reached.hull_ratio.values()) <= 1.0 + 1e-9, (cap, reached.hull_ratio)
            checked += 1
    assert checked >= 30
