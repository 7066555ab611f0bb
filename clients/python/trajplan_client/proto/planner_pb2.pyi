from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Waypoint(_message.Message):
    __slots__ = ("positions",)
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    positions: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, positions: _Optional[_Iterable[float]] = ...) -> None: ...

class ControlPoint(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...

class JointValues(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...

class Pose(_message.Message):
    __slots__ = ("position", "orientation")
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    position: _containers.RepeatedScalarFieldContainer[float]
    orientation: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, position: _Optional[_Iterable[float]] = ..., orientation: _Optional[_Iterable[float]] = ...) -> None: ...

class Limits(_message.Message):
    __slots__ = ("velocity", "acceleration", "jerk")
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    velocity: JointValues
    acceleration: JointValues
    jerk: JointValues
    def __init__(self, velocity: _Optional[_Union[JointValues, _Mapping]] = ..., acceleration: _Optional[_Union[JointValues, _Mapping]] = ..., jerk: _Optional[_Union[JointValues, _Mapping]] = ...) -> None: ...

class JointState(_message.Message):
    __slots__ = ("velocity", "acceleration")
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    velocity: JointValues
    acceleration: JointValues
    def __init__(self, velocity: _Optional[_Union[JointValues, _Mapping]] = ..., acceleration: _Optional[_Union[JointValues, _Mapping]] = ...) -> None: ...

class PlanRequest(_message.Message):
    __slots__ = ("robot", "waypoints", "jerk_weight", "limits", "warm_start", "refine", "sample_rate_hz", "timeout_ms", "knots_per_interval", "start_state", "end_state", "sample_format", "poses", "seed")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    JERK_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    LIMITS_FIELD_NUMBER: _ClassVar[int]
    WARM_START_FIELD_NUMBER: _ClassVar[int]
    REFINE_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    KNOTS_PER_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    START_STATE_FIELD_NUMBER: _ClassVar[int]
    END_STATE_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_FORMAT_FIELD_NUMBER: _ClassVar[int]
    POSES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    robot: str
    waypoints: _containers.RepeatedCompositeFieldContainer[Waypoint]
    jerk_weight: float
    limits: Limits
    warm_start: str
    refine: bool
    sample_rate_hz: float
    timeout_ms: float
    knots_per_interval: int
    start_state: JointState
    end_state: JointState
    sample_format: str
    poses: _containers.RepeatedCompositeFieldContainer[Pose]
    seed: JointValues
    def __init__(self, robot: _Optional[str] = ..., waypoints: _Optional[_Iterable[_Union[Waypoint, _Mapping]]] = ..., jerk_weight: _Optional[float] = ..., limits: _Optional[_Union[Limits, _Mapping]] = ..., warm_start: _Optional[str] = ..., refine: _Optional[bool] = ..., sample_rate_hz: _Optional[float] = ..., timeout_ms: _Optional[float] = ..., knots_per_interval: _Optional[int] = ..., start_state: _Optional[_Union[JointState, _Mapping]] = ..., end_state: _Optional[_Union[JointState, _Mapping]] = ..., sample_format: _Optional[str] = ..., poses: _Optional[_Iterable[_Union[Pose, _Mapping]]] = ..., seed: _Optional[_Union[JointValues, _Mapping]] = ...) -> None: ...

class JointTrajectoryPoint(_message.Message):
    __slots__ = ("time_from_start", "positions", "velocities", "accelerations")
    TIME_FROM_START_FIELD_NUMBER: _ClassVar[int]
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    VELOCITIES_FIELD_NUMBER: _ClassVar[int]
    ACCELERATIONS_FIELD_NUMBER: _ClassVar[int]
    time_from_start: float
    positions: _containers.RepeatedScalarFieldContainer[float]
    velocities: _containers.RepeatedScalarFieldContainer[float]
    accelerations: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, time_from_start: _Optional[float] = ..., positions: _Optional[_Iterable[float]] = ..., velocities: _Optional[_Iterable[float]] = ..., accelerations: _Optional[_Iterable[float]] = ...) -> None: ...

class JointTrajectory(_message.Message):
    __slots__ = ("joint_names", "points")
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    POINTS_FIELD_NUMBER: _ClassVar[int]
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    points: _containers.RepeatedCompositeFieldContainer[JointTrajectoryPoint]
    def __init__(self, joint_names: _Optional[_Iterable[str]] = ..., points: _Optional[_Iterable[_Union[JointTrajectoryPoint, _Mapping]]] = ...) -> None: ...

class Samples(_message.Message):
    __slots__ = ("t", "position", "velocity", "acceleration", "jerk", "joint_trajectory")
    T_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    JOINT_TRAJECTORY_FIELD_NUMBER: _ClassVar[int]
    t: _containers.RepeatedScalarFieldContainer[float]
    position: _containers.RepeatedCompositeFieldContainer[JointValues]
    velocity: _containers.RepeatedCompositeFieldContainer[JointValues]
    acceleration: _containers.RepeatedCompositeFieldContainer[JointValues]
    jerk: _containers.RepeatedCompositeFieldContainer[JointValues]
    joint_trajectory: JointTrajectory
    def __init__(self, t: _Optional[_Iterable[float]] = ..., position: _Optional[_Iterable[_Union[JointValues, _Mapping]]] = ..., velocity: _Optional[_Iterable[_Union[JointValues, _Mapping]]] = ..., acceleration: _Optional[_Iterable[_Union[JointValues, _Mapping]]] = ..., jerk: _Optional[_Iterable[_Union[JointValues, _Mapping]]] = ..., joint_trajectory: _Optional[_Union[JointTrajectory, _Mapping]] = ...) -> None: ...

class PlanResponse(_message.Message):
    __slots__ = ("status", "degree", "knots", "coefficients", "waypoint_times", "duration", "jerk", "objective", "iterations", "warm_start", "model_version", "max_limit_ratio", "timings_ms", "solver_status", "samples", "warm_start_note", "waypoints")
    class MaxLimitRatioEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    class TimingsMsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    STATUS_FIELD_NUMBER: _ClassVar[int]
    DEGREE_FIELD_NUMBER: _ClassVar[int]
    KNOTS_FIELD_NUMBER: _ClassVar[int]
    COEFFICIENTS_FIELD_NUMBER: _ClassVar[int]
    WAYPOINT_TIMES_FIELD_NUMBER: _ClassVar[int]
    DURATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    OBJECTIVE_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    WARM_START_FIELD_NUMBER: _ClassVar[int]
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    MAX_LIMIT_RATIO_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_MS_FIELD_NUMBER: _ClassVar[int]
    SOLVER_STATUS_FIELD_NUMBER: _ClassVar[int]
    SAMPLES_FIELD_NUMBER: _ClassVar[int]
    WARM_START_NOTE_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    status: str
    degree: int
    knots: _containers.RepeatedScalarFieldContainer[float]
    coefficients: _containers.RepeatedCompositeFieldContainer[ControlPoint]
    waypoint_times: _containers.RepeatedScalarFieldContainer[float]
    duration: float
    jerk: float
    objective: float
    iterations: int
    warm_start: str
    model_version: str
    max_limit_ratio: _containers.ScalarMap[str, float]
    timings_ms: _containers.ScalarMap[str, float]
    solver_status: str
    samples: Samples
    warm_start_note: str
    waypoints: _containers.RepeatedCompositeFieldContainer[Waypoint]
    def __init__(self, status: _Optional[str] = ..., degree: _Optional[int] = ..., knots: _Optional[_Iterable[float]] = ..., coefficients: _Optional[_Iterable[_Union[ControlPoint, _Mapping]]] = ..., waypoint_times: _Optional[_Iterable[float]] = ..., duration: _Optional[float] = ..., jerk: _Optional[float] = ..., objective: _Optional[float] = ..., iterations: _Optional[int] = ..., warm_start: _Optional[str] = ..., model_version: _Optional[str] = ..., max_limit_ratio: _Optional[_Mapping[str, float]] = ..., timings_ms: _Optional[_Mapping[str, float]] = ..., solver_status: _Optional[str] = ..., samples: _Optional[_Union[Samples, _Mapping]] = ..., warm_start_note: _Optional[str] = ..., waypoints: _Optional[_Iterable[_Union[Waypoint, _Mapping]]] = ...) -> None: ...

class PlanFrontRequest(_message.Message):
    __slots__ = ("robot", "waypoints", "limits", "warm_start", "refine", "sample_rate_hz", "timeout_ms", "knots_per_interval", "start_state", "end_state", "poses", "seed", "sample_format", "jerk_weights")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    LIMITS_FIELD_NUMBER: _ClassVar[int]
    WARM_START_FIELD_NUMBER: _ClassVar[int]
    REFINE_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    KNOTS_PER_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    START_STATE_FIELD_NUMBER: _ClassVar[int]
    END_STATE_FIELD_NUMBER: _ClassVar[int]
    POSES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_FORMAT_FIELD_NUMBER: _ClassVar[int]
    JERK_WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    robot: str
    waypoints: _containers.RepeatedCompositeFieldContainer[Waypoint]
    limits: Limits
    warm_start: str
    refine: bool
    sample_rate_hz: float
    timeout_ms: float
    knots_per_interval: int
    start_state: JointState
    end_state: JointState
    poses: _containers.RepeatedCompositeFieldContainer[Pose]
    seed: JointValues
    sample_format: str
    jerk_weights: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, robot: _Optional[str] = ..., waypoints: _Optional[_Iterable[_Union[Waypoint, _Mapping]]] = ..., limits: _Optional[_Union[Limits, _Mapping]] = ..., warm_start: _Optional[str] = ..., refine: _Optional[bool] = ..., sample_rate_hz: _Optional[float] = ..., timeout_ms: _Optional[float] = ..., knots_per_interval: _Optional[int] = ..., start_state: _Optional[_Union[JointState, _Mapping]] = ..., end_state: _Optional[_Union[JointState, _Mapping]] = ..., poses: _Optional[_Iterable[_Union[Pose, _Mapping]]] = ..., seed: _Optional[_Union[JointValues, _Mapping]] = ..., sample_format: _Optional[str] = ..., jerk_weights: _Optional[_Iterable[float]] = ...) -> None: ...

class FrontPoint(_message.Message):
    __slots__ = ("jerk_weight", "duration", "jerk")
    JERK_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    DURATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    jerk_weight: float
    duration: float
    jerk: float
    def __init__(self, jerk_weight: _Optional[float] = ..., duration: _Optional[float] = ..., jerk: _Optional[float] = ...) -> None: ...

class PlanFrontResponse(_message.Message):
    __slots__ = ("plans", "front")
    PLANS_FIELD_NUMBER: _ClassVar[int]
    FRONT_FIELD_NUMBER: _ClassVar[int]
    plans: _containers.RepeatedCompositeFieldContainer[PlanResponse]
    front: _containers.RepeatedCompositeFieldContainer[FrontPoint]
    def __init__(self, plans: _Optional[_Iterable[_Union[PlanResponse, _Mapping]]] = ..., front: _Optional[_Iterable[_Union[FrontPoint, _Mapping]]] = ...) -> None: ...

class ListRobotsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class RobotLimits(_message.Message):
    __slots__ = ("position_lower", "position_upper", "velocity", "acceleration", "jerk")
    POSITION_LOWER_FIELD_NUMBER: _ClassVar[int]
    POSITION_UPPER_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    position_lower: _containers.RepeatedScalarFieldContainer[float]
    position_upper: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    jerk: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, position_lower: _Optional[_Iterable[float]] = ..., position_upper: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., jerk: _Optional[_Iterable[float]] = ...) -> None: ...

class RobotInfo(_message.Message):
    __slots__ = ("name", "dof", "joint_names", "limits", "model_version")
    NAME_FIELD_NUMBER: _ClassVar[int]
    DOF_FIELD_NUMBER: _ClassVar[int]
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    LIMITS_FIELD_NUMBER: _ClassVar[int]
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    name: str
    dof: int
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    limits: RobotLimits
    model_version: str
    def __init__(self, name: _Optional[str] = ..., dof: _Optional[int] = ..., joint_names: _Optional[_Iterable[str]] = ..., limits: _Optional[_Union[RobotLimits, _Mapping]] = ..., model_version: _Optional[str] = ...) -> None: ...

class ListRobotsResponse(_message.Message):
    __slots__ = ("robots",)
    ROBOTS_FIELD_NUMBER: _ClassVar[int]
    robots: _containers.RepeatedCompositeFieldContainer[RobotInfo]
    def __init__(self, robots: _Optional[_Iterable[_Union[RobotInfo, _Mapping]]] = ...) -> None: ...
