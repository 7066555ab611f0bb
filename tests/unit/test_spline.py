"""Properties of the B-spline maths, checked against scipy and dense sampling."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline
from trajplan.core.spline import (
    JERK_GRAM,
    hull_arrays,
    interpolate,
    jerk_metric,
    knot_vector,
    span_bezier,
    spline_spans,
    subdivide,
    times_from_intervals,
)

intervals_st = st.lists(st.floats(0.05, 5.0), min_size=1, max_size=14).map(np.array)


def waypoints_for(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-3, 3, (n, 3))


@settings(max_examples=60, deadline=None)
@given(intervals_st, st.integers(0, 10_000))
def test_interpolant_is_clamped_rest_to_rest(intervals: np.ndarray, seed: int) -> None:
    times = times_from_intervals(intervals)
    waypoints = waypoints_for(len(times), seed)
    spline = interpolate(times, waypoints)
    assert np.array_equal(spline.t, knot_vector(times))
    assert spline.c.shape == (len(times) + 4, 3)
    assert np.allclose(spline(times), waypoints, atol=1e-9)
    for derivative in (1, 2):
        assert np.allclose(spline([0.0, times[-1]], derivative), 0.0, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(intervals_st, st.integers(0, 10_000))
def test_bezier_hull_bounds_every_instant(intervals: np.ndarray, seed: int) -> None:
    """Each derivative's dense samples lie within its span ordinates' range (convex hull property)."""
    times = times_from_intervals(intervals)
    spline = interpolate(times, waypoints_for(len(times), seed))
    ordinates = hull_arrays(spline_spans(spline, times))
    for span, (t0, t1) in enumerate(zip(times[:-1], times[1:], strict=True)):
        t = np.linspace(t0, t1, 101)
        for derivative, ords in enumerate(ordinates):
            values = spline(t, derivative)
            low, high = ords[:, span].min(axis=0), ords[:, span].max(axis=0)
            tol = 1e-9 * max(1.0, float(np.abs(ords).max()))
            assert np.all(values >= low - tol) and np.all(values <= high + tol)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.05, 3.0), st.lists(st.floats(-5, 5), min_size=6, max_size=6))
def test_span_bezier_reproduces_the_polynomial(h: float, data: list[float]) -> None:
    """Bézier ordinates from end states give a curve with those end states and consistent derivatives."""
    p0, v0, a0, p1, v1, a1 = data
    b, d, e, f = span_bezier(h, p0, v0, a0, p1, v1, a1)
    curve = BSpline(np.r_[[0.0] * 6, [h] * 6], np.array(b), 5)
    assert np.allclose([curve(0), curve(0, 1), curve(0, 2)], [p0, v0, a0], atol=1e-9 * max(1, abs(a0)))
    assert np.allclose([curve(h), curve(h, 1), curve(h, 2)], [p1, v1, a1], atol=1e-7 * max(1, abs(a1)))
    derivative = BSpline(np.r_[[0.0] * 3, [h] * 3], np.array(f), 2)
    s = np.linspace(0, h, 7)
    assert np.allclose(derivative(s), curve(s, 3), rtol=1e-7, atol=1e-6 * max(1.0, np.abs(f).max()))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=2, max_size=7), st.floats(0.0, 1.0))
def test_subdivision_keeps_the_curve(ordinates: list[float], s: float) -> None:
    """The split halves trace the same Bézier curve."""
    n = len(ordinates) - 1
    whole = BSpline(np.r_[[0.0] * (n + 1), [1.0] * (n + 1)], np.array(ordinates), n)
    halves = subdivide(ordinates)
    assert len(halves) == 2 * n + 1
    left = BSpline(np.r_[[0.0] * (n + 1), [0.5] * (n + 1)], np.array(halves[: n + 1]), n)
    right = BSpline(np.r_[[0.5] * (n + 1), [1.0] * (n + 1)], np.array(halves[n:]), n)
    expected = float(whole(s))
    got = float(left(s)) if s <= 0.5 else float(right(s))
    assert np.isclose(got, expected, atol=1e-9 * max(1.0, max(map(abs, ordinates))))


def test_jerk_gram_is_the_bernstein_gram() -> None:
    s = np.linspace(0, 1, 20001)
    basis = np.stack([(1 - s) ** 2, 2 * s * (1 - s), s**2])
    gram = np.trapezoid(basis[:, None, :] * basis[None, :, :], s, axis=2)
    assert np.allclose(gram, JERK_GRAM, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(intervals_st, st.integers(0, 10_000))
def test_jerk_metric_matches_quadrature(intervals: np.ndarray, seed: int) -> None:
    times = times_from_intervals(intervals)
    spline = interpolate(times, waypoints_for(len(times), seed))
    nodes, weights = np.polynomial.legendre.leggauss(6)
    total = np.zeros(3)
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        t = (t1 - t0) / 2 * nodes + (t1 + t0) / 2
        total += (t1 - t0) / 2 * np.sum(weights[:, None] * spline(t, 3) ** 2, axis=0)
    assert np.isclose(jerk_metric(spline, times), np.sum(np.sqrt(total / times[-1])), rtol=1e-9)


def test_split_hull_is_tight_where_the_raw_hull_doubles() -> None:
    """A quadratic with ordinates (0, 2, 0) peaks at 1: the raw hull says 2, the midpoint-split hull 1."""
    curve = BSpline(np.r_[[0.0] * 3, [1.0] * 3], np.array([0.0, 2.0, 0.0]), 2)
    peak = float(np.max(curve(np.linspace(0, 1, 1001))))
    assert np.isclose(peak, 1.0)
    assert max(subdivide([0.0, 2.0, 0.0])) == peak
