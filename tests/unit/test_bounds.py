"""The up-front bounds of a plan request (issue 11): joint values, limit overrides, waypoint count and samples, each
refused with the field and the bound named; and the settings that configure them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from scipy.interpolate import BSpline
from trajplan.config import Settings
from trajplan.core.feasibility import sample
from trajplan.core.problem import (
    DEFAULT_MAX_SAMPLES,
    DEFAULT_MAX_WAYPOINTS,
    MAX_ABS_POSITION,
    PlanProblem,
    check_sample_count,
    sample_count,
)
from trajplan.core.robot import load_profile
from trajplan.errors import InvalidRequest

PROFILE = load_profile("kinova_gen3_6dof")
LIMITS = PROFILE.limits
ZERO = [0.0] * 6


def refusal(waypoints: list[list[float]], limits: dict | None = None, **kwargs: int) -> InvalidRequest:
    with pytest.raises(InvalidRequest) as info:
        PlanProblem.create(PROFILE, waypoints, 0.5, limits, **kwargs)
    return info.value


def test_continuous_joints_are_bounded_at_1000_rad() -> None:
    continuous = [k for k in range(6) if not LIMITS.bounded[k]]
    assert continuous == [0, 3, 5]
    edge = [MAX_ABS_POSITION if k in continuous else 0.0 for k in range(6)]
    PlanProblem.create(PROFILE, [ZERO, edge, [-v for v in edge]])
    error = refusal([ZERO, [0, 0, 0, 0, 0, 1000.001]])
    assert error.field == "waypoints[1][5]" and "±1000 rad" in error.reason


def test_bounded_joints_keep_their_position_limit_message() -> None:
    error = refusal([ZERO, [0, 1e300, 0, 0, 0, 0]])
    assert error.field == "waypoints[1][1]" and "position limits [-2.24, 2.24]" in error.reason


@pytest.mark.parametrize("name", ["velocity", "acceleration", "jerk"])
def test_limit_overrides_within_1e_3_to_1e4_of_the_profile(name: str) -> None:
    own = getattr(LIMITS, name)
    for factor in (1e-3, 1.0, 1e4):
        problem = PlanProblem.create(PROFILE, [ZERO, [0.1] * 6], 0.5, {name: list(factor * own)})
        np.testing.assert_array_equal(getattr(problem.limits, name), factor * own)
    for factor, joint in ((0.999e-3, 2), (1.001e4, 4)):
        values = list(own)
        values[joint] = factor * own[joint]
        error = refusal([ZERO, [0.1] * 6], {name: values})
        assert error.field == f"limits.{name}[{joint}]"
        assert f"0.001 to 10000 times the robot's own {name} limit ({own[joint]:g} rad/s" in error.reason


def test_waypoint_count_is_bounded() -> None:
    rows = [[0.001 * i] * 6 for i in range(DEFAULT_MAX_WAYPOINTS + 1)]
    assert PlanProblem.create(PROFILE, rows[:-1]).n_waypoints == DEFAULT_MAX_WAYPOINTS
    error = refusal(rows)
    assert error.field == "waypoints" and "at most 1000 waypoints, got 1001" in error.reason
    assert "at most 5 waypoints" in refusal(rows[:6], max_waypoints=5).reason


def test_min_duration_is_the_slowest_joint_of_each_interval() -> None:
    velocity = LIMITS.velocity
    problem = PlanProblem.create(PROFILE, [ZERO, [2 * velocity[0], 0, 0, velocity[3], 0, 0], [0, 0, 0, 0, 0, 0]])
    assert problem.min_duration == pytest.approx(2.0 + 2.0)


def test_the_sample_budget_is_refused_up_front_and_names_the_cap() -> None:
    problem = PlanProblem.create(PROFILE, [ZERO, [186.0, 0, 0, 0, 0, 0]])
    problem.check_sample_budget(1000.0, DEFAULT_MAX_SAMPLES)  # ≥ 133 s × 1 kHz × 6 joints: 0.8 M values
    with pytest.raises(InvalidRequest) as info:
        problem.check_sample_budget(10_000.0, DEFAULT_MAX_SAMPLES)
    assert info.value.field == "sample_rate_hz"
    assert "at least 133.209 s" in info.value.reason and "maximum of 2,000,000" in info.value.reason


@settings(max_examples=100, deadline=None)
@given(st.floats(1e-3, 2.0), st.floats(0.5, 5000.0), st.integers(1, 7))
def test_sample_count_bounds_the_samples_made(duration: float, rate: float, dof: int) -> None:
    knots = np.concatenate([np.zeros(6), np.full(6, duration)])
    made = sample(BSpline(knots, np.zeros((6, dof)), 5), rate)
    values = len(made["t"]) * dof
    assert values <= sample_count(duration, rate, dof) <= values + 2 * dof
    check_sample_count(duration, rate, dof, sample_count(duration, rate, dof))
    with pytest.raises(InvalidRequest):
        check_sample_count(duration, rate, dof, sample_count(duration, rate, dof) - 1)


def test_settings_defaults_are_the_core_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("TRAJPLAN_MAX_WAYPOINTS", "TRAJPLAN_MAX_SAMPLES", "TRAJPLAN_MAX_TIMEOUT_MS"):
        monkeypatch.delenv(name, raising=False)
    defaults = Settings()
    assert defaults.max_waypoints == DEFAULT_MAX_WAYPOINTS and defaults.max_samples == DEFAULT_MAX_SAMPLES
    assert defaults.max_timeout_ms == 60_000 and defaults.http_header_timeout_s == 10


@pytest.mark.parametrize(
    "overrides",
    [
        {"default_timeout_ms": 70_000, "max_timeout_ms": 60_000},
        {"max_samples": 10},
        {"max_waypoints": 1},
        {"robots_dir": "/no/such/folder"},
        {"http_header_timeout_s": 0},
        {"http_max_connections": 0},
    ],
)
def test_unsafe_bounds_are_refused_at_start(overrides: dict) -> None:
    with pytest.raises(ValidationError):
        Settings(**overrides)
