"""The Pareto front's pure parts: the weights a front request may carry and the non-dominated selection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from trajplan.api.schemas import parse_front_request
from trajplan.core.front import MAX_WEIGHTS, check_jerk_weights, dominates, front_response, non_dominated
from trajplan.errors import InvalidRequest

PATH = {"waypoints": [[0.0] * 6, [0.5, 0.4, -0.3, 0.2, 0.1, 0.6]]}


@pytest.mark.parametrize(
    ("weights", "field", "words"),
    [
        ([0.5], "jerk_weights", "needs 2 to 32 weights, got 1"),
        ([0.01 * i for i in range(MAX_WEIGHTS + 1)], "jerk_weights", "got 33"),
        ([0.2, 1.0], "jerk_weights[1]", "1 has no minimiser"),
        ([0.2, -0.1, 0.3], "jerk_weights[1]", "must be in [0, 1)"),
        ([0.2, 0.3, math.nan], "jerk_weights[2]", "must be finite"),
        ([0.2, 0.3, 0.2], "jerk_weights[2]", "repeats jerk_weights[0]"),
    ],
)
def test_bad_weights_are_refused_by_index(weights: list[float], field: str, words: str) -> None:
    with pytest.raises(InvalidRequest) as caught:
        check_jerk_weights(weights)
    assert caught.value.field == field and words in caught.value.reason, caught.value


def test_a_server_may_allow_fewer_weights() -> None:
    assert check_jerk_weights([0.0, 0.5, 0.9], max_count=3) == [0.0, 0.5, 0.9]
    with pytest.raises(InvalidRequest, match="needs 2 to 3 weights, got 4"):
        check_jerk_weights([0.0, 0.3, 0.5, 0.9], max_count=3)


def test_non_dominated_on_a_small_case() -> None:
    points = [(3.0, 1.0), (1.0, 5.0), (2.0, 2.0), (2.5, 2.5), (1.0, 5.0), (4.0, 1.0)]
    # (2.5, 2.5) is dominated by (2, 2), (4, 1) by (3, 1); the repeated (1, 5) is kept twice, by index
    assert non_dominated(points) == [1, 4, 2, 0]
    assert dominates((1.0, 1.0), (1.0, 2.0)) and not dominates((1.0, 2.0), (1.0, 2.0))


def test_non_dominated_on_random_points_is_exactly_the_undominated_set() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        points = [tuple(p) for p in rng.integers(0, 6, (int(rng.integers(1, 33)), 2)).astype(float).tolist()]
        kept = non_dominated(points)
        assert all(not dominates(q, points[i]) for i in kept for q in points)
        assert all(any(dominates(points[i], points[j]) for i in kept) for j in set(range(len(points))) - set(kept))
        durations = [points[i][0] for i in kept]
        assert durations == sorted(durations)
        jerks = [points[i][1] for i in kept]
        assert jerks == sorted(jerks, reverse=True)


def test_front_response_keeps_the_plans_and_their_order() -> None:
    plans = [{"duration": 2.0, "jerk": 3.0}, {"duration": 1.0, "jerk": 4.0}, {"duration": 2.5, "jerk": 3.5}]
    response = front_response([0.5, 0.1, 0.3], plans)
    assert response["plans"] == plans
    assert response["front"] == [
        {"jerk_weight": 0.1, "duration": 1.0, "jerk": 4.0}, {"jerk_weight": 0.5, "duration": 2.0, "jerk": 3.0}
    ]
    with pytest.raises(ValueError, match="2 plans for 3 weights"):
        front_response([0.5, 0.1, 0.3], plans[:2])


def test_the_front_request_carries_every_plan_field_but_refuses_jerk_weight() -> None:
    request = parse_front_request(PATH | {"jerk_weights": [0.2, 0.7], "refine": False, "knots_per_interval": 2,
                                          "limits": {"velocity": [1.0] * 6}})
    problems = request.to_problems()
    assert [p.jerk_weight for p in problems] == [0.2, 0.7]
    assert all(np.array_equal(p.waypoints, problems[0].waypoints) for p in problems)
    assert np.all(problems[1].limits.velocity == 1.0)
    single = request.plan_request(0.7)
    assert single.jerk_weight == 0.7 and single.refine is False and single.knots_per_interval == 2
    alone = single.to_problem()
    assert alone.jerk_weight == 0.7 and np.array_equal(alone.waypoints, problems[1].waypoints)
    assert np.array_equal(alone.limits.velocity, problems[1].limits.velocity)
    with pytest.raises(InvalidRequest) as caught:
        parse_front_request(PATH | {"jerk_weight": 0.5, "jerk_weights": [0.2, 0.7]})
    assert caught.value.field == "jerk_weight" and "jerk_weights" in caught.value.reason
    with pytest.raises(InvalidRequest) as missing:
        parse_front_request(PATH)
    assert missing.value.field == "jerk_weights"
    with pytest.raises(InvalidRequest) as not_number:
        parse_front_request(PATH | {"jerk_weights": [0.2, "0.7"]})
    assert not_number.value.field == "jerk_weights[1]"
