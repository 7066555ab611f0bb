"""Sample times lie on the exact rate grid t_k = k / rate, the last one at T, none past it, none within 1 ns of
another; the joint-trajectory shape carries the same samples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline
from trajplan.core.feasibility import MIN_SAMPLE_GAP_S, joint_trajectory, sample, sample_times


@settings(max_examples=300, deadline=None)
@given(st.floats(1e-3, 60.0), st.floats(0.5, 10_000.0))
def test_every_time_but_the_last_is_k_over_rate_and_the_last_is_t(duration: float, rate: float) -> None:
    t = sample_times(duration, rate)
    grid = np.arange(t.size - 1) / rate
    assert np.array_equal(t[:-1], grid)  # bit for bit: one division each, no accumulated step
    assert t[-1] == duration
    assert np.all(np.diff(t) > MIN_SAMPLE_GAP_S)
    assert duration - t[-2] <= 1 / rate + MIN_SAMPLE_GAP_S
    assert (t.size - 1) / rate >= duration - MIN_SAMPLE_GAP_S  # the next grid point: within 1 ns of T, or past it


@pytest.mark.parametrize(
    ("duration", "rate", "count", "before_last"),
    [
        (1.000846, 1000.0, 1002, 1.0),  # the 1 kHz stream: the grid to 1.0 s, then T
        (1.0, 1000.0, 1001, 0.999),  # T on the grid: it is the last grid point
        (0.3, 10.0, 4, 0.2),  # 0.3 × 10 rounds to 3.0000000000000004
        (0.3 - 1e-12, 10.0, 4, 0.2),  # the old rounding put a sample at 0.3, past T
        (0.3 + 5e-10, 10.0, 4, 0.2),  # 0.5 ns past a grid point: T stands for it
        (0.3 + 2e-9, 10.0, 5, 0.3),
    ],
)
def test_grid_cases(duration: float, rate: float, count: int, before_last: float) -> None:
    t = sample_times(duration, rate)
    assert t.size == count and t[-2] == before_last and t[-1] == duration


def test_joint_trajectory_holds_the_arrays_samples() -> None:
    knots = np.concatenate([np.zeros(6), [0.4, 0.9], np.full(6, 1.3)])
    spline = BSpline(knots, np.random.default_rng(0).normal(size=(8, 3)), 5)
    arrays = sample(spline, 100.0)
    shaped = joint_trajectory(arrays, ["a", "b", "c"])
    assert shaped["joint_names"] == ["a", "b", "c"]
    assert [p["time_from_start"] for p in shaped["points"]] == arrays["t"]
    for key, series in (("positions", "position"), ("velocities", "velocity"), ("accelerations", "acceleration")):
        assert [p[key] for p in shaped["points"]] == arrays[series]
    assert set(shaped["points"][0]) == {"time_from_start", "positions", "velocities", "accelerations"}
    np.testing.assert_allclose(arrays["position"], spline(np.asarray(arrays["t"])), rtol=0, atol=0)
