"""Start and end states other than rest: their validation against the limits (replanning from motion).

A state (v, a) at a waypoint is accepted when it lies within the velocity and acceleration limits and the limits
can still be kept from it: the velocity reached while the acceleration is brought to zero at the jerk limit stays
within the velocity limit, and the shortest jerk-limited stop does not carry a bounded joint past its position
limit. The end state is checked the same way backwards in time (a state reached at the last waypoint must have
been approached from inside the limits). These are necessary conditions of the true jerk-limited motion; the
planner's Bézier-hull constraints are stricter, so a state close to them may still end as infeasible.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from trajplan.core.robot import JointLimits
from trajplan.core.validation import finite_number
from trajplan.errors import InvalidRequest

STATE_FIELDS = ("start_state", "end_state")  # the request fields
STATE_PARTS = ("velocity", "acceleration")


@dataclass(frozen=True)
class EndStates:
    """The trajectory's velocity [rad/s] and acceleration [rad/s²] at its first and last waypoint, (K,) each."""

    start_velocity: np.ndarray
    start_acceleration: np.ndarray
    end_velocity: np.ndarray
    end_acceleration: np.ndarray

    @classmethod
    def rest(cls, dof: int) -> EndStates:
        zeros = np.zeros(dof)
        return cls(zeros, zeros, zeros, zeros)

    @property
    def at_rest(self) -> bool:
        parts = (self.start_velocity, self.start_acceleration, self.end_velocity, self.end_acceleration)
        return not any(np.any(part) for part in parts)


def parse_end_states(
    waypoints: np.ndarray,
    limits: JointLimits,
    start_state: Mapping[str, Sequence[float] | None],
    end_state: Mapping[str, Sequence[float] | None],
    joint_names: Sequence[str],
) -> EndStates:
    """Validate the request's `start_state` and `end_state` ({"velocity", "acceleration"}: K numbers each,
    absent: 0) at `waypoints` (I, K) [rad]. Raises InvalidRequest naming the field, e.g.
    "start_state.velocity[2]"."""
    dof = waypoints.shape[1]
    start_v, start_a = (_state_part(start_state, "start_state", part, dof) for part in STATE_PARTS)
    end_v, end_a = (_state_part(end_state, "end_state", part, dof) for part in STATE_PARTS)
    # Backwards in time the velocity changes sign and the acceleration keeps it.
    _check_state("start_state", waypoints[0], start_v, start_a, limits, joint_names)
    _check_state("end_state", waypoints[-1], -end_v, end_a, limits, joint_names)
    return EndStates(start_v, start_a, end_v, end_a)


def _state_part(state: Mapping[str, Sequence[float] | None], field: str, part: str, dof: int) -> np.ndarray:
    unknown = set(state) - set(STATE_PARTS)
    if unknown:
        raise InvalidRequest(f"{field}.{sorted(unknown)[0]}", f"unknown part; allowed: {', '.join(STATE_PARTS)}")
    given = state.get(part)
    if given is None:
        return np.zeros(dof)
    if not isinstance(given, (list, tuple, np.ndarray)) or len(given) != dof:
        raise InvalidRequest(f"{field}.{part}", f"must be a list of {dof} numbers, one per joint")
    return np.array([finite_number(value, f"{field}.{part}[{k}]") for k, value in enumerate(given)])


def _check_state(
    field: str,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    limits: JointLimits,
    joint_names: Sequence[str],
) -> None:
    """The checks of the module docstring for a state moving forward in time from `position` (K,) [rad]."""
    for k, name in enumerate(joint_names):
        v, a = float(velocity[k]), float(acceleration[k])
        v_max, a_max, j_max = limits.velocity[k], limits.acceleration[k], limits.jerk[k]
        if abs(v) > v_max:
            raise InvalidRequest(
                f"{field}.velocity[{k}]", f"{abs(v):.6g} rad/s exceeds joint {name}'s velocity limit {v_max:.6g}"
            )
        if abs(a) > a_max:
            raise InvalidRequest(
                f"{field}.acceleration[{k}]",
                f"{abs(a):.6g} rad/s² exceeds joint {name}'s acceleration limit {a_max:.6g}",
            )
        peak = abs(v + a * abs(a) / (2 * j_max))
        if peak > v_max * (1 + 1e-12):
            raise InvalidRequest(
                f"{field}.acceleration[{k}]",
                f"with this acceleration joint {name} reaches {peak:.6g} rad/s before its jerk limit "
                f"({j_max:.6g} rad/s³) can bring the acceleration to zero, over its velocity limit {v_max:.6g}",
            )
        if not limits.bounded[k]:
            continue
        reach = position[k] + stopping_excursion(v, a, a_max, j_max)
        lower, upper = limits.position_lower[k], limits.position_upper[k]
        if not lower <= reach <= upper:
            raise InvalidRequest(
                f"{field}.velocity[{k}]",
                f"joint {name} cannot stop inside its position limits [{lower:.6g}, {upper:.6g}]: the shortest "
                f"stop within the acceleration and jerk limits reaches {reach:.6g} rad",
            )


def stopping_excursion(velocity: float, acceleration: float, a_max: float, j_max: float) -> float:
    """How far [rad] a joint moving at `velocity` [rad/s] with `acceleration` [rad/s²] travels before its velocity
    first reaches zero on the shortest stop with |acceleration| ≤ a_max and |jerk| ≤ j_max (signed)."""
    if velocity < 0 or (velocity == 0 and acceleration < 0):
        return -stopping_excursion(-velocity, -acceleration, a_max, j_max)
    v, a, j = velocity, acceleration, j_max
    if a < 0 and v <= a * a / (2 * j):
        # Raising the acceleration to zero at +j already stops it: the velocity reaches zero on the way.
        t = (-a - np.sqrt(max(a * a - 2 * j * v, 0.0))) / j
        return v * t + a * t**2 / 2 + j * t**3 / 6
    peak = -min(np.sqrt(a * a / 2 + j * v), a_max)  # the deceleration held between the two jerk ramps
    t1 = (a - peak) / j
    t3 = -peak / j
    v1 = v + a * t1 - j * t1**2 / 2
    t2 = max(-(v1 + peak * t3 / 2) / peak, 0.0) if peak < 0 else 0.0
    v2 = v1 + peak * t2
    return (v * t1 + a * t1**2 / 2 - j * t1**3 / 6) + (v1 * t2 + peak * t2**2 / 2) + (
        v2 * t3 + peak * t3**2 / 2 + j * t3**3 / 6
    )
