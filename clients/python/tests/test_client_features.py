"""The client side of the contract's newer features (start / end states, poses and seed, samples as a
JointTrajectory, the Pareto front, the robot list), through every client (REST and gRPC, sync and async) against a
real `trajplan serve`."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan_client import (
    InvalidArgument,
    JointState,
    JointTrajectory,
    PlanFrontRequest,
    PlanRequest,
    Pose,
    Robot,
)

WAYPOINTS = np.array([[0, 0, 0, 0, 0, 0], [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]])
START = JointState(velocity=[0.1, -0.1, 0.05, 0.0, 0.1, -0.05], acceleration=[0.2, 0.0, -0.2, 0.1, 0.0, 0.1])
END = JointState(velocity=[-0.05, 0.1, 0.0, 0.1, -0.1, 0.05], acceleration=[0.0] * 6)


def test_start_and_end_states_are_the_splines_ends(client) -> None:
    plan = client("plan", PlanRequest(waypoints=WAYPOINTS, start_state=START, end_state=END))
    spline = plan.to_bspline()
    np.testing.assert_allclose(spline(plan.waypoint_times), WAYPOINTS, atol=1e-6)
    for state, t in ((START, 0.0), (END, plan.duration)):
        np.testing.assert_allclose(spline.derivative(1)(t), state.velocity, atol=1e-6)
        np.testing.assert_allclose(spline.derivative(2)(t), state.acceleration, atol=1e-6)


def test_a_start_state_over_the_limits_names_its_field(client) -> None:
    with pytest.raises(InvalidArgument) as raised:
        client("plan", PlanRequest(waypoints=WAYPOINTS, start_state=JointState(velocity=[100.0] * 6)))
    assert raised.value.field.startswith("start_state")


def test_poses_plan_through_the_joint_waypoints_inverse_kinematics_found(client) -> None:
    import pinocchio  # the server's dependency, installed wherever the tests run: fail, not skip
    from trajplan.core.robot import load_profile

    robot = load_profile("kinova_gen3_6dof")
    # The tool's poses along a smooth joint path, in steps of at most 0.25 rad: the server refuses consecutive poses
    # whose solutions lie more than π/2 apart in a joint (a change of configuration), as WAYPOINTS' own would.
    steps = [np.linspace(a, b, 4, endpoint=False) for a, b in zip(WAYPOINTS[:-1], WAYPOINTS[1:], strict=True)]
    path = np.concatenate([*steps, WAYPOINTS[-1:]])
    frames = [robot.forward_kinematics(row) for row in path]
    poses = [Pose(position=f.translation, orientation=pinocchio.Quaternion(f.rotation).coeffs()) for f in frames]
    plan = client("plan", PlanRequest(poses=poses, seed=path[0]))
    assert plan.waypoints is not None and plan.waypoints.shape == path.shape
    np.testing.assert_allclose(plan.to_bspline()(plan.waypoint_times), plan.waypoints, atol=1e-6)
    for joints, frame in zip(plan.waypoints, frames, strict=True):  # the tool on every pose (server: 1e-4 m, 1e-3 rad)
        reached = robot.forward_kinematics(joints)
        np.testing.assert_allclose(reached.translation, frame.translation, atol=1e-4)
        np.testing.assert_allclose(reached.rotation, frame.rotation, atol=1e-3)


def test_joint_trajectory_samples_lie_on_the_spline(client) -> None:
    request = PlanRequest(waypoints=WAYPOINTS, sample_rate_hz=100, sample_format="joint_trajectory")
    plan = client("plan", request)
    trajectory = plan.samples
    assert isinstance(trajectory, JointTrajectory) and len(trajectory.joint_names) == 6
    times = np.array([p.time_from_start for p in trajectory.points])
    assert times[0] == 0 and np.all(np.diff(times) > 0) and times[-1] <= plan.duration + 1e-9
    spline = plan.to_bspline()
    np.testing.assert_allclose([p.positions for p in trajectory.points], spline(times), atol=1e-6)
    np.testing.assert_allclose([p.velocities for p in trajectory.points], spline.derivative(1)(times), atol=1e-6)


def test_the_front_has_one_plan_per_weight_in_order(roomy_client) -> None:
    weights = [0.2, 0.5, 0.8]
    # Each weight's plan is admitted against the server's queue size: the roomy server's (conftest) fits them.
    result = roomy_client("plan_front", PlanFrontRequest(waypoints=WAYPOINTS, jerk_weights=weights))
    assert [p.jerk_weight for p in result.front] == weights and len(result.plans) == len(weights)
    for point, plan in zip(result.front, result.plans, strict=True):
        assert point.duration == pytest.approx(plan.duration) and point.jerk == pytest.approx(plan.jerk)
        np.testing.assert_allclose(plan.to_bspline()(plan.waypoint_times), WAYPOINTS, atol=1e-6)


def test_a_front_of_one_weight_names_jerk_weights(client) -> None:
    with pytest.raises(InvalidArgument) as raised:
        client("plan_front", PlanFrontRequest(waypoints=WAYPOINTS, jerk_weights=[0.5]))
    assert raised.value.field.startswith("jerk_weights")


def test_robots_lists_the_gen3_with_its_limits(client) -> None:
    robots = {robot.name: robot for robot in client("robots")}
    gen3 = robots["kinova_gen3_6dof"]
    assert isinstance(gen3, Robot) and gen3.dof == 6 and len(gen3.joint_names) == 6
    limits = gen3.limits
    for values in (limits.position_lower, limits.position_upper, limits.velocity, limits.acceleration, limits.jerk):
        assert values.shape == (6,)
    assert np.all(limits.position_lower < limits.position_upper)
    assert np.all(limits.velocity > 0) and np.all(limits.acceleration > 0) and np.all(limits.jerk > 0)
    assert gen3.model_version is None or isinstance(gen3.model_version, str)
