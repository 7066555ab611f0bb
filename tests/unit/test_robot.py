"""The Gen3 profile: limits from the URDF through pinocchio, continuous joints, kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core.robot import RobotProfile, available_robots, load_profile
from trajplan.errors import UnknownRobot


def test_limits_come_from_the_model(gen3: RobotProfile) -> None:
    limits = gen3.limits
    assert gen3.dof == 6 and gen3.model.nv == 6 and gen3.model.nq == 9  # 3 continuous joints as (cos, sin)
    assert np.allclose(limits.velocity, [1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218])
    assert list(limits.bounded) == [False, True, True, False, True, False]
    assert np.allclose(limits.position_upper[[1, 2, 4]], [2.24, 2.57, 2.09])
    assert np.allclose(limits.position_lower[[1, 2, 4]], [-2.24, -2.57, -2.09])
    assert np.allclose(limits.acceleration, 8.6) and np.allclose(limits.jerk, 50.0)


def test_unknown_robot_names_the_known_ones() -> None:
    assert "kinova_gen3_6dof" in available_robots()
    with pytest.raises(UnknownRobot) as info:
        load_profile("ur5e")
    assert info.value.field == "robot" and "kinova_gen3_6dof" in info.value.reason


def test_forward_kinematics_zero_pose_points_up(gen3: RobotProfile) -> None:
    pose = gen3.forward_kinematics(np.zeros(6))
    # straight up: the sum of the link offsets along z
    assert np.isclose(pose.translation[2], 0.15643 + 0.12838 + 0.41 + 0.20843 + 0.10593 + 0.10593 + 0.061525, atol=1e-3)
    assert np.linalg.norm(pose.translation[:2]) < 0.01


def test_continuous_joints_wrap(gen3: RobotProfile) -> None:
    angles = np.array([0.3, 0.5, 1.0, 0.2, 0.7, 0.1])
    turned = angles + np.array([2 * np.pi, 0, 0, -4 * np.pi, 0, 6 * np.pi])
    assert np.allclose(gen3.forward_kinematics(angles).translation, gen3.forward_kinematics(turned).translation)


def test_inverse_kinematics_round_trip_within_limits(gen3: RobotProfile) -> None:
    rng = np.random.default_rng(5)
    for _ in range(10):
        target_angles = rng.uniform(-1.5, 1.5, 6)
        target = gen3.forward_kinematics(target_angles).translation
        solution = gen3.inverse_kinematics(target, seed=target_angles + rng.normal(0, 0.3, 6))
        assert solution is not None
        assert np.linalg.norm(gen3.forward_kinematics(solution).translation - target) < 1e-4
        bounded = gen3.limits.bounded
        assert np.all(np.abs(solution[bounded]) <= gen3.limits.position_upper[bounded])


def test_unreachable_target_gives_none(gen3: RobotProfile) -> None:
    assert gen3.inverse_kinematics(np.array([3.0, 0.0, 0.5]), seed=np.zeros(6)) is None
