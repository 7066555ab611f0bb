"""What the adapters (REST, gRPC, the CLI) hand the runtime: core values, no wire schema. A call names the path to
plan (`PathSpec`: joint waypoints, or tool poses whose inverse kinematics the runtime solves within the deadline)
and how to plan it (`RequestOptions`); `PlanCall` is one plan, `FrontCall` one Pareto front. The runtime checks
them against the robot's profile (`PathSpec.problem`, through `trajplan.core.problem` and `trajplan.core.poses`),
so that every adapter gets the same errors, each naming the request field at fault."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from trajplan.core.front import MAX_WEIGHTS, check_jerk_weights
from trajplan.core.poses import PoseTargets, joint_waypoints
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, RobotRegistry
from trajplan.errors import InvalidRequest

WarmStartChoice = Literal["auto", "model", "heuristic"]
SampleFormat = Literal["arrays", "joint_trajectory"]
JointValues = Sequence[float]  # K values, one per joint, in the profile's joint order


@dataclass(frozen=True)
class PathSpec:
    """The path of a request, as given (unchecked: `problem` checks it against the robot's profile).

    robot: profile name; None: the service's `default_robot` setting.
    waypoints: I × K joint values [rad], I ≥ 2; or None, with `poses` instead.
    poses: I ≥ 2 tool poses of the end-effector frame in the base frame, each {"position": [x, y, z] [m],
    "orientation": unit quaternion [x, y, z, w]}; their inverse kinematics gives the waypoints.
    seed: with poses, K joint values [rad] the first pose's inverse kinematics starts from; None: the robot's
    neutral pose.
    limits: overrides of the profile's limits, {"velocity" [rad/s], "acceleration" [rad/s²], "jerk" [rad/s³]:
    K values each}; a kind absent (or None) keeps the profile's.
    start_state, end_state: {"velocity" [rad/s], "acceleration" [rad/s²]: K values each} at the first and last
    waypoint, a part absent (or None) being zero; None: at rest.
    """

    robot: str | None = None
    waypoints: Sequence[JointValues] | None = None
    poses: Sequence[Mapping[str, JointValues]] | None = None
    seed: JointValues | None = None
    limits: Mapping[str, JointValues | None] = field(default_factory=dict)
    start_state: Mapping[str, JointValues | None] | None = None
    end_state: Mapping[str, JointValues | None] | None = None

    def problem(
        self, robots: RobotRegistry, jerk_weight: float, *, default_robot: str, max_waypoints: int,
        deadline: float | None = None,
    ) -> PlanProblem:
        """The validated problem for `jerk_weight` on the profile `robot` (else `default_robot`) of `robots`, at
        most `max_waypoints` waypoints (or poses); with `poses`, their inverse kinematics (stopped at `deadline`,
        time.monotonic() [s]) gives the waypoints. Raises InvalidRequest (or UnknownRobot) naming the field,
        DeadlineExceeded."""
        profile = robots.load(self.robot if self.robot is not None else default_robot)
        return PlanProblem.create(
            profile,
            self._joint_waypoints(profile, max_waypoints, deadline),
            jerk_weight,
            self.limits,
            start_state=self.start_state,
            end_state=self.end_state,
            max_waypoints=max_waypoints,
        )

    def _joint_waypoints(
        self, profile: RobotProfile, max_waypoints: int, deadline: float | None
    ) -> Sequence[JointValues] | np.ndarray:
        """The joint waypoints: given, or found by inverse kinematics for the poses."""
        if self.poses is None:
            if self.waypoints is None:
                raise InvalidRequest("waypoints", "required: I × K joint values, or tool poses in `poses` instead")
            if self.seed is not None:
                raise InvalidRequest("seed", "is where the inverse kinematics of `poses` starts: only with poses")
            return self.waypoints
        if self.waypoints is not None:
            raise InvalidRequest("poses", "give either waypoints (joint values) or poses (tool poses), not both")
        targets = PoseTargets.create(profile, self.poses, self.seed, max_poses=max_waypoints)
        return joint_waypoints(profile, targets, deadline=deadline)


@dataclass(frozen=True)
class RequestOptions:
    """How to plan a path, the request's fields beside the path and its weight.

    warm_start: "model" (the learned start), "heuristic", or "auto" (the one measured faster for the path's
    length, `runtime.service.chosen_start`).
    refine: False returns the (time-scaled) warm start itself, no SQP.
    sample_rate_hz: also return samples at this rate [Hz]; None: no samples.
    sample_format: the samples' shape; None: not given (then "arrays"), and given without a rate it is refused.
    timeout_ms: the deadline of the whole call [ms]; None: the server's default_timeout_ms.
    knots_per_interval: B-spline spans per waypoint interval; None: the planner chooses.
    """

    warm_start: WarmStartChoice = "auto"
    refine: bool = True
    sample_rate_hz: float | None = None
    sample_format: SampleFormat | None = None
    timeout_ms: float | None = None
    knots_per_interval: int | None = None

    @property
    def samples_shape(self) -> SampleFormat:
        """The shape of the samples: `sample_format`, "arrays" when not given."""
        return self.sample_format or "arrays"

    def check(self, max_timeout_ms: float) -> None:
        """timeout_ms within the server's maximum [ms] (first: it bounds all the work that follows), then
        sample_format only with a rate. Raises InvalidRequest naming the field."""
        if self.timeout_ms is not None and self.timeout_ms > max_timeout_ms:
            raise InvalidRequest(
                "timeout_ms",
                f"must be at most {max_timeout_ms:g} ms (the server's maximum), got {self.timeout_ms:g}",
            )
        if self.sample_format is not None and self.sample_rate_hz is None:
            raise InvalidRequest("sample_format", "needs sample_rate_hz: without a rate no samples are returned")


@dataclass(frozen=True)
class PlanCall:
    """One plan: `path` for the time-jerk weight λ = `jerk_weight` (objective λ·J + (1 − λ)·T, λ ∈ [0, 1))."""

    path: PathSpec
    jerk_weight: float = 0.5
    options: RequestOptions = RequestOptions()

    def problem(
        self, robots: RobotRegistry, *, default_robot: str, max_waypoints: int, deadline: float | None = None
    ) -> PlanProblem:
        """The validated problem (`PathSpec.problem` for `jerk_weight`)."""
        return self.path.problem(
            robots, self.jerk_weight, default_robot=default_robot, max_waypoints=max_waypoints, deadline=deadline
        )


@dataclass(frozen=True)
class FrontCall:
    """A Pareto front: `path` planned once per λ of `jerk_weights` (distinct, each in [0, 1)), in that order."""

    path: PathSpec
    jerk_weights: Sequence[float]
    options: RequestOptions = RequestOptions()

    def problems(
        self, robots: RobotRegistry, *, default_robot: str, max_waypoints: int, max_weights: int = MAX_WEIGHTS,
        deadline: float | None = None,
    ) -> list[PlanProblem]:
        """One problem per weight, in order: the path checked (and its poses solved, stopped at `deadline`) once.
        Raises InvalidRequest naming the field (`jerk_weights[i]` for a bad weight, at most `max_weights` of
        them), DeadlineExceeded."""
        weights = check_jerk_weights(self.jerk_weights, max_weights)
        first = self.path.problem(
            robots, weights[0], default_robot=default_robot, max_waypoints=max_waypoints, deadline=deadline
        )
        return [first] + [dataclasses.replace(first, jerk_weight=w) for w in weights[1:]]
