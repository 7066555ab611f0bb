"""The planning problem: waypoints, limits and the time-jerk weight, validated against a robot profile."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from trajplan.core.robot import JointLimits, RobotProfile
from trajplan.errors import InvalidRequest

LIMIT_FIELDS = ("velocity", "acceleration", "jerk")


@dataclass(frozen=True)
class PlanProblem:
    """A validated planning problem. Picklable (numpy only), so it can travel to a worker process.

    waypoints: (I, K) joint angles [rad], I ≥ 2; limits: per-joint limits in force for this request;
    jerk_weight: λ ∈ [0, 1) in the objective λ·J + (1 − λ)·T.
    """

    robot: str
    waypoints: np.ndarray
    limits: JointLimits
    jerk_weight: float

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def dof(self) -> int:
        return int(self.waypoints.shape[1])

    @classmethod
    def create(
        cls,
        profile: RobotProfile,
        waypoints: Sequence[Sequence[float]] | np.ndarray,
        jerk_weight: float = 0.5,
        limit_overrides: Mapping[str, Sequence[float] | None] | None = None,
    ) -> PlanProblem:
        """Validate raw request values against `profile`. Raises InvalidRequest naming the field."""
        array = _waypoint_array(waypoints, profile.dof)
        weight = _jerk_weight(jerk_weight)
        limits = _limits(profile.limits, limit_overrides or {}, profile.dof)
        lower, upper = limits.position_lower, limits.position_upper
        outside = (array < lower) | (array > upper)
        if outside.any():
            i, k = map(int, np.argwhere(outside)[0])
            raise InvalidRequest(
                f"waypoints[{i}][{k}]",
                f"{array[i, k]:.6g} rad is outside joint {profile.joint_names[k]}'s position limits "
                f"[{lower[k]:.6g}, {upper[k]:.6g}]",
            )
        return cls(robot=profile.name, waypoints=array, limits=limits, jerk_weight=weight)


def _waypoint_array(waypoints: Sequence[Sequence[float]] | np.ndarray, dof: int) -> np.ndarray:
    if isinstance(waypoints, np.ndarray):
        rows: list = list(waypoints)
    elif isinstance(waypoints, (list, tuple)):
        rows = list(waypoints)
    else:
        raise InvalidRequest("waypoints", "must be a list of waypoints, each a list of joint values")
    if len(rows) < 2:
        raise InvalidRequest("waypoints", f"needs at least 2 waypoints, got {len(rows)}")
    array = np.empty((len(rows), dof))
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple, np.ndarray)):
            raise InvalidRequest(f"waypoints[{i}]", "must be a list of joint values")
        if len(row) != dof:
            raise InvalidRequest(f"waypoints[{i}]", f"has {len(row)} joint values, the robot has {dof} joints")
        for k, value in enumerate(row):
            array[i, k] = _finite_number(value, f"waypoints[{i}][{k}]")
    return array


def _jerk_weight(value: object) -> float:
    weight = _finite_number(value, "jerk_weight")
    if not 0.0 <= weight < 1.0:
        reason = "must be in [0, 1)"
        if weight == 1.0:
            reason += "; 1 has no minimiser (jerk → 0 as duration → ∞)"
        raise InvalidRequest("jerk_weight", f"{reason}, got {weight:g}")
    return weight


def _limits(defaults: JointLimits, overrides: Mapping[str, Sequence[float] | None], dof: int) -> JointLimits:
    unknown = set(overrides) - set(LIMIT_FIELDS)
    if unknown:
        name = sorted(unknown)[0]
        raise InvalidRequest(f"limits.{name}", f"unknown limit; allowed: {', '.join(LIMIT_FIELDS)}")
    values = {name: getattr(defaults, name) for name in LIMIT_FIELDS}
    for name, given in overrides.items():
        if given is None:
            continue
        if not isinstance(given, (list, tuple, np.ndarray)) or len(given) != dof:
            raise InvalidRequest(f"limits.{name}", f"must be a list of {dof} positive numbers")
        parsed = np.array([_finite_number(v, f"limits.{name}[{k}]") for k, v in enumerate(given)])
        bad = np.flatnonzero(parsed <= 0)
        if bad.size:
            raise InvalidRequest(f"limits.{name}[{bad[0]}]", f"must be positive, got {parsed[bad[0]]:g}")
        values[name] = parsed
    return JointLimits(
        position_lower=defaults.position_lower,
        position_upper=defaults.position_upper,
        **values,
    )


def _finite_number(value: object, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidRequest(field, f"must be a number, got {type(value).__name__}")
    number = float(value)
    if not np.isfinite(number):
        raise InvalidRequest(field, f"must be finite, got {number}")
    return number
