"""Plan requests drawn from realistic path lengths: random-walk joint waypoints inside a robot's limits.

Path lengths run from 6 to 24 waypoints with 12 the most common (a triangular distribution, mode 12),
unless a fixed length is asked for. Each path is a random walk in joint space: a start drawn inside the
position limits, then steps of a few tenths of a radian per joint, reflected back inside the bounds, so
consecutive waypoints are distinct and reachable. Continuous joints (infinite bounds) walk inside [-π, π].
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


def random_walk(
    rng: np.random.Generator,
    lower: np.ndarray,
    upper: np.ndarray,
    count: int,
    *,
    step_rad: float = 0.35,
    margin_rad: float = 0.05,
) -> np.ndarray:
    """(count, K) waypoints [rad]: a random walk inside [lower + margin, upper - margin], K = len(lower).

    Infinite bounds (continuous joints) are replaced by ±π. Each step adds N(0, step_rad²) per joint,
    reflected at the bounds; a step shorter than step_rad / 4 in norm is redrawn so no two consecutive
    waypoints coincide.
    """
    lo = np.where(np.isfinite(lower), lower, -np.pi) + margin_rad
    hi = np.where(np.isfinite(upper), upper, np.pi) - margin_rad
    if np.any(hi <= lo):
        raise ValueError("position range narrower than the margin")
    points = np.empty((count, lo.size))
    points[0] = rng.uniform(lo, hi)
    for i in range(1, count):
        while True:
            step = rng.normal(0.0, step_rad, lo.size)
            if np.linalg.norm(step) >= step_rad / 4:
                break
        points[i] = _reflect(points[i - 1] + step, lo, hi)
    return points


def _reflect(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = hi - lo
    folded = np.mod(x - lo, 2 * span)
    return lo + np.where(folded > span, 2 * span - folded, folded)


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
    from trajplan.core.robot import load_profile

    limits = load_profile(robot).limits
    rng = np.random.default_rng(seed)
    requests = []
    lengths = (
        rng.integers(length_range[0], length_range[1] + 1, size=count)
        if length_range is not None and waypoints is None
        else draw_lengths(rng, count, waypoints)
    )
    for length in lengths:
        path = random_walk(rng, limits.position_lower, limits.position_upper, int(length))
        requests.append({"robot": robot, "waypoints": np.round(path, 6).tolist()})
    return requests
