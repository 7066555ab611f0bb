"""The planning problem: waypoints, limits and the time-jerk weight, validated against a robot profile."""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from trajplan.core.end_states import EndStates, parse_end_states
from trajplan.core.robot import JointLimits, RobotProfile
from trajplan.core.validation import finite_number
from trajplan.errors import InvalidRequest

LIMIT_FIELDS = ("velocity", "acceleration", "jerk")
LIMIT_UNITS = {"velocity": "rad/s", "acceleration": "rad/s²", "jerk": "rad/s³"}

# Bounds that keep every accepted request inside the range where the numerics are exact (probed at their corners:
# every corner plans, interpolating each waypoint to ≤ 1e-15 rad).
MAX_ABS_POSITION = 1000.0  # [rad] on every joint, continuous ones included (≈ 159 turns)
LIMIT_RATIO_RANGE = (1e-3, 1e4)  # a limit override must lie within these multiples of the profile's own limit
DEFAULT_MAX_WAYPOINTS = 1000
DEFAULT_MAX_SAMPLES = 2_000_000  # sample values (duration × rate × joints) in one response


@dataclass(frozen=True)
class PlanProblem:
    """A validated planning problem. Picklable (numpy only), so it can travel to a worker process.

    waypoints: (I, K) joint angles [rad], I ≥ 2; limits: per-joint limits in force for this request;
    jerk_weight: λ ∈ [0, 1) in the objective λ·J + (1 − λ)·T; end_states: the states at the first and last
    waypoint, None for at rest at both.
    """

    robot: str
    waypoints: np.ndarray
    limits: JointLimits
    jerk_weight: float
    end_states: EndStates | None = None

    @property
    def at_rest(self) -> bool:
        """Whether the trajectory starts and ends at rest (then every time law can be scaled uniformly)."""
        return self.end_states is None or self.end_states.at_rest

    @property
    def states(self) -> EndStates:
        """The end states, zeros when at rest."""
        return self.end_states if self.end_states is not None else EndStates.rest(self.dof)

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def dof(self) -> int:
        return int(self.waypoints.shape[1])

    @property
    def min_duration(self) -> float:
        """A lower bound on any trajectory's duration [s]: each interval takes at least its largest
        |Δq| / velocity limit (valid whatever the start and end states)."""
        steps = np.abs(np.diff(self.waypoints, axis=0)) / self.limits.velocity
        return float(np.sum(np.max(steps, axis=1)))

    def check_sample_budget(self, rate_hz: float, max_samples: int) -> None:
        """Refuse `rate_hz` up front when even the shortest possible trajectory (`min_duration`) would give
        more than `max_samples` sample values. Raises InvalidRequest("sample_rate_hz", …)."""
        check_sample_count(self.min_duration, rate_hz, self.dof, max_samples, lower_bound=True)

    @classmethod
    def create(
        cls,
        profile: RobotProfile,
        waypoints: Sequence[Sequence[float]] | np.ndarray,
        jerk_weight: float = 0.5,
        limit_overrides: Mapping[str, Sequence[float] | None] | None = None,
        *,
        start_state: Mapping[str, Sequence[float] | None] | None = None,
        end_state: Mapping[str, Sequence[float] | None] | None = None,
        max_waypoints: int = DEFAULT_MAX_WAYPOINTS,
    ) -> PlanProblem:
        """Validate raw request values against `profile` and the bounds above (at most `max_waypoints`
        waypoints). start_state / end_state: {"velocity": K values, "acceleration": K values}, each part
        optional (absent: 0). Raises InvalidRequest naming the field and the bound."""
        array = _waypoint_array(waypoints, profile.dof, max_waypoints)
        weight = check_jerk_weight(jerk_weight)
        limits = _limits(profile.limits, limit_overrides or {}, profile.dof)
        _check_positions(array, limits, profile.joint_names)
        states = None
        if start_state is not None or end_state is not None:
            states = parse_end_states(array, limits, start_state or {}, end_state or {}, profile.joint_names)
        return cls(robot=profile.name, waypoints=array, limits=limits, jerk_weight=weight, end_states=states)


def sample_count(duration_s: float, rate_hz: float, dof: int) -> int:
    """Sample values per series of a `duration_s` trajectory sampled at `rate_hz`: (⌊T·rate⌋ + 2) × K at most."""
    return (int(np.floor(duration_s * rate_hz)) + 2) * dof


def check_sample_count(
    duration_s: float, rate_hz: float, dof: int, max_samples: int, *, lower_bound: bool = False
) -> None:
    """Raise InvalidRequest("sample_rate_hz", …) naming the cap when samples of a `duration_s` [s] trajectory at
    `rate_hz` [Hz] would exceed `max_samples` values (duration × rate × joints); `lower_bound`: the duration is
    the shortest possible one, the request is refused before planning."""
    count = sample_count(duration_s, rate_hz, dof)
    if count <= max_samples:
        return
    what = "a trajectory of at least" if lower_bound else "the planned"
    raise InvalidRequest(
        "sample_rate_hz",
        f"{rate_hz:g} Hz over {what} {duration_s:.6g} s with {dof} joints gives {count:,} sample values, over "
        f"the server's maximum of {max_samples:,} (duration × rate × joints); lower the rate or leave it out",
    )


def _check_positions(array: np.ndarray, limits: JointLimits, joint_names: Sequence[str]) -> None:
    """Bounded joints within their position limits; every joint within ±MAX_ABS_POSITION rad."""
    lower, upper = limits.position_lower, limits.position_upper
    outside = (array < lower) | (array > upper)
    if outside.any():
        i, k = map(int, np.argwhere(outside)[0])
        raise InvalidRequest(
            f"waypoints[{i}][{k}]",
            f"{array[i, k]:.6g} rad is outside joint {joint_names[k]}'s position limits "
            f"[{lower[k]:.6g}, {upper[k]:.6g}]",
        )
    beyond = np.abs(array) > MAX_ABS_POSITION
    if beyond.any():
        i, k = map(int, np.argwhere(beyond)[0])
        raise InvalidRequest(
            f"waypoints[{i}][{k}]",
            f"{array[i, k]:.6g} rad on joint {joint_names[k]} is beyond the bound of ±{MAX_ABS_POSITION:g} rad "
            "on every joint value",
        )


def _waypoint_array(
    waypoints: Sequence[Sequence[float]] | np.ndarray, dof: int, max_waypoints: int
) -> np.ndarray:
    if isinstance(waypoints, np.ndarray):
        rows: list = list(waypoints)
    elif isinstance(waypoints, (list, tuple)):
        rows = list(waypoints)
    else:
        raise InvalidRequest("waypoints", "must be a list of waypoints, each a list of joint values")
    if len(rows) < 2:
        raise InvalidRequest("waypoints", f"needs at least 2 waypoints, got {len(rows)}")
    if len(rows) > max_waypoints:
        raise InvalidRequest("waypoints", f"at most {max_waypoints} waypoints, got {len(rows)}")
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple, np.ndarray)):
            raise InvalidRequest(f"waypoints[{i}]", "must be a list of joint values")
        if len(row) != dof:
            raise InvalidRequest(f"waypoints[{i}]", f"has {len(row)} joint values, the robot has {dof} joints")
    # The common case, plain finite floats and ints, in one conversion; anything else value by value, so that the
    # error names the first bad value's field.
    if all(type(value) is float or type(value) is int for row in rows for value in row):
        with contextlib.suppress(OverflowError):
            array = np.array(rows, dtype=float)
            if np.all(np.isfinite(array)):
                return array
    array = np.empty((len(rows), dof))
    for i, row in enumerate(rows):
        for k, value in enumerate(row):
            array[i, k] = finite_number(value, f"waypoints[{i}][{k}]")
    return array


def check_jerk_weight(value: object, field: str = "jerk_weight") -> float:
    """λ ∈ [0, 1) as a float. Raises InvalidRequest naming `field` (also a front's `jerk_weights[i]`)."""
    weight = finite_number(value, field)
    if not 0.0 <= weight < 1.0:
        reason = "must be in [0, 1)"
        if weight == 1.0:
            reason += "; 1 has no minimiser (jerk → 0 as duration → ∞)"
        raise InvalidRequest(field, f"{reason}, got {weight:g}")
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
        parsed = np.array([finite_number(v, f"limits.{name}[{k}]") for k, v in enumerate(given)])
        bad = np.flatnonzero(parsed <= 0)
        if bad.size:
            raise InvalidRequest(f"limits.{name}[{bad[0]}]", f"must be positive, got {parsed[bad[0]]:g}")
        _check_limit_ratio(name, parsed, getattr(defaults, name))
        values[name] = parsed
    return JointLimits(
        position_lower=defaults.position_lower,
        position_upper=defaults.position_upper,
        **values,
    )


def _check_limit_ratio(name: str, given: np.ndarray, profile: np.ndarray) -> None:
    """Each override within LIMIT_RATIO_RANGE × the profile's own limit of that joint."""
    low, high = LIMIT_RATIO_RANGE
    outside = np.flatnonzero((given < low * profile) | (given > high * profile))
    if outside.size:
        k = int(outside[0])
        unit = LIMIT_UNITS[name]
        raise InvalidRequest(
            f"limits.{name}[{k}]",
            f"{given[k]:g} {unit} is outside [{low * profile[k]:.6g}, {high * profile[k]:.6g}] {unit}: an override "
            f"must lie within {low:g} to {high:g} times the robot's own {name} limit ({profile[k]:g} {unit})",
        )
