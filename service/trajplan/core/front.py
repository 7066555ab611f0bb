"""The time-jerk Pareto front of one path: the jerk weights a front request may carry, and the non-dominated
(duration, jerk) points among the plans made for them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from trajplan.core.problem import check_jerk_weight
from trajplan.errors import InvalidRequest

MIN_WEIGHTS = 2
MAX_WEIGHTS = 32
FIELD = "jerk_weights"


def check_jerk_weights(values: Sequence[float], max_count: int = MAX_WEIGHTS) -> list[float]:
    """The weights of a front request, each λ ∈ [0, 1) and no two equal, MIN_WEIGHTS to `max_count` of them.

    Raises InvalidRequest naming `jerk_weights` (the list's length) or `jerk_weights[i]` (a bad or repeated value).
    """
    if not MIN_WEIGHTS <= len(values) <= max_count:
        raise InvalidRequest(FIELD, f"needs {MIN_WEIGHTS} to {max_count} weights, got {len(values)}")
    weights = [check_jerk_weight(value, f"{FIELD}[{i}]") for i, value in enumerate(values)]
    first_at: dict[float, int] = {}
    for i, weight in enumerate(weights):
        if weight in first_at:
            repeated = f"{FIELD}[{first_at[weight]}]"
            raise InvalidRequest(f"{FIELD}[{i}]", f"{weight:g} repeats {repeated}; give each weight once")
        first_at[weight] = i
    return weights


def dominates(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """(duration, jerk) `a` is no worse than `b` in both and better in one."""
    return a[0] <= b[0] and a[1] <= b[1] and a != b


def non_dominated(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the (duration [s], jerk) points no other point dominates, ordered by duration (shortest first;
    so jerk falls along the list), ties by jerk, then by index. Equal points are all kept. O(n²) for n ≤ 32."""
    keep = [i for i, p in enumerate(points) if not any(dominates(q, p) for q in points)]
    return sorted(keep, key=lambda i: (points[i][0], points[i][1], i))


def front_response(weights: Sequence[float], plans: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The front response: `plans` (one plan response per weight, the weights' order) and `front`, the
    non-dominated `{"jerk_weight", "duration" [s], "jerk"}` points among them, shortest duration first."""
    if len(weights) != len(plans):
        raise ValueError(f"{len(plans)} plans for {len(weights)} weights")
    points = [(float(p["duration"]), float(p["jerk"])) for p in plans]
    if not all(math.isfinite(d) and math.isfinite(j) for d, j in points):
        raise ValueError("a plan's duration or jerk is not finite")
    front = [{"jerk_weight": weights[i], "duration": points[i][0], "jerk": points[i][1]} for i in non_dominated(points)]
    return {"plans": list(plans), "front": front}
