"""Seeded random sweep over path lengths and jerk weights, judged by the independent evaluator: the Gen3 6-DOF in
depth, every other shipped profile on a few seeded cases, and random requests on every profile."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from trajplan.core.paths import random_walk
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT, RobotProfile, available_robots, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_time_law
from trajplan.errors import InfeasibleProblem

from tests.evaluator import check_response

# A few cases per other profile: both ends of λ, a short and a long path.
PROFILE_CASES = [(2, 0.0), (5, 0.95), (12, 0.3), (24, 0.6)]
CASES = [(2, 0.0), (2, 0.7), (3, 0.3), (4, 0.05), (5, 0.95), (6, 0.0), (6, 0.5), (8, 0.9), (12, 0.2),
         (12, 0.6), (17, 0.4), (24, 0.0), (24, 0.8), (33, 0.5), (48, 0.3), (60, 0.1)]


@pytest.fixture(scope="module")
def cache() -> SqpSolver:
    return SqpSolver()


@pytest.mark.parametrize(("n_waypoints", "jerk_weight"), CASES)
def test_sweep_invariants(gen3: RobotProfile, cache: SqpSolver, n_waypoints: int, jerk_weight: float) -> None:
    rng = np.random.default_rng(1000 + n_waypoints * 7 + int(jerk_weight * 100))
    waypoints = random_walk(gen3, n_waypoints, rng)
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    result = plan(problem, cache).to_dict()
    assert result["status"] in ("optimal", "feasible")
    assert result["iterations"] > 0 or n_waypoints == 2
    check_response(result, waypoints, gen3, jerk_weight)


@pytest.mark.parametrize("robot", [name for name in available_robots() if name != DEFAULT_ROBOT])
@pytest.mark.parametrize(("n_waypoints", "jerk_weight"), PROFILE_CASES)
def test_every_profile_plans_from_the_heuristic_and_refines(
    cache: SqpSolver, robot: str, n_waypoints: int, jerk_weight: float
) -> None:
    """The heuristic start and the SQP from it on every other profile, passing the evaluator; continuous joints
    wander over several turns (±10 rad) in the random walk. The start alone (refine=False) may leave a position
    range near a limit (then the SQP's retry with more knots plans it): fast mode then answers on more knots, or
    where those leave it too, with the `infeasible` error."""
    profile = load_profile(robot)
    rng = np.random.default_rng(2000 + n_waypoints * 7 + int(jerk_weight * 100))
    waypoints = random_walk(profile, n_waypoints, rng, continuous_rad=10.0)
    problem = PlanProblem.create(profile, waypoints, jerk_weight)
    refined = plan(problem, cache).to_dict()
    assert refined["status"] in ("optimal", "feasible") and refined["warm_start"] == "heuristic"
    assert refined["iterations"] > 0 or n_waypoints == 2
    check_response(refined, waypoints, profile, jerk_weight)
    try:
        start = plan(problem, cache, refine=False)
    except InfeasibleProblem as error:
        assert "position limit" in error.message and n_waypoints > 2  # a rest-to-rest move never overshoots
        return
    assert start.iterations == 0 and start.warm_start == "heuristic"
    check_response(start.to_dict(), waypoints, profile, jerk_weight)
    assert refined["objective"] <= start.objective * (1 + 1e-5)  # the SQP converges to 1e-6 of the objective


def test_refinement_never_worse_than_its_start(gen3: RobotProfile, cache: SqpSolver) -> None:
    """Paths kept 0.3 rad inside the limits: next to a limit the start alone (refine=False) may leave a position
    range (measured: 3 of 20 random walks with the default 0.05 rad margin, 0 of 20 with 0.2 rad; fast mode then
    answers on more knots where it can)."""
    rng = np.random.default_rng(7)
    for n_waypoints in (6, 12):
        waypoints = random_walk(gen3, n_waypoints, rng, margin_rad=0.3)
        problem = PlanProblem.create(gen3, waypoints, 0.4)
        start = plan(problem, cache, refine=False)
        refined = plan(problem, cache)
        assert start.iterations == 0 and start.status == "feasible"
        check_response(start.to_dict(), waypoints, gen3, 0.4)
        assert refined.objective <= start.objective + 1e-9


def test_poor_start_still_converges(gen3: RobotProfile, cache: SqpSolver) -> None:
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
def test_three_waypoints_match_a_grid_search(gen3: RobotProfile, cache: SqpSolver, jerk_weight: float) -> None:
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

    capped = SqpSolver(SolverSettings(max_iterations=2))
    waypoints = random_walk(gen3, 12, np.random.default_rng(21))
    result = plan(PlanProblem.create(gen3, waypoints, 0.3), capped)
    assert result.status == "feasible"
    assert result.iterations <= 2
    check_response(result.to_dict(), waypoints, gen3, 0.3)


@pytest.mark.parametrize("knots_per_interval", [2, 4])
def test_more_knots_per_interval_never_worse(gen3: RobotProfile, cache: SqpSolver, knots_per_interval: int) -> None:
    """Refined knots start from the same curve (written on more spans), so the optimum can only improve; the
    trajectory still passes every waypoint at its waypoint time and keeps every limit."""
    waypoints = random_walk(gen3, 7, np.random.default_rng(5))
    problem = PlanProblem.create(gen3, waypoints, 0.2)
    coarse = plan(problem, cache)
    fine = plan(problem, cache, knots_per_interval=knots_per_interval)
    assert fine.objective <= coarse.objective * (1 + 1e-5)  # both converge to 1e-6 of the objective
    assert len(fine.knots) == knots_per_interval * (len(waypoints) - 1) + 11
    assert len(fine.waypoint_times) == len(waypoints)
    check_response(fine.to_dict(), waypoints, gen3, 0.2)


def test_two_waypoints_approach_the_jerk_limited_time_optimum(gen3: RobotProfile, cache: SqpSolver) -> None:
    """At jerk_weight 0 a rest-to-rest move with 8 spans is within 10 % of ruckig's time-optimal duration (one
    span, the shape of a single quintic, is 35-42 % slower)."""
    ruckig = pytest.importorskip("ruckig")
    waypoints = np.zeros((2, 6))
    waypoints[1, 0] = 1.5
    problem = PlanProblem.create(gen3, waypoints, 0.0)
    fine = plan(problem, cache, knots_per_interval=8)
    check_response(fine.to_dict(), waypoints, gen3, 0.0)
    otg = ruckig.Ruckig(1)
    state = ruckig.InputParameter(1)
    state.current_position, state.target_position = [0.0], [1.5]
    state.max_velocity = [gen3.limits.velocity[0]]
    state.max_acceleration = [gen3.limits.acceleration[0]]
    state.max_jerk = [gen3.limits.jerk[0]]
    trajectory = ruckig.Trajectory(1)
    otg.calculate(state, trajectory)
    assert fine.duration <= 1.10 * trajectory.duration


def test_long_path_plans(gen3: RobotProfile, cache: SqpSolver) -> None:
    waypoints = random_walk(gen3, 150, np.random.default_rng(3), step_rad=0.15)
    problem = PlanProblem.create(gen3, waypoints, 0.5)
    result = plan(problem, cache)
    assert result.status in ("optimal", "feasible")
    check_response(result.to_dict(), waypoints, gen3, 0.5)


@pytest.mark.parametrize("bad", [np.full(5, np.nan), np.array([1.0, -1.0, 1.0, 1.0, 1.0]), np.ones(3)])
def test_unusable_warm_start_falls_back_to_the_heuristic(
    gen3: RobotProfile, cache: SqpSolver, bad: np.ndarray
) -> None:
    waypoints = random_walk(gen3, 6, np.random.default_rng(8))
    result = plan(PlanProblem.create(gen3, waypoints, 0.5), cache, initial_intervals=bad, warm_start="model",
                  model_version="v")
    assert result.warm_start == "heuristic" and result.model_version is None
    check_response(result.to_dict(), waypoints, gen3, 0.5)


def test_start_outside_a_position_range_is_safe(gen3: RobotProfile, cache: SqpSolver) -> None:
    """Near a limit, badly proportioned intervals overshoot it: refine=False answers a blend of their shape with
    the heuristic's that keeps the range (no worse than the heuristic's start), and the SQP refines from them
    back inside the range."""
    upper = gen3.limits.position_upper
    waypoints = np.zeros((4, 6))
    waypoints[1, 1] = 0.98 * upper[1]
    waypoints[2, 1] = 0.97 * upper[1]
    waypoints[3, 1] = -0.5
    from trajplan.core.evaluate import scaled

    skewed = np.array([0.05, 3.0, 0.05])
    assert scaled(PlanProblem.create(gen3, waypoints, 0.3), skewed).hull_ratio["position"] > 1.0
    heuristic = heuristic_time_law(PlanProblem.create(gen3, waypoints, 0.3))
    for refine in (False, True):
        result = plan(PlanProblem.create(gen3, waypoints, 0.3), cache, initial_intervals=skewed,
                      warm_start="model", model_version="v", refine=refine)
        assert result.warm_start == "model"
        assert result.objective <= heuristic.objective
        check_response(result.to_dict(), waypoints, gen3, 0.3)


@settings(max_examples=40, deadline=None)
@given(
    robot=st.sampled_from(available_robots()),
    n_waypoints=st.integers(2, 9),
    jerk_weight=st.floats(0.0, 0.99),
    seed=st.integers(0, 2**31),
    spread=st.sampled_from([0.0, 0.01, 0.3, 1.0, 3.0]),
)
# two intervals, one of which leaves a position range: the retry's neighbours of an interval stay inside the path
@example(robot="franka_fr3", n_waypoints=3, jerk_weight=0.0, seed=0, spread=0.3)
def test_any_request_inside_the_limits_plans_or_says_infeasible(
    robot: str, n_waypoints: int, jerk_weight: float, seed: int, spread: float
) -> None:
    """Waypoints anywhere inside the limits of any profile (repeats, tiny and huge steps, near the limits): a
    trajectory that passes the independent evaluator, or the `infeasible` error; nothing else."""
    profile = load_profile(robot)
    rng = np.random.default_rng(seed)
    lower = np.where(profile.limits.bounded, profile.limits.position_lower, -20.0)
    upper = np.where(profile.limits.bounded, profile.limits.position_upper, 20.0)
    centre = rng.uniform(lower, upper)
    waypoints = np.clip(centre + spread * rng.normal(size=(n_waypoints, profile.dof)), lower, upper)
    problem = PlanProblem.create(profile, waypoints, jerk_weight)
    try:
        result = plan(problem, _SHARED_CACHE)
    except InfeasibleProblem:
        return
    check_response(result.to_dict(), waypoints, profile, jerk_weight)


_SHARED_CACHE = SqpSolver()
