"""A given (learned) start is refined from even where it leaves a position range; only where the SQP finds no
trajectory inside the limits from it is the path planned again from the heuristic start."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import planner
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_start, time_scaled_starts
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


@pytest.fixture(scope="module")
def gen3() -> RobotProfile:
    return load_profile("kinova_gen3_6dof")


def _outside_starts(profile: RobotProfile, count: int) -> list[tuple[PlanProblem, np.ndarray]]:
    """Seeded tool paths with a start (the heuristic's shape, each interval off by up to ×1.6) whose time-scaled
    curve leaves a position range."""
    rng = np.random.default_rng(42)
    found = []
    while len(found) < count:
        path, _ = tool_path(profile, rng, int(rng.integers(6, 30)))
        problem = PlanProblem.create(profile, path, float(rng.uniform(0, 0.95)))
        intervals = heuristic_start(problem).intervals * np.exp(rng.uniform(-0.5, 0.5, len(path) - 1))
        (start,) = time_scaled_starts(problem, [intervals])
        if start.ratios["position"] > 1.0 + 1e-6:
            found.append((problem, intervals))
    return found


def test_a_start_outside_a_range_is_refined(gen3: RobotProfile) -> None:
    solver = SqpSolver()
    planned, from_model = 0, 0
    for problem, intervals in _outside_starts(gen3, 6):
        try:
            result = plan(problem, solver, initial_intervals=intervals, warm_start="model", model_version="m")
        except InfeasibleProblem:
            with pytest.raises(InfeasibleProblem):  # then the heuristic's start found none either
                plan(problem, solver)
            continue
        planned += 1
        check_response(result.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
        if result.warm_start == "model":
            assert result.model_version == "m"
            from_model += 1
        else:  # planned again from the heuristic: the same plan as from the heuristic start
            assert result.objective == pytest.approx(plan(problem, solver).objective, rel=1e-9)
    assert planned >= 4 and from_model == planned


def test_a_failed_start_is_planned_again_from_the_heuristic(
    gen3: RobotProfile, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the SQP finds nothing inside the limits from the given start, the answer is the heuristic's plan."""
    problem, intervals = _outside_starts(gen3, 1)[0]
    refine = planner._refine
    starts: list[np.ndarray] = []

    def first_fails(problem_, solver_, start, *args):  # type: ignore[no-untyped-def]
        starts.append(start.intervals)
        if len(starts) == 1:
            raise InfeasibleProblem("no trajectory inside the position limits was found")
        return refine(problem_, solver_, start, *args)

    monkeypatch.setattr(planner, "_refine", first_fails)
    result = plan(problem, SqpSolver(), initial_intervals=intervals, warm_start="model", model_version="m")
    assert (result.warm_start, result.model_version) == ("heuristic", None)
    np.testing.assert_allclose(starts[1], planner.heuristic_time_law(problem).intervals)
    assert not np.allclose(starts[0], starts[1])
    check_response(result.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
