"""Dense checks of a finished trajectory: the limit ratios reported to users, and fixed-rate samples."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from trajplan.core.problem import PlanProblem
from trajplan.core.robot import JointLimits

SAMPLES_PER_SPAN = 64
LIMIT_KINDS = ("position", "velocity", "acceleration", "jerk")


def dense_grid(times: np.ndarray) -> np.ndarray:
    """Sample instants [s] on [0, T]: SAMPLES_PER_SPAN evenly on every knot span, knots included.

    Each span's derivatives are polynomials of degree ≤ 5, so 64 samples find a span's extremum to within a
    fraction of a per cent; the guarantee itself comes from the Bézier hull the optimiser constrains.
    """
    fractions = np.arange(SAMPLES_PER_SPAN) / SAMPLES_PER_SPAN
    grid = times[:-1, None] + np.diff(times)[:, None] * fractions[None, :]
    return np.concatenate([grid.ravel(), times[-1:]])


def limit_ratios(
    limits: JointLimits, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, jerk: np.ndarray
) -> dict[str, float]:
    """Largest |value| / limit per limit kind over arrays whose last axis is the joint (samples or ordinates).

    Position: |q − centre| / half range over the bounded joints (= |q| / limit for symmetric limits); 0 when no
    joint is bounded.
    """
    ratios = {
        "position": 0.0,
        "velocity": float(np.max(np.abs(velocity) / limits.velocity)),
        "acceleration": float(np.max(np.abs(acceleration) / limits.acceleration)),
        "jerk": float(np.max(np.abs(jerk) / limits.jerk)),
    }
    bounded = limits.bounded
    if bounded.any():
        centre = (limits.position_upper[bounded] + limits.position_lower[bounded]) / 2
        half = (limits.position_upper[bounded] - limits.position_lower[bounded]) / 2
        ratios["position"] = float(np.max(np.abs(position[..., bounded] - centre) / half))
    return ratios


def dense_limit_ratios(problem: PlanProblem, spline: BSpline, times: np.ndarray) -> dict[str, float]:
    """`limit_ratios` of the trajectory sampled on `dense_grid`."""
    grid = dense_grid(times)
    return limit_ratios(problem.limits, *(spline(grid, order) for order in range(4)))


def sample(spline: BSpline, rate_hz: float) -> dict[str, Any]:
    """Samples at `rate_hz` from 0 to T inclusive: t (N,) [s] and position … jerk, each (N, K)."""
    duration = float(spline.t[-1])
    count = int(np.floor(duration * rate_hz + 1e-9)) + 1
    t = np.arange(count) / rate_hz
    if t[-1] < duration:
        t = np.append(t, duration)
    return {
        "t": t.tolist(),
        "position": spline(t).tolist(),
        "velocity": spline(t, 1).tolist(),
        "acceleration": spline(t, 2).tolist(),
        "jerk": spline(t, 3).tolist(),
    }
