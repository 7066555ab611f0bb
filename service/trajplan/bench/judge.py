"""The one evaluator every benchmarked method is judged by: dense samples of its trajectory against the limits.

A method hands over a `Trajectory`: its duration and a function giving q and its derivatives at any instants.
Methods that do not define jerk (or acceleration) analytically are differentiated numerically from the samples,
so a method whose acceleration jumps shows that as a jerk spike: a finding about that method, not a bug.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trajplan.core.feasibility import limit_ratios
from trajplan.core.robot import JointLimits

SAMPLE_RATE_HZ = 1000.0
MIN_SAMPLES = 2000
FEASIBLE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Trajectory:
    """A planned motion. evaluate(t (N,), order) → (N, K) [rad/sᵒʳᵈᵉʳ]; `max_order` the highest analytic order."""

    duration: float
    evaluate: Callable[[np.ndarray, int], np.ndarray]
    max_order: int = 3


@dataclass(frozen=True)
class Judgement:
    """Figures of one trajectory: T [s], J [rad/s³], objective λ·J + (1 − λ)·T, feasibility at all four limits
    (ratio ≤ 1 + 1e-6), the largest |value| / limit per kind, and the largest distance [rad] from any waypoint to
    the trajectory (0 for methods that interpolate; TOTG's blends cut corners)."""

    duration: float
    jerk: float
    objective: float
    feasible: bool
    max_limit_ratio: dict[str, float]
    waypoint_deviation: float


def derivatives(trajectory: Trajectory, t: np.ndarray) -> list[np.ndarray]:
    """[q, q', q'', q'''] at `t`, each (N, K); orders above `max_order` by numerical differentiation."""
    values = [trajectory.evaluate(t, order) for order in range(min(trajectory.max_order, 3) + 1)]
    while len(values) < 4:
        values.append(np.gradient(values[-1], t, axis=0))
    return values


def judge(
    trajectory: Trajectory, waypoints: np.ndarray, limits: JointLimits, jerk_weight: float
) -> Judgement:
    """Sample at ≥ 1 kHz (and ≥ 2000 samples) and measure. waypoints: (I, K) [rad]."""
    duration = float(trajectory.duration)
    count = max(MIN_SAMPLES, int(np.ceil(duration * SAMPLE_RATE_HZ)) + 1)
    t = np.linspace(0.0, duration, count)
    q, v, a, j = derivatives(trajectory, t)
    ratio = limit_ratios(limits, q, v, a, j)
    energy = np.trapezoid(j**2, t, axis=0)
    jerk = float(np.sum(np.sqrt(energy / duration)))
    deviation = max(float(np.min(np.max(np.abs(q - w), axis=1))) for w in waypoints)
    return Judgement(
        duration=duration,
        jerk=jerk,
        objective=jerk_weight * jerk + (1 - jerk_weight) * duration,
        feasible=all(r <= 1 + FEASIBLE_TOLERANCE for r in ratio.values()),
        max_limit_ratio=ratio,
        waypoint_deviation=deviation,
    )
