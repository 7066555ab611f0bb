"""The benchmark's evaluator and the peers it judges."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.bench import peers
from trajplan.bench.judge import Trajectory, judge
from trajplan.core.paths import random_walk
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile


def test_judge_measures_a_known_polynomial(gen3: RobotProfile) -> None:
    """q = c·t³ on every joint over [0, 1]: jerk 6c, velocity max 3c, J = K·6c."""
    c = 0.2

    def evaluate(t: np.ndarray, order: int) -> np.ndarray:
        column = [t**3, 3 * t**2, 6 * t, 6 * np.ones_like(t)][order] * c
        return np.repeat(column[:, None], 6, axis=1)

    verdict = judge(Trajectory(1.0, evaluate), np.array([[0.0] * 6, [c] * 6]), gen3.limits, 0.5)
    assert np.isclose(verdict.duration, 1.0)
    assert np.isclose(verdict.jerk, 6 * 6 * c)
    assert np.isclose(verdict.objective, 0.5 * 6 * 6 * c + 0.5)
    assert np.isclose(verdict.max_limit_ratio["velocity"], 3 * c / gen3.limits.velocity.min())
    assert np.isclose(verdict.max_limit_ratio["jerk"], 6 * c / 50.0)
    assert verdict.feasible and verdict.waypoint_deviation < 1e-9


def test_judge_differentiates_when_jerk_is_not_given(gen3: RobotProfile) -> None:
    def evaluate(t: np.ndarray, order: int) -> np.ndarray:
        column = [t**3, 3 * t**2, 6 * t][order]
        return np.repeat(column[:, None], 6, axis=1)

    verdict = judge(Trajectory(1.0, evaluate, max_order=2), np.zeros((2, 6)), gen3.limits, 0.0)
    assert np.isclose(verdict.max_limit_ratio["jerk"], 6 / 50.0, rtol=1e-6)


@pytest.fixture(scope="module")
def problem(gen3: RobotProfile) -> PlanProblem:
    return PlanProblem.create(gen3, random_walk(gen3, 7, np.random.default_rng(2)), 0.3)


def test_ruckig_stops_at_every_waypoint_within_all_limits(problem: PlanProblem) -> None:
    trajectory = peers.ruckig_plan(problem)
    verdict = judge(trajectory, problem.waypoints, problem.limits, problem.jerk_weight)
    assert verdict.feasible
    assert verdict.waypoint_deviation < 1e-6
    assert np.allclose(trajectory.evaluate(np.array([trajectory.duration]), 0), problem.waypoints[-1])


# TOPP-RA keeps the limits at its grid points only; between them its constant-acceleration parametrisation
# overshoots by a few % (measured on 8 seeded 7-waypoint random walks: acceleration up to 3.6 %, velocity 0.8 %).
@pytest.mark.parametrize(("planner", "tolerance"), [(peers.totg, 1e-2), (peers.toppra_plan, 5e-2)])
def test_time_optimal_peers_hold_velocity_and_acceleration(problem: PlanProblem, planner, tolerance: float) -> None:  # type: ignore[no-untyped-def]
    verdict = judge(planner(problem), problem.waypoints, problem.limits, problem.jerk_weight)
    assert verdict.max_limit_ratio["velocity"] <= 1 + tolerance
    assert verdict.max_limit_ratio["acceleration"] <= 1 + tolerance


def test_iptp_passes_every_waypoint(problem: PlanProblem) -> None:
    trajectory = peers.iptp(problem)
    verdict = judge(trajectory, problem.waypoints, problem.limits, problem.jerk_weight)
    assert verdict.waypoint_deviation < 5e-3  # sampled at 1 kHz
    assert np.allclose(trajectory.evaluate(np.array([0.0, trajectory.duration]), 1), 0.0)


def test_totg_blends_stay_within_their_deviation(problem: PlanProblem) -> None:
    verdict = judge(peers.totg(problem, max_deviation=0.05), problem.waypoints, problem.limits, 0.3)
    assert verdict.waypoint_deviation <= 0.05 + 1e-3


def test_nsga2_returns_a_feasible_point(problem: PlanProblem) -> None:
    trajectory = peers.nsga2_plan(problem, population=12, generations=5)
    assert judge(trajectory, problem.waypoints, problem.limits, problem.jerk_weight).feasible
