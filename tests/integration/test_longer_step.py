"""The line search's longer step (`SolverSettings.longest_step`, `sqp._longer_step`): where the clipped QP Hessian
overstates the curvature along its step, the step the exact Hessian says is best along that direction is tried
beyond the full one, and kept only where it lowers the merit."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import sqp
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


def _step(slope: float, curvature: float) -> sqp._Step:
    empty = np.zeros(0)
    return sqp._Step(empty, empty, slope, slope + curvature / 2, empty, 0.0, empty, empty, curvature)


@pytest.mark.parametrize(
    ("slope", "curvature", "longest", "expected"),
    [
        (-1.0, 0.1, 4.0, 4.0),  # the exact minimum at 10 full steps: capped
        (-1.0, 0.4, 4.0, 2.5),
        (-1.0, 0.8, 4.0, None),  # 1.25 full steps: not worth a trial
        (-1.0, 0.0, 4.0, None),  # no positive curvature along the step: no minimum to aim at
        (-1.0, -0.3, 4.0, None),
        (-1.0, 0.1, 1.0, None),  # switched off
    ],
)
def test_the_longer_step_is_the_exact_models_minimum_along_the_step(
    slope: float, curvature: float, longest: float, expected: float | None
) -> None:
    assert sqp._longer_step(_step(slope, curvature), longest) == expected


def test_longer_steps_cut_the_linear_tail_of_a_long_path(gen3: RobotProfile) -> None:
    """A 96-waypoint tool path (seeded) in the sparse QP, whose Hessian is clipped span by span: the same optimum
    in fewer iterations (measured at session 8: 16 → 10; the dense QP, clipped as a whole, takes 8 either way).
    Both converge fully (no stall stop), so the tail is all there to cut."""
    rng = np.random.default_rng(96)
    for _ in range(2):
        waypoints = tool_path(gen3, rng, 96)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    sparse = {"condense_below": 0, "condense_free_below": 0, "stall_tolerance": None}
    full_steps_only = plan(problem, SqpSolver(SolverSettings(longest_step=1.0, **sparse)), include_samples=False)
    longer = plan(problem, SqpSolver(SolverSettings(**sparse)), include_samples=False)
    assert longer.iterations <= 0.75 * full_steps_only.iterations
    assert longer.objective <= full_steps_only.objective * (1 + 1e-6)
    check_response(longer.to_dict(), waypoints, gen3, jerk_weight)
