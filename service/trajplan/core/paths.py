"""Synthetic joint-space paths: a seeded random walk inside a robot's position limits (numpy only: no torch, no
solver). The project's one such generator; realistic tool paths through a workspace are drawn by the dataset
generation, which needs inverse kinematics."""

from __future__ import annotations

import numpy as np

from trajplan.core.robot import RobotProfile

STEP_RAD = 0.35
MARGIN_RAD = 0.05


def random_walk(
    profile: RobotProfile,
    n_waypoints: int,
    rng: np.random.Generator,
    *,
    step_rad: float = STEP_RAD,
    margin_rad: float = MARGIN_RAD,
    continuous_rad: float = np.pi,
) -> np.ndarray:
    """Waypoints (n_waypoints, K) [rad]: a random walk inside [lower + margin_rad, upper − margin_rad] of the
    profile's position limits; continuous joints (infinite bounds) walk inside ±continuous_rad instead.

    The start is uniform in that box. Each step adds N(0, step_rad²) [rad] per joint, reflected at the bounds; a
    step shorter than step_rad / 4 in norm is redrawn, so no two consecutive waypoints coincide. Raises ValueError
    when a position range is narrower than twice the margin.
    """
    bounded = profile.limits.bounded
    lo = np.where(bounded, profile.limits.position_lower, -continuous_rad) + margin_rad
    hi = np.where(bounded, profile.limits.position_upper, continuous_rad) - margin_rad
    if np.any(hi <= lo):
        raise ValueError("position range narrower than the margin")
    points = np.empty((n_waypoints, lo.size))
    points[0] = rng.uniform(lo, hi)
    for i in range(1, n_waypoints):
        while True:
            step = rng.normal(0.0, step_rad, lo.size)
            if np.linalg.norm(step) >= step_rad / 4:
                break
        points[i] = _reflect(points[i - 1] + step, lo, hi)
    return points


def _reflect(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """x (K,) folded back into [lo, hi] per joint, as a mirror at each bound."""
    span = hi - lo
    folded = np.mod(x - lo, 2 * span)
    return lo + np.where(folded > span, 2 * span - folded, folded)
