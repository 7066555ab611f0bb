"""Start and end states other than rest (issue 14, item 1): the spline's end derivatives are the requested states,
the limits hold, a replanning chain (plan, cut at t, replan from the state at t) is continuous in position,
velocity and acceleration, and states from which the limits cannot be kept are refused naming the field."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
import ruckig
from scipy.interpolate import BSpline
from trajplan.core.end_states import stopping_excursion
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InfeasibleProblem, InvalidRequest
from trajplan.learn.dataset import tool_path

from tests.evaluator import END_STATE_TOL, check_response
from tests.integration.test_cli_cases import run_cli

SOLVER = SqpSolver()


@pytest.fixture(scope="module")
def gen3() -> RobotProfile:
    return load_profile("kinova_gen3_6dof")


def _walk(rng: np.random.Generator, profile: RobotProfile, count: int) -> np.ndarray:
    """A random joint path kept well inside the position limits."""
    steps = rng.uniform(-0.4, 0.4, (count, profile.dof))
    steps[0] = rng.uniform(-0.5, 0.5, profile.dof)
    return np.clip(np.cumsum(steps, axis=0), -1.2, 1.2)


def _state(rng: np.random.Generator, profile: RobotProfile, share: float) -> dict[str, list[float]]:
    limits = profile.limits
    return {
        "velocity": (rng.uniform(-share, share, profile.dof) * limits.velocity).tolist(),
        "acceleration": (rng.uniform(-share, share, profile.dof) * limits.acceleration).tolist(),
    }


def _planned(
    profile: RobotProfile, waypoints: np.ndarray, jerk_weight: float, knots: int | None = None, **states: Any
) -> dict[str, Any]:
    problem = PlanProblem.create(profile, waypoints, jerk_weight, **states)
    response = plan(problem, SOLVER, knots_per_interval=knots).to_dict()
    check_response(response, waypoints, profile, jerk_weight, **states)
    return response


@pytest.mark.parametrize("seed", range(12))
def test_moving_ends_are_met_and_limits_hold(gen3: RobotProfile, seed: int) -> None:
    rng = np.random.default_rng(seed)
    waypoints = _walk(rng, gen3, int(rng.integers(2, 14)))
    states = {"start_state": _state(rng, gen3, 0.4), "end_state": _state(rng, gen3, 0.4)}
    if seed % 3 == 0:
        states.pop("end_state")  # a start in motion that comes to rest
    try:
        _planned(gen3, waypoints, float(rng.uniform(0.0, 0.9)), knots=1 + seed % 2, **states)
    except InfeasibleProblem:
        pytest.fail(f"seed {seed}: no plan from a moderate state")


def test_a_state_of_zeros_plans_like_rest(gen3: RobotProfile) -> None:
    waypoints = _walk(np.random.default_rng(3), gen3, 6)
    rest = plan(PlanProblem.create(gen3, waypoints, 0.4), SOLVER)
    zeros = {"velocity": [0.0] * 6, "acceleration": [0.0] * 6}
    given = plan(PlanProblem.create(gen3, waypoints, 0.4, start_state=zeros, end_state=zeros), SOLVER)
    assert given.objective == pytest.approx(rest.objective, rel=1e-9)


def _state_at(response: dict[str, Any], t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    spline = BSpline(np.asarray(response["knots"]), np.asarray(response["coefficients"]), 5)
    return spline(t), spline(t, 1), spline(t, 2)


def test_replanning_chain_is_continuous(gen3: RobotProfile) -> None:
    """Plan; cut at 40 % of the duration; replan the waypoints not yet passed from the state there; again."""
    waypoints = _walk(np.random.default_rng(11), gen3, 10)
    current = _planned(gen3, waypoints, 0.5)
    remaining = waypoints
    for _ in range(2):
        times = np.asarray(current["waypoint_times"])
        cut = 0.4 * times[-1]
        position, velocity, acceleration = _state_at(current, cut)
        remaining = remaining[times > cut + 1e-3]
        path = np.vstack([position, remaining])
        state = {"velocity": velocity.tolist(), "acceleration": acceleration.tolist()}
        following = _planned(gen3, path, 0.5, start_state=state)
        start = _state_at(following, 0.0)
        derivatives = BSpline(np.asarray(following["knots"]), np.asarray(following["coefficients"]), 5)
        assert np.max(np.abs(start[0] - position)) <= 1e-9
        assert np.max(np.abs(derivatives.derivative(1)(0.0) - velocity)) <= END_STATE_TOL
        assert np.max(np.abs(derivatives.derivative(2)(0.0) - acceleration)) <= END_STATE_TOL
        current, remaining = following, path


@pytest.mark.parametrize(
    ("start_state", "end_state", "field", "words"),
    [
        ({"velocity": [1.5, 0, 0, 0, 0, 0]}, None, "start_state.velocity[0]", "velocity limit"),
        (None, {"acceleration": [0, 0, 0, 0, 0, -9.0]}, "end_state.acceleration[5]", "acceleration limit"),
        # 1.2 rad/s and 8 rad/s² the same way: 1.2 + 64/100 rad/s before the jerk limit can stop accelerating
        ({"velocity": [1.2, 0, 0, 0, 0, 0], "acceleration": [8.0, 0, 0, 0, 0, 0]}, None,
         "start_state.acceleration[0]", "reaches 1.84"),
        # joint 2 at 2.1 rad moving up at 1.2 rad/s: the shortest stop needs more than the 0.14 rad left
        ({"velocity": [0, 1.2, 0, 0, 0, 0]}, None, "start_state.velocity[1]", "cannot stop inside"),
        # arriving at 2.1 rad at 1.2 rad/s downwards means it came from above the limit
        (None, {"velocity": [0, -1.2, 0, 0, 0, 0]}, "end_state.velocity[1]", "cannot stop inside"),
        ({"velocity": [0.1] * 5}, None, "start_state.velocity", "6 numbers"),
        ({"jerk": [0.0] * 6}, None, "start_state.jerk", "unknown part"),
    ],
)
def test_states_the_limits_cannot_keep_are_refused(
    gen3: RobotProfile, start_state: Any, end_state: Any, field: str, words: str
) -> None:
    waypoints = np.array([[0, 2.1, 0, 0, 0, 0], [0.3, 0.5, 0.2, 0, 0, 0], [0.5, 2.1, 0, 0, 0, 0]], dtype=float)
    with pytest.raises(InvalidRequest) as caught:
        PlanProblem.create(gen3, waypoints, 0.5, start_state=start_state, end_state=end_state)
    assert caught.value.field == field and words in caught.value.message, caught.value.message


def _ruckig_stop(velocity: float, acceleration: float, a_max: float, j_max: float) -> float:
    """Ruckig's time-optimal stop (velocity interface, to v = a = 0): the distance travelled."""
    otg = ruckig.Ruckig(1)
    state = ruckig.InputParameter(1)
    state.control_interface = ruckig.ControlInterface.Velocity
    state.current_position, state.current_velocity, state.current_acceleration = [0.0], [velocity], [acceleration]
    state.target_velocity, state.target_acceleration = [0.0], [0.0]
    state.max_velocity, state.max_acceleration, state.max_jerk = [10.0], [a_max], [j_max]
    trajectory = ruckig.Trajectory(1)
    assert otg.calculate(state, trajectory) in (ruckig.Result.Working, ruckig.Result.Finished)
    position, _, _ = trajectory.at_time(trajectory.duration)
    return float(position[0])


@pytest.mark.parametrize("seed", range(40))
def test_stopping_excursion_matches_ruckig(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a_max, j_max = float(rng.uniform(1, 10)), float(rng.uniform(5, 100))
    acceleration = float(rng.uniform(-a_max, a_max))
    # without turning back: a deceleration that brings the velocity to zero only once it is released
    least = acceleration**2 / (2 * j_max) if acceleration < 0 else 0.0
    velocity = least + float(rng.uniform(0, 3))
    sign = 1.0 if seed % 2 else -1.0
    expected = _ruckig_stop(sign * velocity, sign * acceleration, a_max, j_max)
    assert stopping_excursion(sign * velocity, sign * acceleration, a_max, j_max) == pytest.approx(
        expected, rel=1e-6, abs=1e-9
    )


def test_cli_plans_from_a_moving_start(gen3: RobotProfile) -> None:
    waypoints = _walk(np.random.default_rng(5), gen3, 5)
    state = {"velocity": [0.2, -0.1, 0.0, 0.3, 0.0, -0.2], "acceleration": [1.0, 0, 0, 0, -1.0, 0]}
    request = {"waypoints": waypoints.tolist(), "jerk_weight": 0.3, "start_state": state, "end_state": state}
    done = run_cli(request)
    assert done.returncode == 0, done.stderr
    check_response(json.loads(done.stdout), waypoints, gen3, 0.3, start_state=state, end_state=state)
    refused = run_cli(request | {"start_state": {"velocity": [9.0] * 6}})
    assert refused.returncode != 0 and "start_state.velocity[0]" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("moving", [False, True])
def test_a_sampled_plan_lasts_whole_sample_periods(gen3: RobotProfile, moving: bool) -> None:
    """With sample_rate_hz the duration is stretched to a whole number of periods, the end states kept."""
    rate = 250.0
    waypoints = _walk(np.random.default_rng(21), gen3, 5)
    states = {"start_state": _state(np.random.default_rng(22), gen3, 0.3)} if moving else {}
    problem = PlanProblem.create(gen3, waypoints, 0.5, **states)
    unsampled = plan(problem, SOLVER)
    sampled = plan(problem, SOLVER, sample_rate_hz=rate).to_dict()
    periods = sampled["duration"] * rate
    assert abs(periods - round(periods)) <= 1e-9
    assert abs(sampled["duration"] - unsampled.duration) <= 1 / rate  # the next whole period, or with moving
    assert moving or sampled["duration"] >= unsampled.duration        # ends the one below where that keeps limits
    check_response(sampled, waypoints, gen3, 0.5, **states)
    np.testing.assert_allclose(np.diff(sampled["samples"]["t"]), 1 / rate, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_moving_ends_on_tool_paths_plan_or_are_infeasible(gen3: RobotProfile, seed: int) -> None:
    """Tool paths (to the edge of the position ranges) with states within 30 % of the limits: every outcome is a
    plan that passes the evaluator or a clear infeasible error, never an internal one (the final check caught
    plans outside a limit here before the start took the v/a/j excess into account)."""
    rng = np.random.default_rng(300 + seed)
    path, _ = tool_path(gen3, rng, 12)
    for _ in range(50):  # states the path's ends can take (others are refused up front, as they should be)
        states = {"start_state": _state(rng, gen3, 0.3), "end_state": _state(rng, gen3, 0.3)}
        try:
            problem = PlanProblem.create(gen3, path, 0.5, **states)
            break
        except InvalidRequest:
            continue
    try:
        response = plan(problem, SOLVER).to_dict()
    except InfeasibleProblem:
        return
    check_response(response, path, gen3, 0.5, **states)
