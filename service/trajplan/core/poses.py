"""Cartesian tool poses → joint waypoints, by inverse kinematics with pinocchio, each pose seeded with the last.

A pose is the placement of the robot's end-effector frame in its base frame: `position` (3,) [m] and
`orientation`, a unit quaternion [x, y, z, w]. Each pose is solved by Levenberg–Marquardt (damped least squares) on
the SE(3) log error log6(current⁻¹ · target), with the frame Jacobian in the LOCAL frame; every iterate is projected
onto the joint position limits and moves each joint at most MAX_ITERATION_STEP_RAD, so a solution is reached by
small steps from its seed (the previous pose's solution, the first pose's from `seed`). A pose counts as solved only
when an independent forward-kinematics check puts the tool within POSITION_TOLERANCE_M and
ORIENTATION_TOLERANCE_RAD of it. Continuous joints (no position limits) are then unwrapped to the turn nearest the
previous waypoint (the first to the seed's), and the branch check refuses a solution in which any joint moved more
than MAX_BRANCH_STEP_RAD from the previous pose's: an elbow or wrist flip swings a joint by about π.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from trajplan.core.problem import MAX_ABS_POSITION
from trajplan.core.robot import RobotProfile
from trajplan.core.validation import finite_number
from trajplan.errors import DeadlineExceeded, InvalidRequest

POSITION_TOLERANCE_M = 1e-4
ORIENTATION_TOLERANCE_RAD = 1e-3
QUATERNION_NORM_TOLERANCE = 1e-3  # |‖q‖ − 1| accepted (then normalised): quaternions written with 4 decimals pass
MAX_BRANCH_STEP_RAD = np.pi / 2  # largest joint step between consecutive poses' solutions
MAX_ITERATION_STEP_RAD = 0.2  # largest joint step of one iteration
MAX_ITERATIONS = 200
DAMPING = 1e-2  # λ of the damped least-squares step: Jᵀ (J Jᵀ + λ² I)⁻¹ e
# The iteration stops this far inside the tolerances, so that the independent check passes with margin.
_CONVERGED = 1e-2


@dataclass(frozen=True)
class PoseTargets:
    """Validated inverse-kinematics input. positions: (I, 3) [m]; rotations: (I, 3, 3) rotation matrices, both in
    the base frame; seed: (K,) [rad], where the first pose's solution starts."""

    positions: np.ndarray
    rotations: np.ndarray
    seed: np.ndarray

    @classmethod
    def create(
        cls,
        profile: RobotProfile,
        poses: object,
        seed: Sequence[float] | None,
        *,
        max_poses: int,
    ) -> PoseTargets:
        """Validate raw request values: 2 to `max_poses` poses, each a mapping with `position` (3 numbers) and
        `orientation` (a unit quaternion [x, y, z, w]); `seed` K numbers within the robot's position limits
        (None: the robot's neutral pose). Raises InvalidRequest naming the field."""
        if not isinstance(poses, (list, tuple)):
            raise InvalidRequest("poses", "must be a list of poses, each {position, orientation}")
        if len(poses) < 2:
            raise InvalidRequest("poses", f"needs at least 2 poses, got {len(poses)}")
        if len(poses) > max_poses:
            raise InvalidRequest("poses", f"at most {max_poses} poses, got {len(poses)}")
        positions = np.empty((len(poses), 3))
        rotations = np.empty((len(poses), 3, 3))
        reach = reach_bound(profile)
        for i, pose in enumerate(poses):
            if not isinstance(pose, Mapping):
                raise InvalidRequest(f"poses[{i}]", "must be an object with position and orientation")
            positions[i] = _numbers(pose.get("position"), 3, f"poses[{i}].position", "[x, y, z] in metres")
            rotations[i] = _rotation(pose.get("orientation"), f"poses[{i}].orientation")
            distance = math.hypot(*positions[i])  # (no overflow for 1e300)
            if distance > reach:
                raise InvalidRequest(
                    f"poses[{i}]", f"is {distance:.6g} m from the base frame's origin, out of reach (the tool is "
                    f"never more than {reach:.4g} m away, the sum of the robot's link lengths)"
                )
        start = profile.neutral_angles() if seed is None else _seed(profile, seed)
        return cls(positions=positions, rotations=rotations, seed=start)

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def placement(self, i: int) -> pin.SE3:
        """Pose i as a pinocchio placement."""
        return pin.SE3(self.rotations[i], self.positions[i])


def reach_bound(profile: RobotProfile) -> float:
    """An upper bound [m] on the tool's distance from the base frame's origin: the sum of the lengths of every
    joint's offset from its parent and of the end-effector frame's from its joint."""
    model = profile.model
    frame = model.frames[model.getFrameId(profile.end_effector_frame)]
    links = sum(float(np.linalg.norm(placement.translation)) for placement in model.jointPlacements[1:])
    return links + float(np.linalg.norm(frame.placement.translation))


def joint_waypoints(profile: RobotProfile, targets: PoseTargets, *, deadline: float | None = None) -> np.ndarray:
    """The joint waypoints (I, K) [rad] through `targets`, pose i's solution seeded with pose i − 1's (pose 0's with
    the seed), continuous joints unwrapped to the nearest turn of the previous waypoint (pose 0's of the seed).

    deadline: time.monotonic() [s]; checked before each pose. Raises InvalidRequest("poses[i]", …) for the first
    pose with no solution within the tolerances or whose solution fails the branch check, DeadlineExceeded when the
    deadline passes first."""
    continuous = ~profile.limits.bounded
    waypoints = np.empty((len(targets), profile.dof))
    previous = targets.seed
    for i in range(len(targets)):
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded(f"the deadline passed while solving the inverse kinematics of poses[{i}]")
        solution = solve_pose(profile, targets.placement(i), previous)
        if solution is None:
            source = f"poses[{i - 1}]'s solution" if i else "the seed (a seed nearer its solution may help)"
            raise InvalidRequest(
                f"poses[{i}]",
                f"no inverse-kinematics solution within {POSITION_TOLERANCE_M:g} m and {ORIENTATION_TOLERANCE_RAD:g} "
                f"rad inside the joint position limits was found from {source}; the pose may be out of reach",
            )
        solution = unwrapped(solution, previous, continuous)
        if i:
            _check_branch(profile, solution, previous, i)
        waypoints[i] = previous = solution
    return waypoints


def solve_pose(profile: RobotProfile, target: pin.SE3, seed: np.ndarray) -> np.ndarray | None:
    """Joint angles (K,) [rad] that put the end-effector frame at `target` (base frame) within the tolerances,
    reached from `seed` (K,) [rad] by damped least-squares steps inside the position limits; None when the
    iteration ends elsewhere."""
    model, data = profile.model, profile.model.createData()
    frame = model.getFrameId(profile.end_effector_frame)
    lower, upper = profile.limits.position_lower, profile.limits.position_upper
    theta = np.clip(np.asarray(seed, dtype=float), lower, upper)
    for _ in range(MAX_ITERATIONS):
        pin.computeJointJacobians(model, data, profile.configuration(theta))  # forward kinematics included
        target_in_tool = pin.updateFramePlacement(model, data, frame).actInv(target)
        error = pin.log6(target_in_tool).vector  # (6,) [m, rad] in the tool frame
        if np.linalg.norm(error[:3]) < _CONVERGED * POSITION_TOLERANCE_M and (
            np.linalg.norm(error[3:]) < _CONVERGED * ORIENTATION_TOLERANCE_RAD
        ):
            break
        jacobian = pin.Jlog6(target_in_tool) @ pin.getFrameJacobian(model, data, frame, pin.LOCAL)
        theta = np.clip(theta + _step(jacobian, error, theta, lower, upper), lower, upper)
    position_error, angle_error = pose_error(profile, theta, target)
    if position_error <= POSITION_TOLERANCE_M and angle_error <= ORIENTATION_TOLERANCE_RAD:
        return theta
    return None


def _step(
    jacobian: np.ndarray, error: np.ndarray, theta: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """The damped least-squares step (K,) [rad] for the log error (6,) with d error / dθ = `jacobian` (6, K),
    joints at a position limit that the step would push outward held (their columns dropped, the step solved
    again), scaled so that no joint moves more than MAX_ITERATION_STEP_RAD."""
    step = _damped(jacobian, error)
    blocked = ((theta <= lower) & (step < 0)) | ((theta >= upper) & (step > 0))
    if blocked.any():
        step = _damped(np.where(blocked, 0.0, jacobian), error)
        step[blocked] = 0.0
    largest = float(np.max(np.abs(step)))
    return step * (MAX_ITERATION_STEP_RAD / largest) if largest > MAX_ITERATION_STEP_RAD else step


def _damped(jacobian: np.ndarray, error: np.ndarray) -> np.ndarray:
    return jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + DAMPING**2 * np.eye(len(error)), error)


def pose_error(profile: RobotProfile, angles: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    """How far the tool at joint angles (K,) [rad] is from `target`: position [m] and rotation angle [rad], from
    the profile's forward kinematics (independent of the solver's log error)."""
    reached = profile.forward_kinematics(angles)
    position = float(np.linalg.norm(reached.translation - target.translation))
    # ‖R₁ − R₂‖_F = 2√2 sin(θ/2) for a rotation of θ between them: exact near θ = 0, unlike arccos of the trace.
    chord = np.linalg.norm(reached.rotation - target.rotation) / (2 * np.sqrt(2))
    return position, float(2 * np.arcsin(min(1.0, chord)))


def unwrapped(angles: np.ndarray, reference: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """`angles` (K,) [rad] with each `continuous` joint moved by whole turns to within π of `reference` (K,)."""
    turns = np.round((angles - reference) / (2 * np.pi))
    return np.where(continuous, angles - 2 * np.pi * turns, angles)


def _check_branch(profile: RobotProfile, solution: np.ndarray, previous: np.ndarray, i: int) -> None:
    steps = np.abs(solution - previous)
    k = int(np.argmax(steps))
    if steps[k] > MAX_BRANCH_STEP_RAD:
        raise InvalidRequest(
            f"poses[{i}]",
            f"its inverse-kinematics solution moves joint {profile.joint_names[k]} by {steps[k]:.3g} rad from "
            f"poses[{i - 1}]'s (more than {MAX_BRANCH_STEP_RAD:.4g} rad: the arm would change configuration, e.g. "
            "flip its elbow or wrist); add poses in between",
        )


def _numbers(values: object, count: int, field: str, meaning: str) -> np.ndarray:
    if not isinstance(values, (list, tuple)) or len(values) != count:
        got = f"{len(values)} values" if isinstance(values, (list, tuple)) else type(values).__name__
        raise InvalidRequest(field, f"must be {count} numbers {meaning}, got {got}")
    return np.array([finite_number(v, f"{field}[{j}]") for j, v in enumerate(values)])


def _rotation(values: object, field: str) -> np.ndarray:
    """A unit quaternion [x, y, z, w] → its rotation matrix (3, 3)."""
    quaternion = _numbers(values, 4, field, "[x, y, z, w] (a unit quaternion)")
    norm = float(np.linalg.norm(quaternion))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidRequest(
            field, f"must be a unit quaternion [x, y, z, w] (norm within {QUATERNION_NORM_TOLERANCE:g} of 1), "
            f"got norm {norm:.6g}"
        )
    return pin.Quaternion(quaternion / norm).toRotationMatrix()


def _seed(profile: RobotProfile, seed: Sequence[float]) -> np.ndarray:
    """`seed` as (K,) [rad], within the position limits and ±MAX_ABS_POSITION. Raises InvalidRequest on `seed[k]`."""
    if not isinstance(seed, (list, tuple, np.ndarray)) or len(seed) != profile.dof:
        raise InvalidRequest("seed", f"must be {profile.dof} joint values [rad], one per joint")
    angles = np.array([finite_number(v, f"seed[{k}]") for k, v in enumerate(seed)])
    lower, upper = profile.limits.position_lower, profile.limits.position_upper
    for k, value in enumerate(angles):
        if not lower[k] <= value <= upper[k] or abs(value) > MAX_ABS_POSITION:
            bound = f"[{lower[k]:.6g}, {upper[k]:.6g}]" if np.isfinite(lower[k]) else f"±{MAX_ABS_POSITION:g}"
            raise InvalidRequest(
                f"seed[{k}]", f"{value:.6g} rad is outside joint {profile.joint_names[k]}'s range {bound}"
            )
    return angles
