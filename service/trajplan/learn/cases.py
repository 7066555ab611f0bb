"""Seeded synthetic joint-space paths for tests and benchmarks."""

from __future__ import annotations

import numpy as np

from trajplan.core.robot import RobotProfile


def random_walk(profile: RobotProfile, n_waypoints: int, rng: np.random.Generator, step: float = 0.4) -> np.ndarray:
    """Waypoints (I, K) [rad]: a Gaussian random walk (σ = `step` rad per joint and step) kept 0.05 rad inside
    the revolute limits; continuous joints start in [−1.5, 1.5] and wander freely within ±10 rad."""
    lower = np.where(profile.limits.bounded, profile.limits.position_lower + 0.05, -10.0)
    upper = np.where(profile.limits.bounded, profile.limits.position_upper - 0.05, 10.0)
    points = [rng.uniform(np.maximum(lower, -1.5), np.minimum(upper, 1.5))]
    for _ in range(n_waypoints - 1):
        points.append(np.clip(points[-1] + rng.normal(0.0, step, profile.dof), lower, upper))
    return np.array(points)
