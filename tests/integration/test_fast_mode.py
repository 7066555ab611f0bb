"""Fast mode (`refine: false`, issue 12 item 5): the answer is the better of the model's time-scaled start and the
heuristic's, so it is never infeasible where the heuristic start keeps the limits, and never worse than it."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_start, heuristic_time_law, time_scaled_starts
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


@pytest.fixture(scope="module")
def gen3() -> RobotProfile:
    return load_profile("kinova_gen3_6dof")


@pytest.mark.parametrize("seed", range(10))
def test_fast_mode_takes_the_better_start(gen3: RobotProfile, seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(4, 24)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    heuristic = heuristic_start(problem)
    # a prediction of the kind a poor model makes: the heuristic's shape, each interval off by up to ×3 either way
    predicted = heuristic.intervals * np.exp(rng.uniform(-1.1, 1.1, heuristic.intervals.size))
    try:
        fast = plan(problem, SqpSolver(), initial_intervals=predicted, warm_start="model", model_version="m",
                    refine=False)
    except InfeasibleProblem:
        assert not heuristic.within_limits  # neither start keeps the position limits: only the SQP could
        return
    assert fast.iterations == 0
    if heuristic.within_limits:
        check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
        assert fast.objective <= heuristic.objective * (1 + 1e-12)
    assert fast.warm_start in ("model", "heuristic")
    assert (fast.model_version == "m") == (fast.warm_start == "model")


# Seeds whose perturbed optimum leaves a position range where the heuristic start keeps every limit (found by a
# sweep over seeds 900–1049; the others' perturbed optimum stays inside or the heuristic's leaves a range too)
_OUTSIDE_SEEDS = (908, 926, 948, 969, 978, 987)


@pytest.mark.parametrize("seed", _OUTSIDE_SEEDS)
def test_a_start_outside_a_position_range_is_blended_back_inside(gen3: RobotProfile, seed: int) -> None:
    """A given start of the kind a good model makes (the optimum's intervals, each off by up to ±25 %) whose
    curve leaves a position range, where the heuristic's keeps every limit: fast mode answers with a blend of
    the two shapes (`planner._best_blend`), inside every limit and better than the heuristic start (without the
    blend the answer would be the heuristic start itself)."""
    rng = np.random.default_rng(seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(8, 30)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    solver = SqpSolver()
    heuristic = heuristic_time_law(problem)
    optimum = plan(problem, solver, knots_per_interval=1)
    predicted = np.diff(optimum.waypoint_times) * np.exp(rng.uniform(-0.25, 0.25, problem.n_waypoints - 1))
    (given,) = time_scaled_starts(problem, [predicted])
    assert heuristic.within_limits and not given.within_limits
    assert given.ratios["position"] > 1.0
    fast = plan(problem, solver, initial_intervals=predicted, warm_start="model", model_version="m", refine=False)
    check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
    assert fast.warm_start == "model"
    assert fast.objective < heuristic.objective
    assert fast.objective >= optimum.objective * (1 - 1e-9)
