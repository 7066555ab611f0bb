"""The load test's workload: plan requests drawn from realistic path lengths, each path the project's random walk
in joint space (`trajplan.core.paths.random_walk`: a start inside the position limits, steps of a few tenths of a
radian per joint reflected back inside the bounds, so consecutive waypoints are distinct and reachable;
continuous joints walk inside [-π, π]).

Path lengths run from 6 to 24 waypoints with 12 the most common (a triangular distribution, mode 12),
unless a fixed length is asked for.
"""

from __future__ import annotations

from typing import Any

import numpy as np

MIN_WAYPOINTS = 6
MAX_WAYPOINTS = 24
MODE_WAYPOINTS = 12


def length_weights(low: int = MIN_WAYPOINTS, mode: int = MODE_WAYPOINTS, high: int = MAX_WAYPOINTS) -> np.ndarray:
    """Probabilities (high - low + 1,) of each path length low..high: triangular, peaking at `mode`."""
    if not low <= mode <= high:
        raise ValueError(f"need low <= mode <= high, got {low}, {mode}, {high}")
    lengths = np.arange(low, high + 1)
    rise = (lengths - low + 1) / (mode - low + 1)
    fall = (high - lengths + 1) / (high - mode + 1)
    weights = np.where(lengths <= mode, rise, fall)
    return weights / weights.sum()


def draw_lengths(rng: np.random.Generator, count: int, fixed: int | None = None) -> np.ndarray:
    """(count,) path lengths: `fixed` for every case when given, else drawn from `length_weights()`."""
    if fixed is not None:
        if fixed < 2:
            raise ValueError(f"a path needs at least 2 waypoints, got {fixed}")
        return np.full(count, fixed, dtype=int)
    lengths = np.arange(MIN_WAYPOINTS, MAX_WAYPOINTS + 1)
    return rng.choice(lengths, size=count, p=length_weights())


def make_requests(
    count: int,
    *,
    seed: int = 0,
    waypoints: int | None = None,
    robot: str = "kinova_gen3_6dof",
    length_range: tuple[int, int] | None = None,
) -> list[dict[str, Any]]:
    """`count` plan request bodies (contract field names) for `robot`, seeded, lengths per `draw_lengths` (or
    uniform in `length_range` (low, high) inclusive)."""
    from trajplan.core.paths import random_walk
    from trajplan.core.robot import load_profile

    profile = load_profile(robot)
    rng = np.random.default_rng(seed)
    requests = []
    lengths = (
        rng.integers(length_range[0], length_range[1] + 1, size=count)
        if length_range is not None and waypoints is None
        else draw_lengths(rng, count, waypoints)
    )
    for length in lengths:
        path = random_walk(profile, int(length), rng)
        requests.append({"robot": robot, "waypoints": np.round(path, 6).tolist()})
    return requests
