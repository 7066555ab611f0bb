"""Seeded random sweep over path lengths and jerk weights, judged by the independent evaluator."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SolverCache
from trajplan.errors import InfeasibleProblem
from trajplan.learn.cases import random_walk

from tests.evaluator import check_response

CASES = [(2, 0.0), (2, 0.7), (3, 0.3), (4, 0.05), (5, 0.95), (6, 0.0), (6, 0.5), (8, 0.9), (12, 0.2),
         (12, 0.6), (17, 0.4), (24, 0.0), (24, 0.8), (33, 0.5), (48, 0.3), (60, 0.1)]


@pytest.fixture(scope="module")
def cache() -> SolverCache:
    return SolverCache()


@pytest.mark.parametrize(("n_waypoints", "jerk_weight"), CASES)
def test_sweep_invariants(gen3: RobotProfile, cache: SolverCache, n_waypoints: int, jerk_weight: float) -> None:
    rng = np.random.default_rng(1000 + n_waypoints * 7 + int(jerk_weight * 100))
    waypoints = random_walk(gen3, n_waypoints, rng)
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    result = plan(problem, cache).to_dict()
    assert result["status"] in ("optimal", "feasible")
    assert result["iterations"] > 0 or n_waypoints == 2
    check_response(result, waypoints, gen3, jerk_weight)


def test_refinement_never_worse_than_its_start(gen3: RobotProfile, cache: SolverCache) -> None:
    rng = np.random.default_rng(7)
    for n_waypoints in (6, 12):
        waypoints = random_walk(gen3, n_waypoints, rng)
        problem = PlanProblem.create(gen3, waypoints, 0.4)
        start = plan(problem, cache, refine=False)
        refined = plan(problem, cache)
        assert start.iterations == 0 and start.status == "feasible"
        check_response(start.to_dict(), waypoints, gen3, 0.4)
        assert refined.objective <= start.objective + 1e-9


def test_poor_start_still_converges(gen3: RobotProfile, cache: SolverCache) -> None:
    """A start far from the optimum (uniform 10 s intervals, or tiny infeasible ones) still ends feasible."""
    rng = np.random.default_rng(11)
    waypoints = random_walk(gen3, 8, rng)
    problem = PlanProblem.create(gen3, waypoints, 0.5)
    best = plan(problem, cache)
    for initial in (np.full(7, 10.0), np.full(7, 0.01)):
        result = plan(problem, cache, initial_intervals=initial, warm_start="model", model_version="test")
        check_response(result.to_dict(), waypoints, gen3, 0.5)
        assert result.warm_start == "model"
        assert result.objective <= best.objective * 1.05


@pytest.mark.parametrize("jerk_weight", [0.0, 0.5])
def test_three_waypoints_match_a_grid_search(gen3: RobotProfile, cache: SolverCache, jerk_weight: float) -> None:
    """With two intervals the optimum is a 1-D search over their ratio (the scale is then analytic)."""
    from trajplan.core.evaluate import scaled

    waypoints = np.array([[0.0] * 6, [0.8, 0.5, -0.6, 0.2, 0.4, 1.5], [1.0, 0.6, 0.2, -0.5, 0.5, 1.6]])
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    grid_best = min(scaled(problem, np.array([1.0, r])).objective for r in np.geomspace(0.05, 20, 2001))
    result = plan(problem, cache)
    assert result.status == "optimal"
    assert result.objective <= grid_best * (1 + 1e-4)


def test_early_stop_is_reported_as_feasible_not_optimal(gen3: RobotProfile) -> None:
    from trajplan.core.sqp import SolverSettings

    capped = SolverCache(SolverSettings(max_iterations=2))
    waypoints = random_walk(gen3, 12, np.random.default_rng(21))
    result = plan(PlanProblem.create(gen3, waypoints, 0.3), capped)
    assert result.status == "feasible"
    assert result.iterations <= 2
    check_response(result.to_dict(), waypoints, gen3, 0.3)


def test_solver_build_is_reported_apart_from_total(gen3: RobotProfile) -> None:
    class SlowBuild(SolverCache):
        """Building takes at least 0.5 s more, so a total that included it could not stay under 0.4 s."""

        def get(self, n_waypoints: int, bounded: tuple[bool, ...]):  # type: ignore[no-untyped-def]
            solver, build_ms = super().get(n_waypoints, bounded)
            if build_ms:
                time.sleep(0.5)
                build_ms += 500.0
            return solver, build_ms

    fresh = SlowBuild()
    waypoints = random_walk(gen3, 9, np.random.default_rng(4))
    first = plan(PlanProblem.create(gen3, waypoints, 0.5), fresh).timings_ms
    second = plan(PlanProblem.create(gen3, waypoints, 0.5), fresh).timings_ms
    assert first["solver_build"] >= 500.0 and second["solver_build"] == 0.0
    assert first["total"] < 400.0
    for timings in (first, second):
        assert {"inference", "sqp", "total"} <= set(timings)
        assert timings["total"] >= timings["sqp"]


@pytest.mark.parametrize("bad", [np.full(5, np.nan), np.array([1.0, -1.0, 1.0, 1.0, 1.0]), np.ones(3)])
def test_unusable_warm_start_falls_back_to_the_heuristic(
    gen3: RobotProfile, cache: SolverCache, bad: np.ndarray
) -> None:
    waypoints = random_walk(gen3, 6, np.random.default_rng(8))
    result = plan(PlanProblem.create(gen3, waypoints, 0.5), cache, initial_intervals=bad, warm_start="model",
                  model_version="v")
    assert result.warm_start == "heuristic" and result.model_version is None
    check_response(result.to_dict(), waypoints, gen3, 0.5)


def test_start_outside_a_position_range_falls_back_to_the_heuristic(gen3: RobotProfile, cache: SolverCache) -> None:
    """Near a limit, badly proportioned intervals overshoot it; refine=False must still return a safe plan."""
    upper = gen3.limits.position_upper
    waypoints = np.zeros((4, 6))
    waypoints[1, 1] = 0.98 * upper[1]
    waypoints[2, 1] = 0.97 * upper[1]
    waypoints[3, 1] = -0.5
    from trajplan.core.evaluate import scaled

    skewed = np.array([0.05, 3.0, 0.05])
    assert scaled(PlanProblem.create(gen3, waypoints, 0.3), skewed).hull_ratio["position"] > 1.0
    for refine in (False, True):
        result = plan(PlanProblem.create(gen3, waypoints, 0.3), cache, initial_intervals=skewed,
                      warm_start="model", model_version="v", refine=refine)
        assert result.warm_start == "heuristic"
        check_response(result.to_dict(), waypoints, gen3, 0.3)


@settings(max_examples=40, deadline=None)
@given(
    n_waypoints=st.integers(2, 9),
    jerk_weight=st.floats(0.0, 0.99),
    seed=st.integers(0, 2**31),
    spread=st.sampled_from([0.0, 0.01, 0.3, 1.0, 3.0]),
)
def test_any_request_inside_the_limits_plans_or_says_infeasible(
    gen3: RobotProfile, n_waypoints: int, jerk_weight: float, seed: int, spread: float
) -> None:
    """Waypoints anywhere inside the limits (repeats, tiny and huge steps, near the limits): a trajectory that
    passes the independent evaluator, or the `infeasible` error; nothing else."""
    rng = np.random.default_rng(seed)
    lower = np.where(gen3.limits.bounded, gen3.limits.position_lower, -20.0)
    upper = np.where(gen3.limits.bounded, gen3.limits.position_upper, 20.0)
    centre = rng.uniform(lower, upper)
    waypoints = np.clip(centre + spread * rng.normal(size=(n_waypoints, gen3.dof)), lower, upper)
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    try:
        result = plan(problem, _SHARED_CACHE)
    except InfeasibleProblem:
        return
    check_response(result.to_dict(), waypoints, gen3, jerk_weight)


_SHARED_CACHE = SolverCache()
