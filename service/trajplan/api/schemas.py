"""Wire schemas of the plan request and response (contract: shared/api-contract.md), used by REST, gRPC and CLI.

Pydantic checks JSON types; numeric checks that need the robot profile (joint count, position limits, λ range,
finiteness) live in `trajplan.core.problem.PlanProblem.create`, so every adapter gets the same errors.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from trajplan.core.planner import AUTO_KNOTS_PER_INTERVAL, DEFAULT_KNOTS_PER_INTERVAL, MAX_KNOTS_PER_INTERVAL
from trajplan.core.poses import PoseTargets, joint_waypoints
from trajplan.core.problem import DEFAULT_MAX_WAYPOINTS, PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT, RobotProfile, RobotRegistry, shipped_robots
from trajplan.errors import InvalidRequest

MAX_SAMPLE_RATE_HZ = 10_000.0

EXAMPLE_REQUEST: dict[str, Any] = {
    "robot": DEFAULT_ROBOT,
    "waypoints": [[0, 0, 0, 0, 0, 0], [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]],
    "jerk_weight": 0.5,
}


# Three tool poses of the Gen3 (its configurations [0.2, 0.6, 1.6, 0.3, 0.9, 0.1] and two near it), 4 decimals.
EXAMPLE_POSES_REQUEST: dict[str, Any] = {
    "robot": DEFAULT_ROBOT,
    "poses": [
        {"position": [-0.1765, 0.0767, 0.7439], "orientation": [0.8037, -0.0327, -0.5464, -0.2335]},
        {"position": [-0.0757, 0.0748, 0.8191], "orientation": [0.7423, -0.0895, -0.5664, -0.3466]},
        {"position": [-0.1363, 0.2094, 0.6978], "orientation": [0.8245, -0.0431, -0.2796, -0.4901]},
    ],
    "seed": [0.0, 0.5, 1.5, 0.0, 1.0, 0.0],
    "jerk_weight": 0.5,
}


class LimitOverrides(BaseModel):
    """Per-joint overrides of the robot's limits, each K positive numbers."""

    model_config = ConfigDict(extra="forbid", strict=True)

    velocity: list[float] | None = Field(default=None, description="rad/s per joint")
    acceleration: list[float] | None = Field(default=None, description="rad/s² per joint")
    jerk: list[float] | None = Field(default=None, description="rad/s³ per joint")


class PoseModel(BaseModel):
    """A tool pose: the end-effector frame's placement in the robot's base frame."""

    model_config = ConfigDict(extra="forbid", strict=True)

    position: list[float] = Field(description="[x, y, z] [m]")
    orientation: list[float] = Field(description="unit quaternion [x, y, z, w]")


class PlanRequestModel(BaseModel):
    """A plan request. Units: radians, seconds."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [EXAMPLE_REQUEST]})

    robot: str = Field(default=DEFAULT_ROBOT, description="robot profile name")
    waypoints: list[list[float]] | None = Field(
        default=None, description="I × K joint values [rad], I ≥ 2; exactly one of `waypoints` and `poses`"
    )
    poses: list[PoseModel] | None = Field(
        default=None,
        description="instead of `waypoints`: I ≥ 2 tool poses in the base frame, turned into joint waypoints by "
        "inverse kinematics (each solved from the one before; the response's `waypoints` are the result)",
    )
    seed: list[float] | None = Field(
        default=None, description="with `poses`: K joint values [rad] the first pose's inverse kinematics starts "
        "from; default the robot's neutral pose",
    )
    jerk_weight: float = Field(default=0.5, description="λ in λ·J + (1 − λ)·T, in [0, 1)")
    limits: LimitOverrides | None = None
    warm_start: Literal["auto", "model", "heuristic"] = Field(
        default="auto",
        description='"model": the learned start; "heuristic": the best non-learned start; "auto" (default): the '
        "start measured faster, today the heuristic (on engine v2 the shipped model's start was 0.77-0.92x its "
        "speed, inference included)",
    )
    refine: bool = Field(default=True, description="false: return the warm start itself, no SQP")
    sample_rate_hz: float | None = Field(
        default=None, gt=0, le=MAX_SAMPLE_RATE_HZ, description="also return samples at this rate [Hz], in (0, 10000]"
    )
    timeout_ms: float | None = Field(
        default=None, gt=0, description="deadline for the whole plan [ms], at most the server's max_timeout_ms"
    )
    knots_per_interval: int | None = Field(
        default=None, ge=1, le=MAX_KNOTS_PER_INTERVAL, strict=True,
        description=f"B-spline spans per waypoint interval: more gives the spline the freedom to approach the "
        f"jerk-limited time optimum, at a cost linear in the spans. Omitted: {DEFAULT_KNOTS_PER_INTERVAL}, or "
        f"{AUTO_KNOTS_PER_INTERVAL[-1]} where {DEFAULT_KNOTS_PER_INTERVAL} cannot keep the position limits",
    )

    def limit_overrides(self) -> dict[str, list[float] | None]:
        return self.limits.model_dump() if self.limits is not None else {}

    def to_problem(
        self,
        robots: RobotRegistry | None = None,
        *,
        max_waypoints: int = DEFAULT_MAX_WAYPOINTS,
        deadline: float | None = None,
    ) -> PlanProblem:
        """Validate against the robot profile, looked up by name in `robots` (default: the shipped profiles); with
        `poses`, their inverse kinematics gives the waypoints (stopped at `deadline`, time.monotonic() [s]).
        Raises InvalidRequest (or UnknownRobot) naming the field, DeadlineExceeded."""
        profile = (robots or shipped_robots()).load(self.robot)
        waypoints = self._joint_waypoints(profile, max_waypoints, deadline)
        return PlanProblem.create(
            profile, waypoints, self.jerk_weight, self.limit_overrides(), max_waypoints=max_waypoints
        )

    def _joint_waypoints(
        self, profile: RobotProfile, max_waypoints: int, deadline: float | None
    ) -> list[list[float]] | np.ndarray:
        """The request's joint waypoints: given, or found by inverse kinematics for its poses."""
        if self.poses is None:
            if self.waypoints is None:
                raise InvalidRequest("waypoints", "required: I × K joint values, or tool poses in `poses` instead")
            if self.seed is not None:
                raise InvalidRequest("seed", "is where the inverse kinematics of `poses` starts: only with poses")
            return self.waypoints
        if self.waypoints is not None:
            raise InvalidRequest("poses", "give either waypoints (joint values) or poses (tool poses), not both")
        poses = [pose.model_dump() for pose in self.poses]
        targets = PoseTargets.create(profile, poses, self.seed, max_poses=max_waypoints)
        return joint_waypoints(profile, targets, deadline=deadline)


class PlanResponseModel(BaseModel):
    """The plan response (contract). `samples` only when `sample_rate_hz` was given."""

    status: str
    degree: int
    knots: list[float]
    coefficients: list[list[float]]
    waypoint_times: list[float]
    duration: float
    jerk: float
    objective: float
    iterations: int
    warm_start: str
    warm_start_note: str | None = None
    waypoints: list[list[float]] | None = Field(
        default=None, description="only with `poses`: the I × K joint waypoints [rad] inverse kinematics found"
    )
    model_version: str | None
    max_limit_ratio: dict[str, float]
    timings_ms: dict[str, float]
    solver_status: str = ""
    samples: dict[str, Any] | None = None


def error_field(location: tuple[Any, ...]) -> str:
    """A pydantic error location → the contract's field path, e.g. ('waypoints', 3, 1) → 'waypoints[3][1]'."""
    text = ""
    for part in location:
        if isinstance(part, int):
            text += f"[{part}]"
        elif part != "body":
            text += f".{part}" if text else str(part)
    return text or "body"


def parse_request(data: Any) -> PlanRequestModel:
    """Validate a decoded JSON value as a plan request. Raises InvalidRequest naming the first bad field."""
    if not isinstance(data, dict):
        raise InvalidRequest("body", "a plan request must be a JSON object")
    try:
        return PlanRequestModel.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise InvalidRequest(error_field(tuple(first["loc"])), first["msg"]) from None
