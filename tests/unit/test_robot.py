"""The robot profiles: limits from the URDF through pinocchio, continuous joints, kinematics, the listing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from trajplan.core.robot import ROBOTS_DIR, RobotProfile, available_robots, load_profile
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
        load_profile("ur10e")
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


def test_every_profile_folder_is_listed_and_cites_its_limits() -> None:
    folders = sorted(spec.parent.name for spec in ROBOTS_DIR.glob("*/profile.json"))
    assert available_robots() == folders
    assert {"franka_fr3", "kinova_gen3_6dof", "kinova_gen3_7dof", "ur5e"} <= set(folders)
    for name in folders:
        spec = json.loads((ROBOTS_DIR / name / "profile.json").read_text())
        assert spec["name"] == name
        assert set(spec["sources"]) == {"kinematics", "position", "velocity", "acceleration", "jerk"}, name
        assert all(len(text) > 20 for text in spec["sources"].values()), name
        urdf = (ROBOTS_DIR / name / spec["urdf"]).read_text()
        assert "<mesh" not in urdf and "<inertial" not in urdf  # kinematics only


@pytest.mark.parametrize(
    ("name", "dof", "bounded"),
    [
        ("ur5e", 6, [True] * 6),
        ("franka_fr3", 7, [True] * 7),
        ("kinova_gen3_7dof", 7, [False, True, False, True, False, True, False]),
    ],
)
def test_the_new_profiles_have_the_published_joints(name: str, dof: int, bounded: list[bool]) -> None:
    profile = load_profile(name)
    assert profile.dof == profile.model.nv == dof
    assert profile.limits.bounded.tolist() == bounded
    assert profile.model.nq == dof + bounded.count(False)  # continuous joints as (cos, sin)
    assert np.all(profile.limits.velocity > 0) and np.all(profile.limits.jerk > profile.limits.acceleration)


def test_franka_fr3_limits_are_the_makers_table() -> None:
    limits = load_profile("franka_fr3").limits
    assert np.allclose(limits.position_lower, [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
    assert np.allclose(limits.position_upper, [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
    assert np.allclose(limits.velocity, [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
    assert np.allclose(limits.acceleration, 10.0) and np.allclose(limits.jerk, 5000.0)


@pytest.mark.parametrize(
    ("name", "angles", "position"),
    [
        # UR5e at zero: x = a2 + a3, y = -(d4 + d6), z = d1 - d5 (the DH table)
        ("ur5e", np.zeros(6), [-0.425 - 0.3922, -(0.1333 + 0.0996), 0.1625 - 0.0997]),
        # FR3 at zero (outside its joint 4 and 6 ranges, but a check of the DH chain): flange above the base
        ("franka_fr3", np.zeros(7), [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107]),
        # FR3 at libfranka's home pose [0, -π/4, 0, -3π/4, 0, π/2, π/4]: the flange 0.307 m ahead, 0.590 m up
        ("franka_fr3", np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]), [0.3069, 0.0, 0.5903]),
        # Gen3 7-DOF straight up: the User Guide's d1 + d3 + d5 + d7
        ("kinova_gen3_7dof", np.zeros(7), [0.0, -0.0249, 0.2848 + 0.4208 + 0.3143 + 0.1674]),
    ],
)
def test_forward_kinematics_match_the_published_geometry(name: str, angles: np.ndarray, position: list[float]) -> None:
    profile = load_profile(name)
    data = profile.model.createData()
    import pinocchio as pin

    pin.framesForwardKinematics(profile.model, data, profile.configuration(angles))
    frame = data.oMf[profile.model.getFrameId(profile.end_effector_frame)]
    assert np.allclose(frame.translation, position, atol=1e-3)


@pytest.mark.parametrize("name", available_robots())
def test_describe_lists_a_continuous_joint_bound_as_none(name: str) -> None:
    profile = load_profile(name)
    entry = profile.describe()
    assert entry["name"] == name and entry["dof"] == profile.dof and len(entry["joint_names"]) == profile.dof
    for key in ("position_lower", "position_upper"):
        values = entry["limits"][key]
        assert [v is not None for v in values] == profile.limits.bounded.tolist()
    assert json.loads(json.dumps(entry, allow_nan=False)) == entry  # no inf or nan reaches the JSON
