"""Typed requests and responses of the trajplan contract. Units: radians, seconds (metres for tool positions).

A request field left as None is absent on the wire, so the server's default applies. Requests become the
contract's JSON with `to_json()`; responses are read from it with `from_json()` (the gRPC client turns its
messages into the same JSON first, so both protocols give the same objects).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline

Array = NDArray[np.float64]
WarmStart = Literal["auto", "model", "heuristic"]
SampleFormat = Literal["arrays", "joint_trajectory"]


def _json_value(value: Any) -> Any:
    """A request value as JSON: dataclasses as objects (None fields left out), arrays and sequences as lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _json_value(v) for f in dataclasses.fields(value) if (v := getattr(value, f.name)) is not None}
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, str | bool | int | float):
        return value
    if isinstance(value, Sequence):
        return [_json_value(item) for item in value]
    raise TypeError(f"cannot send a {type(value).__name__} in a trajplan request")


@dataclass(frozen=True, kw_only=True)
class LimitOverrides:
    """Per-joint overrides of the robot's limits, K positive numbers each; None keeps the profile's."""

    velocity: ArrayLike | None = None  # (K,) rad/s
    acceleration: ArrayLike | None = None  # (K,) rad/s²
    jerk: ArrayLike | None = None  # (K,) rad/s³


@dataclass(frozen=True, kw_only=True)
class JointState:
    """The robot's motion at the first or last waypoint (None: at rest in that derivative)."""

    velocity: ArrayLike | None = None  # (K,) rad/s
    acceleration: ArrayLike | None = None  # (K,) rad/s²


@dataclass(frozen=True, kw_only=True)
class Pose:
    """A tool pose in the robot's base frame."""

    position: ArrayLike  # (3,) [x, y, z] m
    orientation: ArrayLike  # (4,) quaternion [x, y, z, w]


@dataclass(frozen=True, kw_only=True)
class PathRequest:
    """The fields a plan and a Pareto front request share. Exactly one of `waypoints` (I × K joint values [rad],
    I ≥ 2) and `poses` (I tool poses, turned into waypoints by inverse kinematics from `seed`, K values [rad])."""

    waypoints: ArrayLike | None = None
    poses: Sequence[Pose] | None = None
    seed: ArrayLike | None = None
    robot: str | None = None
    limits: LimitOverrides | None = None
    warm_start: WarmStart | None = None
    refine: bool | None = None
    sample_rate_hz: float | None = None  # Hz: the response also carries samples at this rate
    sample_format: SampleFormat | None = None
    timeout_ms: float | None = None  # ms, deadline of the whole plan
    knots_per_interval: int | None = None
    start_state: JointState | None = None
    end_state: JointState | None = None

    def to_json(self) -> dict[str, Any]:
        """The request as the contract's JSON object (absent fields left out)."""
        data: dict[str, Any] = _json_value(self)
        return data


@dataclass(frozen=True, kw_only=True)
class PlanRequest(PathRequest):
    """A plan request (`POST /plan`, gRPC `Plan`): minimise λ·J + (1 − λ)·T with λ = `jerk_weight` in [0, 1)."""

    jerk_weight: float | None = None


@dataclass(frozen=True, kw_only=True)
class PlanFrontRequest(PathRequest):
    """A Pareto front request (`POST /front`, gRPC `PlanFront`): one plan per λ in `jerk_weights` (2–32 values
    in [0, 1)), planned together."""

    jerk_weights: Sequence[float]


def _array(values: Any) -> Array:
    """JSON numbers (or gRPC's "Infinity"/"NaN" strings) as a float array of their own shape."""
    return np.asarray(values, dtype=np.float64)


@dataclass(frozen=True)
class Samples:
    """The trajectory sampled at `sample_rate_hz` (sample_format "arrays"): N times, one row of K joints each."""

    t: Array  # (N,) s
    position: Array  # (N, K) rad
    velocity: Array  # (N, K) rad/s
    acceleration: Array  # (N, K) rad/s²
    jerk: Array  # (N, K) rad/s³

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Samples:
        return cls(*(_array(data[name]) for name in ("t", "position", "velocity", "acceleration", "jerk")))


@dataclass(frozen=True)
class TrajectoryPoint:
    """One point of a ROS `trajectory_msgs/JointTrajectoryPoint`."""

    time_from_start: float  # s
    positions: Array  # (K,) rad
    velocities: Array  # (K,) rad/s
    accelerations: Array  # (K,) rad/s²

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TrajectoryPoint:
        return cls(_seconds(data["time_from_start"]), _array(data["positions"]), _array(data["velocities"]),
                   _array(data["accelerations"]))


def _seconds(value: Any) -> float:
    """A time in seconds, given as a number or as ROS's `{"sec", "nanosec"}` duration."""
    if isinstance(value, Mapping):
        return float(value.get("sec", 0)) + float(value.get("nanosec", 0)) * 1e-9
    return float(value)


@dataclass(frozen=True)
class JointTrajectory:
    """The samples shaped as a ROS `trajectory_msgs/JointTrajectory` (sample_format "joint_trajectory")."""

    joint_names: list[str]
    points: list[TrajectoryPoint]

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> JointTrajectory:
        return cls(list(data.get("joint_names", [])), [TrajectoryPoint.from_json(p) for p in data["points"]])


def _samples(data: Mapping[str, Any] | None) -> Samples | JointTrajectory | None:
    if not data:
        return None
    return JointTrajectory.from_json(data) if "points" in data else Samples.from_json(data)


@dataclass(frozen=True)
class PlanResponse:
    """A planned trajectory: K quintic B-splines on [0, T] through I waypoints (see `to_bspline`)."""

    status: str  # "optimal", "feasible", …
    degree: int  # 5
    knots: Array  # (n + degree + 1,) s, clamped on [0, T]
    coefficients: Array  # (n, K) control points, row j = control point j of every joint [rad]
    waypoint_times: Array  # (I,) s, first 0, last T
    duration: float  # T [s]
    jerk: float  # J
    objective: float  # λ·J + (1 − λ)·T
    iterations: int  # SQP iterations (0 when refine is false)
    warm_start: str  # "model" | "heuristic": the start actually used
    warm_start_note: str | None  # why the start differs from the one asked for
    model_version: str | None
    max_limit_ratio: dict[str, float]  # largest |value| / limit for position, velocity, acceleration, jerk
    timings_ms: dict[str, float]  # at least inference, sqp, total [ms]
    solver_status: str = ""
    waypoints: Array | None = None  # (I, K) rad: the joint waypoints inverse kinematics found (poses only)
    samples: Samples | JointTrajectory | None = None  # only with sample_rate_hz

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> PlanResponse:
        """The contract's plan response JSON object → a PlanResponse."""
        return cls(
            status=str(data["status"]), degree=int(data["degree"]), knots=_array(data["knots"]),
            coefficients=_array(data["coefficients"]), waypoint_times=_array(data["waypoint_times"]),
            duration=float(data["duration"]), jerk=float(data["jerk"]), objective=float(data["objective"]),
            iterations=int(data["iterations"]), warm_start=str(data["warm_start"]),
            warm_start_note=data.get("warm_start_note"), model_version=data.get("model_version"),
            max_limit_ratio={k: float(v) for k, v in data["max_limit_ratio"].items()},
            timings_ms={k: float(v) for k, v in data["timings_ms"].items()},
            solver_status=str(data.get("solver_status", "")),
            waypoints=_array(data["waypoints"]) if data.get("waypoints") else None,
            samples=_samples(data.get("samples")),
        )

    def to_bspline(self) -> BSpline:
        """The trajectory as `scipy.interpolate.BSpline(knots, coefficients, degree)`: `spline(t)` is the (K,)
        joint positions [rad] at time t [s] (an (N, K) array for N times); `spline.derivative(r)` the r-th
        derivative."""
        return BSpline(self.knots, self.coefficients, self.degree)


@dataclass(frozen=True)
class FrontPoint:
    """One point of the time-jerk trade-off."""

    jerk_weight: float  # λ
    duration: float  # T [s]
    jerk: float  # J

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> FrontPoint:
        return cls(float(data["jerk_weight"]), float(data["duration"]), float(data["jerk"]))


@dataclass(frozen=True)
class PlanFrontResponse:
    """The Pareto front of one path: `plans[i]` is the plan for the request's `jerk_weights[i]`; `front` holds the
    non-dominated points among those plans, shortest duration first (each names its `jerk_weight`), so it may be
    shorter than `plans` and is not in the request's order."""

    plans: list[PlanResponse]
    front: list[FrontPoint]

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> PlanFrontResponse:
        return cls([PlanResponse.from_json(p) for p in data["plans"]], [FrontPoint.from_json(p) for p in data["front"]])


def _bounds(values: Sequence[Any], infinite: float) -> Array:
    """Position bounds with null (no bound: a continuous joint) as ±inf."""
    return np.array([infinite if v is None else float(v) for v in values], dtype=np.float64)


@dataclass(frozen=True)
class RobotLimits:
    """A robot profile's limits, K values each; a joint without position bounds has -inf / inf."""

    position_lower: Array  # (K,) rad
    position_upper: Array  # (K,) rad
    velocity: Array  # (K,) rad/s
    acceleration: Array  # (K,) rad/s²
    jerk: Array  # (K,) rad/s³

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RobotLimits:
        return cls(_bounds(data["position_lower"], -np.inf), _bounds(data["position_upper"], np.inf),
                   _array(data["velocity"]), _array(data["acceleration"]), _array(data["jerk"]))


@dataclass(frozen=True)
class Robot:
    """A robot profile the server plans for (`GET /robots`, gRPC `ListRobots`)."""

    name: str
    dof: int  # K
    joint_names: list[str]
    limits: RobotLimits
    model_version: str | None  # the warm-start model loaded for it, if any

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Robot:
        return cls(str(data["name"]), int(data["dof"]), list(data["joint_names"]),
                   RobotLimits.from_json(data["limits"]), data.get("model_version"))


def robots_from_json(data: Mapping[str, Any]) -> list[Robot]:
    """The `{"robots": [...]}` response → its robots (none when the list is absent, as gRPC gives an empty one)."""
    return [Robot.from_json(r) for r in data.get("robots", [])]
