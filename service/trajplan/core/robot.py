"""Robot profiles: a URDF loaded with pinocchio plus a small limits file, with forward and inverse kinematics.

A profile is data: a folder under `trajplan/robots/<name>/` holding `profile.json` and the URDF it names. Position
and velocity limits come from the URDF through pinocchio's model; acceleration and jerk limits (which URDF has no
field for) come from `profile.json`. Continuous joints (pinocchio stores them as (cos θ, sin θ), so nq ≠ nv) have
no position limit and may turn many revolutions; trajplan works in joint angles θ (one per DOF) throughout.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from trajplan.errors import UnknownRobot

ROBOTS_DIR = Path(__file__).resolve().parent.parent / "robots"
# The shipped default profile, the one place this name lives: the default of the service's `default_robot` setting
# (trajplan.config; the service reads the setting, never this) and of the offline tools (learn/, bench/).
DEFAULT_ROBOT = "kinova_gen3_6dof"

IK_LIMIT_MARGIN = 0.02  # [rad] inverse kinematics keeps revolute joints this far inside their limits


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, each (K,). Position bounds are ±inf for continuous joints. Units rad, s."""

    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @property
    def bounded(self) -> np.ndarray:
        """(K,) bool: True where the joint has a finite position range (revolute), False for continuous."""
        return np.isfinite(self.position_lower) & np.isfinite(self.position_upper)


@dataclass(frozen=True)
class RobotProfile:
    """A robot's kinematic model and default limits. Build with `load_profile`."""

    name: str
    joint_names: tuple[str, ...]
    limits: JointLimits
    model: pin.Model = field(repr=False, compare=False)
    end_effector_frame: str = "end_effector_link"

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def describe(self) -> dict[str, Any]:
        """The profile as the contract lists it (GET /robots, without `model_version`): name, dof, joint_names and
        limits, each a list of K numbers: position_lower, position_upper [rad] (None where a continuous joint has
        no bound), velocity [rad/s], acceleration [rad/s²], jerk [rad/s³]."""
        limits = self.limits
        return {
            "name": self.name,
            "dof": self.dof,
            "joint_names": list(self.joint_names),
            "limits": {
                "position_lower": _bounds(limits.position_lower),
                "position_upper": _bounds(limits.position_upper),
                "velocity": limits.velocity.tolist(),
                "acceleration": limits.acceleration.tolist(),
                "jerk": limits.jerk.tolist(),
            },
        }

    def configuration(self, angles: np.ndarray) -> np.ndarray:
        """Joint angles (K,) [rad] → pinocchio configuration (nq,)."""
        plain, continuous = self._configuration_layout
        angles = np.asarray(angles, dtype=float)
        q = np.zeros(self.model.nq)
        q[plain[1]] = angles[plain[0]]
        q[continuous[1]] = np.cos(angles[continuous[0]])
        q[continuous[1] + 1] = np.sin(angles[continuous[0]])
        return q

    @cached_property
    def _configuration_layout(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """(joint indices k, their idx_q) of the one-coordinate joints, and of the continuous ones stored as
        (cos θ, sin θ) at idx_q, idx_q + 1: `configuration` is one vectorised step (it runs in every IK iteration)."""
        joints = list(self.model.joints)[1:]
        plain = [(k, joint.idx_q) for k, joint in enumerate(joints) if joint.nq == 1]
        continuous = [(k, joint.idx_q) for k, joint in enumerate(joints) if joint.nq == 2]
        return _index_pairs(plain), _index_pairs(continuous)

    def neutral_angles(self) -> np.ndarray:
        """The model's neutral configuration (pinocchio's `neutral`) as joint angles (K,) [rad]."""
        q = pin.neutral(self.model)
        return np.array([
            np.arctan2(q[joint.idx_q + 1], q[joint.idx_q]) if joint.nq == 2 else q[joint.idx_q]
            for joint in self.model.joints[1:]
        ])

    def forward_kinematics(self, angles: np.ndarray) -> pin.SE3:
        """Pose of the end-effector frame in the base frame for joint angles (K,) [rad]."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.configuration(angles))
        return data.oMf[self.model.getFrameId(self.end_effector_frame)].copy()

    def inverse_kinematics(
        self,
        target_position: np.ndarray,
        seed: np.ndarray,
        *,
        tolerance: float = 1e-4,
        damping: float = 1e-2,
        max_iterations: int = 200,
        limit_margin: float = IK_LIMIT_MARGIN,
    ) -> np.ndarray | None:
        """Damped-least-squares position IK, joint limits respected.

        target_position: (3,) [m] in the base frame; seed: (K,) [rad] start (the previous waypoint, so paths
        stay smooth). Revolute joints are kept `limit_margin` [rad] inside their limits. Returns (K,) angles, or
        None when the target is not reached within `tolerance` [m].
        """
        data = self.model.createData()
        frame = self.model.getFrameId(self.end_effector_frame)
        lower = self.limits.position_lower + limit_margin
        upper = self.limits.position_upper - limit_margin
        theta = np.clip(np.asarray(seed, dtype=float).copy(), lower, upper)
        for _ in range(max_iterations):
            pin.framesForwardKinematics(self.model, data, self.configuration(theta))
            error = target_position - data.oMf[frame].translation
            if np.linalg.norm(error) < tolerance:
                return theta
            pin.computeJointJacobians(self.model, data)
            jac = pin.getFrameJacobian(self.model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(3), error)
            theta = np.clip(theta + step, lower, upper)
        return None


@dataclass(frozen=True)
class RobotRegistry:
    """The robot profiles a process may load: profile name → its folder, listed once (at start).

    A request names a robot; the name is only ever looked up in `folders`, never joined to a path, so no
    request string reaches the file system. Loaded profiles are cached per folder (one entry per real profile).
    """

    folders: Mapping[str, Path]

    @classmethod
    def scan(cls, *extra_dirs: Path) -> RobotRegistry:
        """The shipped profiles plus those in `extra_dirs` (operator folders, each holding `<name>/profile.json`).

        Raises ValueError when a name is found twice (an operator profile may not shadow another one).
        """
        folders: dict[str, Path] = {}
        for base in (ROBOTS_DIR, *extra_dirs):
            for spec in sorted(Path(base).glob("*/profile.json")):
                name = spec.parent.name
                if name in folders:
                    raise ValueError(f"robot profile {name!r} is in both {folders[name].parent} and {base}")
                folders[name] = spec.parent.resolve()
        return cls(folders)

    @property
    def names(self) -> list[str]:
        return sorted(self.folders)

    def load(self, name: object) -> RobotProfile:
        """The profile called `name`. Raises UnknownRobot (listing the known names) for any other value."""
        if not isinstance(name, str) or name not in self.folders:
            raise UnknownRobot(str(name), self.names)
        return _load_folder(name, self.folders[name])


@cache
def shipped_robots() -> RobotRegistry:
    """The profiles installed with the package (`trajplan/robots/`)."""
    return RobotRegistry.scan()


def available_robots() -> list[str]:
    """Names of the installed robot profiles."""
    return shipped_robots().names


def load_profile(name: str) -> RobotProfile:
    """Load the installed robot profile `name`. Raises UnknownRobot for a name that is not installed."""
    return shipped_robots().load(name)


@cache
def _load_folder(name: str, folder: Path) -> RobotProfile:
    """Parse the profile in `folder` (a folder listed by a registry, never a request string)."""
    spec = json.loads((folder / "profile.json").read_text())
    model = pin.buildModelFromUrdf(str(folder / spec["urdf"]))
    lower, upper, velocity, names = [], [], [], []
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.nv != 1:
            raise ValueError(f"{name}: joint {model.names[joint_id]} has {joint.nv} DOF; only 1-DOF joints")
        names.append(model.names[joint_id])
        velocity.append(model.velocityLimit[joint.idx_v])
        if joint.nq == 2:  # continuous joint stored as (cos, sin)
            lower.append(-np.inf)
            upper.append(np.inf)
        else:
            lower.append(model.lowerPositionLimit[joint.idx_q])
            upper.append(model.upperPositionLimit[joint.idx_q])
    dof = len(names)
    limits = JointLimits(
        position_lower=np.array(lower),
        position_upper=np.array(upper),
        velocity=np.array(velocity),
        acceleration=_per_joint(spec["acceleration_limit"], dof, name, "acceleration_limit"),
        jerk=_per_joint(spec["jerk_limit"], dof, name, "jerk_limit"),
    )
    for label, values in (("velocity", limits.velocity), ("acceleration", limits.acceleration)):
        if not np.all(values > 0):
            raise ValueError(f"{name}: every {label} limit must be positive, got {values}")
    return RobotProfile(
        name=name,
        joint_names=tuple(names),
        limits=limits,
        model=model,
        end_effector_frame=spec.get("end_effector_frame", "end_effector_link"),
    )


def _bounds(values: np.ndarray) -> list[float | None]:
    """Position bounds (K,) [rad] as a list, an infinite bound (a continuous joint's) as None."""
    return [float(v) if np.isfinite(v) else None for v in values]


def _index_pairs(pairs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    array = np.array(pairs, dtype=int).reshape(-1, 2)
    return array[:, 0], array[:, 1]


def _per_joint(values: list[float], dof: int, robot: str, key: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (dof,) or not np.all(array > 0):
        raise ValueError(f"{robot}: {key} needs {dof} positive numbers, got {values}")
    return array
