"""Wire schemas of the plan request and response (contract: shared/api-contract.md), used by REST, gRPC and CLI.

Pydantic checks JSON types; numeric checks that need the robot profile (joint count, position limits, λ range,
finiteness) live in `trajplan.core.problem.PlanProblem.create`, so every adapter gets the same errors.
"""

from __future__ import annotations

import math
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from pydantic.json_schema import SkipJsonSchema
from pydantic_core import PydanticCustomError

from trajplan.core.front import FIELD as FRONT_FIELD
from trajplan.core.front import MAX_WEIGHTS, MIN_WEIGHTS
from trajplan.core.planner import AUTO_KNOTS_PER_INTERVAL, DEFAULT_KNOTS_PER_INTERVAL, MAX_KNOTS_PER_INTERVAL
from trajplan.core.problem import DEFAULT_MAX_WAYPOINTS, PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT, RobotRegistry, shipped_robots
from trajplan.errors import InvalidRequest
from trajplan.runtime.requests import FrontCall, PathSpec, PlanCall, RequestOptions

MAX_SAMPLE_RATE_HZ = 10_000.0
ModelT = TypeVar("ModelT", bound=BaseModel)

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


class JointStateModel(BaseModel):
    """A joint state at the first or last waypoint other than rest; an absent part is zero."""

    model_config = ConfigDict(extra="forbid", strict=True)

    velocity: list[float] | None = Field(default=None, description="rad/s per joint, within the velocity limits")
    acceleration: list[float] | None = Field(
        default=None, description="rad/s² per joint, within the acceleration limits"
    )


class PoseModel(BaseModel):
    """A tool pose: the end-effector frame's placement in the robot's base frame."""

    model_config = ConfigDict(extra="forbid", strict=True)

    position: list[float] = Field(description="[x, y, z] [m]")
    orientation: list[float] = Field(description="unit quaternion [x, y, z, w]")


class PlanRequestModel(BaseModel):
    """A plan request. Units: radians, seconds."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [EXAMPLE_REQUEST]})

    robot: str | SkipJsonSchema[None] = Field(  # None: left out (null is refused, as for any string)
        default=None, description=f"robot profile name; omitted: the server's default_robot setting "
        f"(TRAJPLAN_DEFAULT_ROBOT, default {DEFAULT_ROBOT})",
    )
    waypoints: list[list[float]] | None = Field(
        default=None, min_length=2,
        description="I × K joint values [rad], I ≥ 2; exactly one of `waypoints` and `poses`",
    )
    poses: list[PoseModel] | None = Field(
        default=None, min_length=2,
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
    sample_format: Literal["arrays", "joint_trajectory"] = Field(
        default="arrays",
        description='shape of `samples`: "arrays" (t and one series per derivative) or "joint_trajectory" (a ROS '
        "trajectory_msgs/JointTrajectory-shaped object); only with sample_rate_hz",
    )
    timeout_ms: float | None = Field(
        default=None, gt=0, description="deadline for the whole plan [ms], at most the server's max_timeout_ms"
    )
    knots_per_interval: int | None = Field(
        default=None, ge=1, le=MAX_KNOTS_PER_INTERVAL, strict=True,
        description=f"B-spline spans per waypoint interval: more gives the spline the freedom to approach the "
        f"jerk-limited time optimum, at a cost linear in the spans. Omitted: {DEFAULT_KNOTS_PER_INTERVAL}, or "
        f"{AUTO_KNOTS_PER_INTERVAL[-1]} in the intervals where {DEFAULT_KNOTS_PER_INTERVAL} cannot keep the position "
        "limits (and their neighbours), then everywhere; also in the intervals where a plan on "
        f"{DEFAULT_KNOTS_PER_INTERVAL} presses a position range and splitting is estimated to gain at least 0.3 %",
    )

    start_state: JointStateModel | None = Field(
        default=None,
        description="velocity and acceleration at the first waypoint (replanning from motion); omitted: at rest. "
        "Refused when outside the limits or when the limits cannot be kept from it (a velocity too high to stop "
        "before a position limit)",
    )
    end_state: JointStateModel | None = Field(
        default=None, description="velocity and acceleration at the last waypoint; omitted: at rest"
    )

    @field_validator("robot", mode="before")
    @classmethod
    def _robot_not_null(cls, value: Any) -> Any:
        if value is None:
            raise PydanticCustomError("string_type", "Input should be a valid string")
        return value

    def path(self) -> PathSpec:
        """The request's path for the runtime (checked there, against the robot's profile)."""
        return PathSpec(
            robot=self.robot,
            waypoints=self.waypoints,
            poses=[pose.model_dump() for pose in self.poses] if self.poses is not None else None,
            seed=self.seed,
            limits=self.limits.model_dump() if self.limits is not None else {},
            start_state=self.start_state.model_dump() if self.start_state is not None else None,
            end_state=self.end_state.model_dump() if self.end_state is not None else None,
        )

    def options(self) -> RequestOptions:
        """The request's options for the runtime; `sample_format` None when the client left it out."""
        return RequestOptions(
            warm_start=self.warm_start,
            refine=self.refine,
            sample_rate_hz=self.sample_rate_hz,
            sample_format=self.sample_format if "sample_format" in self.model_fields_set else None,
            timeout_ms=self.timeout_ms,
            knots_per_interval=self.knots_per_interval,
        )

    def plan_call(self) -> PlanCall:
        """The runtime's form of this request (`PlanningService.plan`)."""
        return PlanCall(self.path(), self.jerk_weight, self.options())

    def to_problem(
        self,
        robots: RobotRegistry | None = None,
        *,
        max_waypoints: int = DEFAULT_MAX_WAYPOINTS,
        deadline: float | None = None,
    ) -> PlanProblem:
        """The request's problem as a server with default settings checks it (for tests and scripts): the robot
        looked up in `robots` (default: the shipped profiles; unnamed: DEFAULT_ROBOT), with `poses` their inverse
        kinematics stopped at `deadline`, time.monotonic() [s]. Raises InvalidRequest (or UnknownRobot) naming the
        field, DeadlineExceeded."""
        self.options().check(math.inf)
        return self.plan_call().problem(
            robots or shipped_robots(), default_robot=DEFAULT_ROBOT, max_waypoints=max_waypoints, deadline=deadline
        )


class SampleArrays(BaseModel):
    """`samples` with sample_format "arrays": N sample times and, per derivative, N rows of K joint values."""

    t: list[float] = Field(description="N sample times [s]: k / sample_rate_hz while more than 1 ns before T, then T")
    position: list[list[float]] = Field(description="N × K [rad]")
    velocity: list[list[float]] = Field(description="N × K [rad/s]")
    acceleration: list[list[float]] = Field(description="N × K [rad/s²]")
    jerk: list[list[float]] = Field(description="N × K [rad/s³]")


class JointTrajectoryPoint(BaseModel):
    """One point of a ROS trajectory_msgs/JointTrajectory; time_from_start in seconds (ROS: a Duration)."""

    time_from_start: float = Field(description="[s], the same times as the arrays format's t")
    positions: list[float] = Field(description="K [rad], in joint_names order")
    velocities: list[float] = Field(description="K [rad/s]")
    accelerations: list[float] = Field(description="K [rad/s²]")


class JointTrajectory(BaseModel):
    """`samples` with sample_format "joint_trajectory": a ROS trajectory_msgs/JointTrajectory shape (no header)."""

    joint_names: list[str] = Field(description="K joint names of the robot's URDF, in waypoint column order")
    points: list[JointTrajectoryPoint] = Field(description="N points, one per sample time")


EXAMPLE_FRONT_REQUEST: dict[str, Any] = {
    k: v for k, v in EXAMPLE_REQUEST.items() if k != "jerk_weight"
} | {"jerk_weights": [0.1, 0.3, 0.5, 0.7, 0.9]}


class FrontRequestModel(PlanRequestModel):
    """A Pareto front request: the plan request with `jerk_weights` in place of `jerk_weight` (refused here).
    Every other field (and any field the plan request gains) means what it means there, for every weight."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_FRONT_REQUEST]})

    jerk_weight: SkipJsonSchema[float | None] = Field(default=None, exclude=True)  # type: ignore[assignment]
    jerk_weights: list[float] = Field(
        description=f"{MIN_WEIGHTS} to {MAX_WEIGHTS} distinct λ values in [0, 1), one plan each, in this order"
    )

    @field_validator("jerk_weight", mode="before")
    @classmethod
    def _single_weight_refused(cls, value: Any) -> None:
        raise PydanticCustomError(
            "front_jerk_weight",
            f"a front takes {FRONT_FIELD} (a list of {MIN_WEIGHTS} to {MAX_WEIGHTS}), not jerk_weight",
        )

    def plan_request(self, jerk_weight: float) -> PlanRequestModel:
        """The plan request for one of the weights: every field of this request, `jerk_weight` set."""
        fields = {name: getattr(self, name) for name in PlanRequestModel.model_fields if name != "jerk_weight"}
        given = (self.model_fields_set & set(fields)) | {"jerk_weight"}  # what the client set, as for one plan
        return PlanRequestModel.model_construct(given, **fields, jerk_weight=jerk_weight)

    def front_call(self) -> FrontCall:
        """The runtime's form of this request (`PlanningService.plan_front`)."""
        return FrontCall(self.path(), self.jerk_weights, self.options())

    def to_problems(
        self, robots: RobotRegistry | None = None, *, max_waypoints: int = DEFAULT_MAX_WAYPOINTS,
        max_weights: int = MAX_WEIGHTS, deadline: float | None = None,
    ) -> list[PlanProblem]:
        """One problem per weight, as `to_problem` checks one (for tests and scripts): the path is validated (and
        its poses solved) once. Raises InvalidRequest naming the field (`jerk_weights[i]` for a bad weight, at
        most `max_weights` of them), DeadlineExceeded."""
        self.options().check(math.inf)
        return self.front_call().problems(
            robots or shipped_robots(), default_robot=DEFAULT_ROBOT, max_waypoints=max_waypoints,
            max_weights=max_weights, deadline=deadline,
        )


class PlanResponseModel(BaseModel):
    """The plan response (contract). `samples` only when `sample_rate_hz` was given."""

    status: str = Field(description='"optimal", or "feasible" (limits hold, optimality not proven)')
    degree: int = Field(description="B-spline degree, 5")
    knots: list[float] = Field(description="n + 6 clamped knots on [0, T] [s]")
    coefficients: list[list[float]] = Field(description="n × K control points [rad]")
    waypoint_times: list[float] = Field(description="I times [s], strictly increasing, first 0, last T")
    duration: float = Field(description="T [s]")
    jerk: float = Field(description="J = Σ_k sqrt(∫ q⃛_k² dt / T)")
    objective: float = Field(description="λ·J + (1 − λ)·T")
    iterations: int = Field(description="SQP iterations, 0 when refine is false")
    warm_start: Literal["model", "heuristic"] = Field(description="the warm start actually used")
    warm_start_note: str | None = Field(default=None, description="why the start differs from the one asked for")
    waypoints: list[list[float]] | None = Field(
        default=None, description="only with `poses`: the I × K joint waypoints [rad] inverse kinematics found"
    )
    model_version: str | None = Field(description="the model that gave the warm start, else null")
    max_limit_ratio: dict[str, float] = Field(
        description="largest |value| / limit over the trajectory: position, velocity, acceleration, jerk"
    )
    timings_ms: dict[str, float] = Field(description="[ms] per stage: at least inference, sqp, total")
    solver_status: str = Field(default="", description="the SQP's own stopping reason")
    samples: SampleArrays | JointTrajectory | None = Field(
        default=None, description="only with sample_rate_hz, shaped by sample_format"
    )


class ErrorDetail(BaseModel):
    """The body of every error: its kind (a row of trajplan.api.errors.ERROR_TABLE), the field when one is at fault."""

    type: str = Field(description="error kind: invalid_argument, infeasible, overloaded, deadline_exceeded, …")
    field: str | None = Field(default=None, description="the request field at fault, e.g. waypoints[3][1]; or body")
    message: str = Field(description="what is wrong, with the bound that applies")


class ErrorResponse(BaseModel):
    """`{"error": {"type", "field"?, "message"}}`."""

    error: ErrorDetail


class Readiness(BaseModel):
    """GET /readyz: 200 when ready, 503 otherwise (starting, draining, or no SQP worker up)."""

    status: Literal["ready", "not ready"]
    draining: bool = Field(description="true once shutdown has begun")
    workers_ready: int = Field(description="SQP worker processes ready to plan")
    model_version: str | None = Field(description="the loaded warm-start model, null when none")


class FrontPointModel(BaseModel):
    """One non-dominated point of a front: the weight whose plan it is, that plan's duration [s] and jerk J."""

    jerk_weight: float
    duration: float
    jerk: float


class FrontResponseModel(BaseModel):
    """The front response (contract): a plan per weight, same order, and the front, shortest duration first."""

    plans: list[PlanResponseModel]
    front: list[FrontPointModel]


class RobotLimitsModel(BaseModel):
    """A robot profile's limits, each a list of K per-joint values."""

    position_lower: list[float | None] = Field(description="rad; null where a continuous joint has no bound")
    position_upper: list[float | None] = Field(description="rad; null where a continuous joint has no bound")
    velocity: list[float] = Field(description="rad/s")
    acceleration: list[float] = Field(description="rad/s²")
    jerk: list[float] = Field(description="rad/s³")


class RobotInfoModel(BaseModel):
    """One robot profile a request may name in `robot`."""

    name: str
    dof: int = Field(description="K, the number of joint values in each waypoint")
    joint_names: list[str]
    limits: RobotLimitsModel
    model_version: str | None = Field(description="the learned warm start for this robot; null: heuristic only")


class RobotListModel(BaseModel):
    """GET /robots: every robot profile the server plans for."""

    robots: list[RobotInfoModel]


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
    return _parse(PlanRequestModel, data, "a plan request")


def parse_front_request(data: Any) -> FrontRequestModel:
    """Validate a decoded JSON value as a front request. Raises InvalidRequest naming the first bad field."""
    return _parse(FrontRequestModel, data, "a front request")


def _parse(model: type[ModelT], data: Any, what: str) -> ModelT:
    if not isinstance(data, dict):
        raise InvalidRequest("body", f"{what} must be a JSON object")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise InvalidRequest(error_field(tuple(first["loc"])), first["msg"]) from None
