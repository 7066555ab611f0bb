"""Bad input gets an error naming the field and the reason."""

from __future__ import annotations

import math

import pytest
from trajplan.api.schemas import parse_request
from trajplan.errors import InvalidRequest

GOOD = [[0.0] * 6, [0.5, 0.2, -0.3, 1.0, 0.1, 2.0]]


def problem_error(body: dict) -> InvalidRequest:
    with pytest.raises(InvalidRequest) as info:
        parse_request(body).to_problem()
    return info.value


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"waypoints": [[0.0] * 6, [math.nan] + [0.0] * 5]}, "waypoints[1][0]", "finite"),
        ({"waypoints": [[0.0] * 6, [0.0] * 5 + [math.inf]]}, "waypoints[1][5]", "finite"),
        ({"waypoints": [[0.0] * 6, [0.0] * 7]}, "waypoints[1]", "7 joint values"),
        ({"waypoints": [[0.0] * 6, [0.0] * 6, [0.0] * 3]}, "waypoints[2]", "3 joint values"),
        ({"waypoints": [[0.0] * 6]}, "waypoints", "at least 2"),
        ({"waypoints": []}, "waypoints", "at least 2"),
        ({"waypoints": [[0.0] * 6, [0.0, 2.3, 0.0, 0.0, 0.0, 0.0]]}, "waypoints[1][1]", "outside"),
        ({"waypoints": [[0.0, 0.0, -2.6, 0.0, 0.0, 0.0], [0.0] * 6]}, "waypoints[0][2]", "outside"),
        ({"waypoints": GOOD, "limits": {"velocity": [1, 1, 0, 1, 1, 1]}}, "limits.velocity[2]", "positive"),
        ({"waypoints": GOOD, "limits": {"jerk": [1, 1, 1, 1, 1, -5]}}, "limits.jerk[5]", "positive"),
        ({"waypoints": GOOD, "limits": {"acceleration": [1, 1]}}, "limits.acceleration", "6 positive"),
        ({"waypoints": GOOD, "jerk_weight": 1.0}, "jerk_weight", "no minimiser"),
        ({"waypoints": GOOD, "jerk_weight": 1.5}, "jerk_weight", "[0, 1)"),
        ({"waypoints": GOOD, "jerk_weight": -0.1}, "jerk_weight", "[0, 1)"),
        ({"waypoints": GOOD, "jerk_weight": math.nan}, "jerk_weight", "finite"),
        ({"waypoints": GOOD, "robot": "ur5"}, "robot", "unknown robot"),
        ({}, "waypoints", "or tool poses"),  # waypoints or poses: checked with the problem, not by the schema
    ],
)
def test_bad_values_name_the_field(body: dict, field: str, words: str) -> None:
    error = problem_error(body)
    assert error.field == field
    assert words in error.reason


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"waypoints": [[0.0] * 6, ["a"] + [0.0] * 5]}, "waypoints[1][0]"),
        ({"waypoints": [[0.0] * 6, [True] + [0.0] * 5]}, "waypoints[1][0]"),
        ({"waypoints": "many"}, "waypoints"),
        ({"waypoints": [[0.0] * 6, 3]}, "waypoints[1]"),
        ({"waypoints": GOOD, "jerk_weight": "0.5"}, "jerk_weight"),
        ({"waypoints": GOOD, "limits": {"velocity": ["fast"] * 6}}, "limits.velocity[0]"),
        ({"waypoints": GOOD, "limits": {"torque": [1] * 6}}, "limits.torque"),
        ({"waypoints": GOOD, "warm_start": "magic"}, "warm_start"),
        ({"waypoints": GOOD, "sample_rate_hz": 0}, "sample_rate_hz"),
    ],
)
def test_non_numbers_and_shapes_name_the_field(body: dict, field: str) -> None:
    with pytest.raises(InvalidRequest) as info:
        parse_request(body)
    assert info.value.field == field


def test_request_must_be_an_object() -> None:
    with pytest.raises(InvalidRequest) as info:
        parse_request([1, 2])
    assert info.value.field == "body"


def test_integers_are_numbers() -> None:
    problem = parse_request({"waypoints": [[0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1]], "jerk_weight": 0}).to_problem()
    assert problem.waypoints.dtype == float and problem.jerk_weight == 0.0


@pytest.mark.parametrize(
    ("waypoints", "field", "words"),
    [
        ([[0.0, 1], [2, True]], "waypoints[1][1]", "got bool"),
        ([[0.0, 1], [2, "3"]], "waypoints[1][1]", "got str"),
        ([[0.0, math.inf], [2, 3]], "waypoints[0][1]", "finite"),
        ([[0.0, 1], [10**400, 3]], "waypoints[1][0]", "beyond the float range"),
    ],
)
def test_core_waypoint_values_name_the_field(waypoints: list, field: str, words: str) -> None:
    # the core's own parsing (a program using trajplan.core, not the REST or gRPC schema): one conversion for plain
    # numbers, value by value otherwise, so a bad value is named
    from trajplan.core.problem import _waypoint_array

    with pytest.raises(InvalidRequest) as info:
        _waypoint_array(waypoints, 2, 10)
    assert info.value.field == field and words in str(info.value)


def test_core_waypoints_of_any_number_type_parse_alike() -> None:
    import numpy as np
    from trajplan.core.problem import _waypoint_array

    plain = _waypoint_array([[0, 1.5], [2, -3.25]], 2, 10)
    typed = _waypoint_array([[np.int64(0), np.float32(1.5)], [np.float64(2), -3.25]], 2, 10)
    assert plain.dtype == typed.dtype == np.float64 and np.array_equal(plain, typed)
    assert np.array_equal(plain, [[0.0, 1.5], [2.0, -3.25]])
