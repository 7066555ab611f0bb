"""Tool poses → joint waypoints (`trajplan.core.poses`): round trips through forward kinematics, continuity along
smooth paths, continuous joints unwrapped, the branch check, and bad input naming its field.

Poses are written with scipy's quaternions ([x, y, z, w], scalar last) and judged with scipy's rotations, not with
the solver's own error measure."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from trajplan.api.schemas import parse_request
from trajplan.core.poses import (
    MAX_BRANCH_STEP_RAD,
    ORIENTATION_TOLERANCE_RAD,
    POSITION_TOLERANCE_M,
    PoseTargets,
    joint_waypoints,
    unwrapped,
)
from trajplan.core.robot import RobotProfile
from trajplan.errors import DeadlineExceeded, InvalidRequest


def pose_of(profile: RobotProfile, angles: np.ndarray) -> dict[str, list[float]]:
    """The tool pose at joint angles (K,) [rad], as a request writes it."""
    placement = profile.forward_kinematics(np.asarray(angles, dtype=float))
    return {
        "position": placement.translation.tolist(),
        "orientation": Rotation.from_matrix(placement.rotation).as_quat().tolist(),
    }


def assert_reaches(profile: RobotProfile, angles: np.ndarray, pose: dict[str, list[float]]) -> None:
    """The tool at `angles` is within the contract's tolerances of `pose` (scipy's rotation distance)."""
    placement = profile.forward_kinematics(angles)
    assert np.linalg.norm(placement.translation - np.asarray(pose["position"])) <= POSITION_TOLERANCE_M
    wanted = Rotation.from_quat(pose["orientation"])
    assert (Rotation.from_matrix(placement.rotation).inv() * wanted).magnitude() <= ORIENTATION_TOLERANCE_RAD


def solve(profile: RobotProfile, poses: list[dict[str, Any]], seed: Any = None) -> np.ndarray:
    return joint_waypoints(profile, PoseTargets.create(profile, poses, seed, max_poses=1000))


def away_from_singularities(rng: np.random.Generator, count: int) -> np.ndarray:
    """(count, 6) Gen3 configurations with the elbow (joint 3) and the wrist (joint 5) bent one way, well away
    from their straight (singular) positions: there the arm has one branch through each pose."""
    q = rng.uniform(-np.pi, np.pi, (count, 6))
    q[:, 1] = rng.uniform(-1.5, 1.5, count)
    q[:, 2] = rng.uniform(0.5, 2.3, count)
    q[:, 4] = rng.uniform(0.5, 1.9, count)
    return q


def test_random_configurations_round_trip_through_forward_kinematics(gen3: RobotProfile) -> None:
    """Reachable by construction: FK of random configurations within the limits, each solved from a seed 0.2 rad
    (per joint, normally distributed) away; the solution puts the tool back on the pose and keeps the limits."""
    rng = np.random.default_rng(14)
    lower, upper = gen3.limits.position_lower, gen3.limits.position_upper
    bounded = gen3.limits.bounded
    for _ in range(60):
        angles = np.where(bounded, rng.uniform(np.maximum(lower, -2.0), np.minimum(upper, 2.0)),
                          rng.uniform(-np.pi, np.pi, 6))
        pose = pose_of(gen3, angles)
        seed = np.clip(angles + rng.normal(0.0, 0.2, 6), lower, upper)
        start = pose_of(gen3, seed)
        solution = solve(gen3, [start, pose], seed.tolist())[1]
        assert_reaches(gen3, solution, pose)
        assert np.all(solution[bounded] >= lower[bounded]) and np.all(solution[bounded] <= upper[bounded])


def test_a_joint_path_is_recovered_from_its_tool_poses(gen3: RobotProfile) -> None:
    """48 poses along straight joint-space paths that stay on one branch: the solutions are the path itself (the
    branch kept, no other solution picked), not merely some configuration at each pose."""
    rng = np.random.default_rng(2)
    ends = away_from_singularities(rng, 2 * 12).reshape(12, 2, 6)
    for start, end in ends:
        path = start + np.linspace(0.0, 1.0, 48)[:, None] * (end - start)
        waypoints = solve(gen3, [pose_of(gen3, q) for q in path], start.tolist())
        # near a singularity the tolerances allow some joint error; another branch is about π away
        assert np.max(np.abs(waypoints - path)) < 0.1


def test_a_smooth_tool_path_gives_a_smooth_joint_path(gen3: RobotProfile) -> None:
    """A circle of 10 cm radius traced by the tool at a fixed orientation, 48 poses (13 mm apart): every pose is
    reached, no joint steps more than 0.1 rad (measured: 0.047), and the closed circle closes in joint space."""
    centre_angles = np.array([0.3, 1.0, -1.5, 0.2, 1.0, 0.1])  # the tool 0.7 m out, away from singularities
    centre = pose_of(gen3, centre_angles)
    phases = np.linspace(0.0, 2 * np.pi, 48)
    poses = [
        {"position": (np.asarray(centre["position"]) + 0.1 * np.array([np.cos(a) - 1, np.sin(a), 0.0])).tolist(),
         "orientation": centre["orientation"]}
        for a in phases
    ]
    waypoints = solve(gen3, poses, centre_angles.tolist())
    for angles, pose in zip(waypoints, poses, strict=True):
        assert_reaches(gen3, angles, pose)
    assert np.max(np.abs(np.diff(waypoints, axis=0))) < 0.1
    assert np.max(np.abs(waypoints[-1] - waypoints[0])) < 1e-3


def test_continuous_joints_turn_on_without_wrapping(gen3: RobotProfile) -> None:
    """The tool turned about its own axis 0.6 rad a pose, 20 poses (12 rad): joint 6 (continuous) follows past
    ±π, each waypoint within π of the one before; a seed 3 turns up keeps joint 1 on that turn."""
    base = np.array([6 * np.pi + 0.2, 0.5, 1.5, 0.2, 1.0, 0.1])
    start = gen3.forward_kinematics(base)
    poses = []
    for i in range(20):
        rotation = Rotation.from_matrix(start.rotation) * Rotation.from_rotvec([0.0, 0.0, 0.6 * i])
        poses.append({"position": start.translation.tolist(), "orientation": rotation.as_quat().tolist()})
    waypoints = solve(gen3, poses, base.tolist())
    turned = waypoints[:, 5] - waypoints[0, 5]
    assert np.allclose(np.abs(turned), 0.6 * np.arange(20), atol=1e-3)  # one direction, 12 rad in all
    assert np.all(np.abs(waypoints[:, 0] - base[0]) < 0.1)
    for angles, pose in zip(waypoints, poses, strict=True):
        assert_reaches(gen3, angles, pose)


def test_unwrapping_moves_continuous_joints_by_whole_turns_only() -> None:
    reference = np.array([20.0, 0.5, -7.0])
    angles = np.array([0.1, 0.4, 3.0])
    result = unwrapped(angles, reference, np.array([True, False, True]))
    assert np.allclose(np.cos(result), np.cos(angles)) and np.allclose(np.sin(result), np.sin(angles))
    assert result[1] == 0.4  # a bounded joint is left alone
    assert np.all(np.abs(result[[0, 2]] - reference[[0, 2]]) <= np.pi)


def test_a_solution_that_swings_the_arm_is_refused_naming_the_pose(gen3: RobotProfile) -> None:
    angles = np.array([0.2, 0.5, 1.5, 0.2, 1.0, 0.1])
    swung = angles + np.array([MAX_BRANCH_STEP_RAD + 0.3, 0, 0, 0, 0, 0])  # the base joint turned 1.87 rad
    poses = [pose_of(gen3, angles), pose_of(gen3, angles), pose_of(gen3, swung)]
    with pytest.raises(InvalidRequest) as info:
        solve(gen3, poses, angles.tolist())
    assert info.value.field == "poses[2]" and "joint_1" in info.value.reason and "add poses" in info.value.reason
    # in two halves the same motion is accepted
    middle = angles + (swung - angles) / 2
    waypoints = solve(gen3, [pose_of(gen3, angles), pose_of(gen3, middle), pose_of(gen3, swung)], angles.tolist())
    assert np.allclose(waypoints[2], swung, atol=1e-3)


UP = [0.0, 0.0, 0.0, 1.0]
DOWN = [1.0, 0.0, 0.0, 0.0]  # the tool frame turned half a turn about x


# The Gen3's reach bound is 1.18 m: the last two are within it.
@pytest.mark.parametrize(
    ("position", "orientation", "words"),
    [
        ([3.0, 0.0, 0.5], UP, "out of reach"),
        ([1e300, 0.0, 0.0], UP, "out of reach"),
        ([0.0, 0.0, -0.9], UP, "no inverse-kinematics solution"),  # below the base: joint 2 turns 128° at most
        ([0.0, 0.0, 1.1], DOWN, "no inverse-kinematics solution"),  # nearly stretched up, the tool points up
    ],
)
def test_an_unreachable_pose_names_its_index(
    gen3: RobotProfile, position: list[float], orientation: list[float], words: str
) -> None:
    reachable = pose_of(gen3, np.array([0.2, 0.5, 1.5, 0.2, 1.0, 0.1]))
    poses = [reachable, {"position": position, "orientation": orientation}, reachable]
    with pytest.raises(InvalidRequest) as info:
        solve(gen3, poses)
    assert info.value.field == "poses[1]" and words in info.value.reason, info.value


def test_the_default_seed_is_the_neutral_pose(gen3: RobotProfile) -> None:
    assert np.array_equal(gen3.neutral_angles(), np.zeros(6))
    near_neutral = np.array([0.1, 0.2, 0.3, 0.1, 0.2, 0.1])
    waypoints = solve(gen3, [pose_of(gen3, near_neutral), pose_of(gen3, near_neutral)])
    assert np.allclose(waypoints[0], near_neutral, atol=1e-3)


def test_the_deadline_stops_the_solve(gen3: RobotProfile) -> None:
    pose = pose_of(gen3, np.array([0.2, 0.5, 1.5, 0.2, 1.0, 0.1]))
    targets = PoseTargets.create(gen3, [pose, pose], None, max_poses=10)
    with pytest.raises(DeadlineExceeded):
        joint_waypoints(gen3, targets, deadline=0.0)


GOOD_POSE = {"position": [0.3, 0.0, 0.5], "orientation": [0.0, 0.0, 0.0, 1.0]}


def bad_pose(**fields: Any) -> list[dict[str, Any]]:
    return [GOOD_POSE, GOOD_POSE | fields]


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"poses": bad_pose(position=[0.3, 0.0])}, "poses[1].position", "3 numbers"),
        ({"poses": bad_pose(orientation=[0.0, 0.0, 1.0])}, "poses[1].orientation", "4 numbers"),
        ({"poses": bad_pose(orientation=[0.0, 0.0, 0.0, 0.0])}, "poses[1].orientation", "norm 0"),
        ({"poses": bad_pose(orientation=[0.0, 0.0, 0.0, 2.0])}, "poses[1].orientation", "unit quaternion"),
        ({"poses": bad_pose(position=[0.3, math.nan, 0.5])}, "poses[1].position[1]", "finite"),
        ({"poses": bad_pose(orientation=[0.0, math.inf, 0.0, 1.0])}, "poses[1].orientation[1]", "finite"),
        ({"poses": [GOOD_POSE]}, "poses", "at least 2"),
        ({"poses": [GOOD_POSE] * 1001}, "poses", "at most 1000"),
        ({"poses": [GOOD_POSE] * 2, "seed": [0.0] * 5}, "seed", "6 joint values"),
        ({"poses": [GOOD_POSE] * 2, "seed": [0.0, 3.0, 0, 0, 0, 0]}, "seed[1]", "outside"),
        ({"poses": [GOOD_POSE] * 2, "seed": [0.0, 0, 0, 1001.0, 0, 0]}, "seed[3]", "±1000"),
        ({"poses": [GOOD_POSE] * 2, "waypoints": [[0.0] * 6] * 2}, "poses", "not both"),
        ({"jerk_weight": 0.5}, "waypoints", "poses"),
        ({"waypoints": [[0.0] * 6] * 2, "seed": [0.0] * 6}, "seed", "only with poses"),
        ({"poses": [GOOD_POSE, {"position": [0.3, 0.0, 0.5]}]}, "poses[1].orientation", "required"),
    ],
)
def test_bad_poses_name_the_field(body: dict[str, Any], field: str, words: str) -> None:
    with pytest.raises(InvalidRequest) as info:
        parse_request(body).to_problem()
    assert info.value.field == field and words in info.value.reason, info.value


def test_an_almost_unit_quaternion_is_normalised(gen3: RobotProfile) -> None:
    """Quaternions written to 4 decimals are accepted; the rotation is the normalised one's."""
    angles = np.array([0.2, 0.5, 1.5, 0.2, 1.0, 0.1])
    exact = pose_of(gen3, angles)
    rounded = {"position": exact["position"], "orientation": np.round(exact["orientation"], 4).tolist()}
    waypoints = solve(gen3, [rounded, rounded], angles.tolist())
    assert np.max(np.abs(waypoints[0] - angles)) < 1e-3
