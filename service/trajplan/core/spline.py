"""Quintic B-spline maths shared by the engine's span kernel and the numeric checks (numpy/scipy).

The trajectory of K joints through I waypoints is one clamped quintic B-spline per joint on the knot vector

    [0]*6 + [t_1 .. t_{I-2}] + [T]*6          (n + 6 = I + 10 knots, n = I + 4 control points)

whose interior knots are the waypoint times (or, with several knots per waypoint interval, every knot time).
Interpolating the knot positions plus the velocity and acceleration at both ends (zero at rest) fixes the n
control points (a banded system, solved by scipy's `make_interp_spline`).

Functions written "generically" only use + − * / on their arguments, so they accept floats or numpy arrays alike
(per-joint quantities are arrays of shape (K,), or with leading span axes).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from trajplan.core.end_states import EndStates

DEGREE = 5

# Gram matrix of the degree-2 Bernstein basis on [0, 1]: ∫ b_i b_j ds. With jerk Bézier ordinates F on a span
# of length h, ∫ q'''(t)^2 dt over the span = h · F^T G F exactly (q''' is quadratic on a span).
JERK_GRAM = np.array([[1 / 5, 1 / 10, 1 / 30], [1 / 10, 2 / 15, 1 / 10], [1 / 30, 1 / 10, 1 / 5]])
_JERK_GRAM_FACTOR = np.linalg.cholesky(JERK_GRAM).T  # upper triangular R with RᵀR = JERK_GRAM


def knot_vector(times: np.ndarray) -> np.ndarray:
    """Clamped quintic knot vector for waypoint times (I,) [s] → (I + 10,) [s]."""
    times = np.asarray(times, dtype=float)
    return np.concatenate([np.repeat(times[0], DEGREE + 1), times[1:-1], np.repeat(times[-1], DEGREE + 1)])


def waypoint_knots(spans_per_interval: np.ndarray) -> np.ndarray:
    """(I,) the knot index of each waypoint of a spline with `spans_per_interval` (I − 1,) knot spans in each
    waypoint interval: waypoint 0 at knot 0, waypoint i + 1 that many knots after waypoint i."""
    return np.concatenate([[0], np.cumsum(np.asarray(spans_per_interval, dtype=np.int64))])


def times_from_intervals(intervals: np.ndarray) -> np.ndarray:
    """Waypoint intervals (I − 1,) [s] → waypoint times (I,) [s], first 0."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(intervals, dtype=float))])


def interpolate(times: np.ndarray, waypoints: np.ndarray, end_states: EndStates | None = None) -> BSpline:
    """The quintic B-spline through `waypoints` (I, K) [rad] at `times` (I,) [s], with the velocity and
    acceleration of `end_states` at both ends (None: at rest).

    scipy places exactly the knots of `knot_vector` for odd degree with two derivative conditions per end.
    """
    states = end_states if end_states is not None else EndStates.rest(waypoints.shape[1])
    start = [(1, states.start_velocity), (2, states.start_acceleration)]
    end = [(1, states.end_velocity), (2, states.end_acceleration)]
    # Interpolate the offsets from the first waypoint: a joint that does not move then has exactly constant
    # control points (zero jerk, not rounding noise amplified by 60/h³), and large angles lose no digits.
    offset = waypoints[0]
    relative = make_interp_spline(times, waypoints - offset, k=DEGREE, bc_type=(start, end))
    return BSpline(relative.t, relative.c + offset, DEGREE)


def interpolate_parts(times: np.ndarray, waypoints: np.ndarray, end_states: EndStates) -> tuple[BSpline, ...]:
    """The three parts (rest, velocity, acceleration) of `interpolate(times, waypoints, end_states)`, whose sum
    it is: the rest-to-rest spline through the waypoints, and the splines through zeros with only the end
    velocities, resp. only the end accelerations, of `end_states`. Scaling every time by s scales the three
    parts' positions by 1, s and s² (see `time_scaling`). One banded solve for all 3K columns."""
    dof = waypoints.shape[1]
    zeros = np.zeros(dof)
    columns = np.zeros((len(times), 3 * dof))
    columns[:, :dof] = waypoints - waypoints[0]
    start = [(1, np.concatenate([zeros, end_states.start_velocity, zeros])),
             (2, np.concatenate([zeros, zeros, end_states.start_acceleration]))]
    end = [(1, np.concatenate([zeros, end_states.end_velocity, zeros])),
           (2, np.concatenate([zeros, zeros, end_states.end_acceleration]))]
    joint = make_interp_spline(times, columns, k=DEGREE, bc_type=(start, end))
    rest = BSpline(joint.t, joint.c[:, :dof] + waypoints[0], DEGREE)
    return rest, BSpline(joint.t, joint.c[:, dof : 2 * dof], DEGREE), BSpline(joint.t, joint.c[:, 2 * dof :], DEGREE)


def span_bezier(h: Any, p0: Any, v0: Any, a0: Any, p1: Any, v1: Any, a1: Any) -> tuple[list[Any], ...]:
    """Bézier ordinates on one span of length h of q, q', q'', q''' from the end states. Generic.

    Returns (B, D, E, F): 6 position, 5 velocity, 4 acceleration and 3 jerk ordinates. Each derivative of the
    span polynomial lies in the convex hull of its ordinates, so bounding them bounds it at every instant, and
    the bound is tight at the span ends.
    """
    b = [
        p0,
        p0 + h * v0 / 5,
        p0 + 2 * h * v0 / 5 + h * h * a0 / 20,
        p1 - 2 * h * v1 / 5 + h * h * a1 / 20,
        p1 - h * v1 / 5,
        p1,
    ]
    d = [(b[i + 1] - b[i]) * (5 / h) for i in range(5)]
    e = [(d[i + 1] - d[i]) * (4 / h) for i in range(4)]
    f = [(e[i + 1] - e[i]) * (3 / h) for i in range(3)]
    return b, d, e, f


def span_jerk_energy(h: Any, f: Sequence[Any]) -> Any:
    """∫ q'''(t)² dt over a span of length h from its 3 jerk Bézier ordinates (joint vectors). Generic.

    Written as h·‖Rf‖² with JERK_GRAM = RᵀR (Cholesky), a sum of squares: never negative, even when the
    ordinates are huge (tiny intervals) and the expanded quadratic form would cancel to a negative number.
    """
    total: Any = 0.0
    for combination in jerk_gram_rows(f):
        total = total + combination * combination
    return h * total


def spline_spans(spline: BSpline, times: np.ndarray) -> tuple[list[Any], ...]:
    """Bézier ordinates (`span_bezier`) of every span of `spline` between `times` (S + 1,) [s], its knots:
    lists of 6, 5, 4 and 3 arrays (S, K) for position, velocity, acceleration and jerk."""
    p = spline(times)
    v = spline(times, 1)
    a = spline(times, 2)
    h = np.diff(times)[:, None]
    return span_bezier(h, p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:])


def hull_arrays(ordinates: tuple[list[Any], ...]) -> tuple[np.ndarray, ...]:
    """The hull ordinates of every span from the spans' Bézier ordinates (`spline_spans`: S spans).

    Returns (B, D, E, F) of shapes (6, S, K), (9, S, K), (4, S, K), (5, S, K) for position, velocity,
    acceleration and jerk (`hull_ordinates`): each at every instant lies in its span's hull.
    """
    return tuple(np.stack(x) for x in hull_ordinates(*ordinates))


def jerk_metric(spline: BSpline, times: np.ndarray) -> float:
    """J = Σ_k sqrt(∫₀ᵀ q⃛_k² dt / T), exact from the jerk Bézier ordinates of every span [rad/s³]."""
    return jerk_from_ordinates(np.diff(times), spline_spans(spline, times)[3], float(times[-1]))


def jerk_from_ordinates(spans: np.ndarray, jerk: Sequence[Any], duration: float) -> float:
    """J [rad/s³] from the 3 jerk Bézier ordinates (S, K) of every span (`spline_spans`), spans (S,) [s]."""
    energy = np.sum(span_jerk_energy(spans[:, None], jerk), axis=0)
    return float(np.sum(np.sqrt(np.maximum(energy, 0.0) / duration)))


def jerk_gram_rows(f: Sequence[Any]) -> list[Any]:
    """R·f for the 3 jerk ordinates f of a span (JERK_GRAM = RᵀR), so that ∫ q⃛ᵢ q⃛ⱼ dt = h Σ_rows (R fᵢ)(R fⱼ)
    over the span. Generic."""
    r = _JERK_GRAM_FACTOR
    return [r[row, 0] * f[0] + r[row, 1] * f[1] + r[row, 2] * f[2] for row in range(3)]


def subdivide(ordinates: Sequence[Any]) -> list[Any]:
    """Ordinates of the two halves of a Bézier curve split at s = 1/2, sharing the middle one. Generic.

    n + 1 ordinates → 2n + 1 (left half's then right half's).
    """
    level = list(ordinates)
    left, right = [level[0]], [level[-1]]
    while len(level) > 1:
        level = [(level[i] + level[i + 1]) * 0.5 for i in range(len(level) - 1)]
        left.append(level[0])
        right.append(level[-1])
    return left + right[-2::-1]


def hull_ordinates(b: list[Any], d: list[Any], e: list[Any], f: list[Any]) -> tuple[list[Any], ...]:
    """The ordinates that bound a span, as the optimiser constrains them and the evaluator checks them. Generic.

    Velocity and jerk ordinates are split once at the span's midpoint: that tightens their hull (a quadratic
    jerk with ordinates (0, 2, 0) peaks at 1; its raw hull says 2, the split one 1) and lowered the optimum by up
    to a third on some
    24-waypoint tool paths. Position and acceleration keep the raw hull: splitting position cost twice the SQP
    time at 48 waypoints for < 1 % objective, splitting acceleration changed no optimum in 20 tool paths of 24 and
    48 waypoints and cost 12–17 % more time.
    """
    return b, subdivide(d), e, subdivide(f)
