"""Dense checks of a finished trajectory: the limit ratios reported to users, and fixed-rate samples."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from trajplan.core.problem import PlanProblem
from trajplan.core.robot import JointLimits
from trajplan.core.spline import spline_spans

SAMPLES_PER_SPAN = 64
LIMIT_KINDS = ("position", "velocity", "acceleration", "jerk")


def _bernstein(degree: int) -> np.ndarray:
    """(SAMPLES_PER_SPAN + 1, degree + 1): the Bernstein basis of `degree` at s = j / SAMPLES_PER_SPAN for every j
    from 0 to SAMPLES_PER_SPAN."""
    s = np.arange(SAMPLES_PER_SPAN + 1)[:, None] / SAMPLES_PER_SPAN
    i = np.arange(degree + 1)[None, :]
    return np.array([math.comb(degree, k) for k in range(degree + 1)]) * s**i * (1 - s) ** (degree - i)


# position, velocity, acceleration, jerk: a quintic span's derivatives are Bézier curves of degree 5, 4, 3, 2
_BASES = tuple(_bernstein(degree) for degree in (5, 4, 3, 2))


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
    if limits.bounded.any():
        ratios["position"] = float(np.max(position_ratios(limits, position)))
    return ratios


def position_ratios(limits: JointLimits, position: np.ndarray) -> np.ndarray:
    """|q − centre| / half range of `position` (..., K) [rad] on the bounded joints only: (..., B)."""
    return np.abs(_centred(limits, position))


def _centred(limits: JointLimits, position: np.ndarray) -> np.ndarray:
    """(q − centre) / half range of `position` (..., K) [rad] on the bounded joints only: (..., B), signed."""
    bounded = limits.bounded
    centre = (limits.position_upper[bounded] + limits.position_lower[bounded]) / 2
    half = (limits.position_upper[bounded] - limits.position_lower[bounded]) / 2
    return (position[..., bounded] - centre) / half


def dense_limit_ratios(problem: PlanProblem, spline: BSpline, times: np.ndarray) -> dict[str, float]:
    """`limit_ratios` of the trajectory sampled at SAMPLES_PER_SPAN + 1 evenly spaced instants of every span
    between `times` (its knots [s]), both ends included (`sampled_limit_ratios`)."""
    return sampled_limit_ratios(problem.limits, spline_spans(spline, times))


def sampled_limit_ratios(limits: JointLimits, ordinates: tuple[list[Any], ...]) -> dict[str, float]:
    """`limit_ratios` at SAMPLES_PER_SPAN + 1 evenly spaced instants of every span, both ends included, from the
    spans' Bézier ordinates (`spline.spline_spans`: position, velocity, acceleration, jerk, each a list of
    arrays (S, K)): each sample is one Bernstein sum of the ordinates over their limits (one matrix product per
    kind), the spline itself is not evaluated again. Each span's derivatives are polynomials of degree ≤ 5, so
    64 samples find a span's extremum to within a fraction of a per cent; the guarantee itself comes from the
    Bézier hull the optimiser constrains."""
    position, velocity, acceleration, jerk = (np.stack(x) for x in ordinates)  # (degree + 1, S, K)
    relative = [
        _centred(limits, position), velocity / limits.velocity, acceleration / limits.acceleration,
        jerk / limits.jerk,
    ]
    ratios = {}
    for kind, basis, values in zip(LIMIT_KINDS, _BASES, relative, strict=True):
        samples = basis @ values.reshape(values.shape[0], -1)
        ratios[kind] = float(max(samples.max(initial=0.0), -samples.min(initial=0.0)))
    return ratios


# No two sample times are closer than this [s]: a grid point this close before T is left out, T stands for it.
MIN_SAMPLE_GAP_S = 1e-9
SAMPLE_SERIES = ("position", "velocity", "acceleration", "jerk")


def sample_times(duration: float, rate_hz: float) -> np.ndarray:
    """The sample instants [s] of a `duration` [s] trajectory at `rate_hz` [Hz], shape (N,): the grid points
    t_k = k / rate_hz (each one division, no accumulated step) for every k ≥ 0 with t_k < T − MIN_SAMPLE_GAP_S,
    then T itself. So every step is 1 / rate_hz except the last, which lies in (1 ns, 1 / rate_hz + 1 ns]."""
    count = int(np.floor(duration * rate_hz)) + 1
    grid = np.arange(count + 1) / rate_hz  # one grid point past the floor, in case of rounding
    keep = grid < duration - MIN_SAMPLE_GAP_S
    keep[0] = True  # t = 0 always (a trajectory lasts far longer than 1 ns)
    return np.append(grid[keep], duration)


def sample(spline: BSpline, rate_hz: float) -> dict[str, Any]:
    """Samples on `sample_times(T, rate_hz)`: t (N,) [s] and position, velocity, acceleration, jerk, each (N, K)
    [rad, rad/s, rad/s², rad/s³]."""
    t = sample_times(float(spline.t[-1]), rate_hz)
    return {"t": t.tolist()} | {name: spline(t, order).tolist() for order, name in enumerate(SAMPLE_SERIES)}


def joint_trajectory(samples: dict[str, Any], joint_names: Sequence[str]) -> dict[str, Any]:
    """`sample`'s arrays as a ROS trajectory_msgs/JointTrajectory-shaped object: `joint_names` (K,) and `points`,
    one per sample time, each {time_from_start [s], positions, velocities, accelerations (K,)}. ROS has no jerk."""
    series = zip(samples["t"], samples["position"], samples["velocity"], samples["acceleration"], strict=True)
    points = [
        {"time_from_start": t, "positions": q, "velocities": v, "accelerations": a} for t, q, v, a in series
    ]
    return {"joint_names": list(joint_names), "points": points}
