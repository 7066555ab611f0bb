"""Quintic B-spline maths shared by the optimiser (CasADi SX) and the numeric path (numpy/scipy).

The trajectory of K joints through I waypoints is one clamped quintic B-spline per joint on the knot vector

    [0]*6 + [t_1 .. t_{I-2}] + [T]*6          (n + 6 = I + 10 knots, n = I + 4 control points)

whose interior knots are the waypoint times. Interpolating the I waypoints plus zero velocity and
acceleration at both ends fixes the n control points: the first three equal the first waypoint, the last three
the last one, and the I − 2 in between solve a banded system (bandwidth 2 each side). B-spline collocation
matrices are totally positive, so Gaussian elimination without pivoting is stable (de Boor), which lets the
same code run on casadi SX symbols.

Functions written "generically" only use + − * / on their arguments, so they accept floats, numpy arrays or
casadi SX expressions alike. Per-joint quantities are then "vectors": numpy arrays of shape (K,) or SX (1, K).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

DEGREE = 5

# Gram matrix of the degree-2 Bernstein basis on [0, 1]: ∫ b_i b_j ds. With jerk Bézier ordinates F on a span
# of length h, ∫ q'''(t)^2 dt over the span = h · F^T G F exactly (q''' is quadratic on a span).
JERK_GRAM = np.array([[1 / 5, 1 / 10, 1 / 30], [1 / 10, 2 / 15, 1 / 10], [1 / 30, 1 / 10, 1 / 5]])
_JERK_GRAM_FACTOR = np.linalg.cholesky(JERK_GRAM).T  # upper triangular R with RᵀR = JERK_GRAM


def knot_vector(times: np.ndarray) -> np.ndarray:
    """Clamped quintic knot vector for waypoint times (I,) [s] → (I + 10,) [s]."""
    times = np.asarray(times, dtype=float)
    return np.concatenate([np.repeat(times[0], DEGREE + 1), times[1:-1], np.repeat(times[-1], DEGREE + 1)])


def times_from_intervals(intervals: np.ndarray) -> np.ndarray:
    """Waypoint intervals (I − 1,) [s] → waypoint times (I,) [s], first 0."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(intervals, dtype=float))])


def interpolate(times: np.ndarray, waypoints: np.ndarray) -> BSpline:
    """The rest-to-rest quintic B-spline through `waypoints` (I, K) [rad] at `times` (I,) [s].

    scipy places exactly the knots of `knot_vector` for odd degree with two derivative conditions per end.
    """
    zeros = np.zeros(waypoints.shape[1])
    ends = [(1, zeros), (2, zeros)]
    # Interpolate the offsets from the first waypoint: a joint that does not move then has exactly constant
    # control points (zero jerk, not rounding noise amplified by 60/h³), and large angles lose no digits.
    offset = waypoints[0]
    relative = make_interp_spline(times, waypoints - offset, k=DEGREE, bc_type=(ends, ends))
    return BSpline(relative.t, relative.c + offset, DEGREE)


def basis_derivatives(span: int, u: Any, knots: Sequence[Any], n_ders: int) -> list[list[Any]]:
    """Non-zero basis functions N_{span-5..span} and their derivatives at `u` (The NURBS Book, A2.3).

    Generic in the knot type. Returns ders[k][j] = d^k/du^k N_{span-5+j}(u), k = 0..n_ders, j = 0..5.
    Requires knots[span] <= u < knots[span + 1] with knots[span + 1] > knots[span].
    """
    p = DEGREE
    left: list[Any] = [0.0] * (p + 1)
    right: list[Any] = [0.0] * (p + 1)
    ndu: list[list[Any]] = [[0.0] * (p + 1) for _ in range(p + 1)]
    ndu[0][0] = 1.0
    for j in range(1, p + 1):
        left[j] = u - knots[span + 1 - j]
        right[j] = knots[span + j] - u
        saved: Any = 0.0
        for r in range(j):
            ndu[j][r] = right[r + 1] + left[j - r]
            temp = ndu[r][j - 1] / ndu[j][r]
            ndu[r][j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j][j] = saved
    ders: list[list[Any]] = [[ndu[j][p] for j in range(p + 1)]]
    for _ in range(n_ders):
        ders.append([0.0] * (p + 1))
    for r in range(p + 1):
        a: list[list[Any]] = [[0.0] * (p + 1) for _ in range(2)]
        s1, s2 = 0, 1
        a[0][0] = 1.0
        for k in range(1, n_ders + 1):
            d: Any = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk]
                d = a[s2][0] * ndu[rk][pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j]
                d = d + a[s2][j] * ndu[rk + j][pk]
            if r <= pk:
                a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r]
                d = d + a[s2][k] * ndu[r][pk]
            ders[k][r] = d
            s1, s2 = s2, s1
    factor = float(p)
    for k in range(1, n_ders + 1):
        for j in range(p + 1):
            ders[k][j] = ders[k][j] * factor
        factor *= p - k
    return ders


def knot_states(times: Sequence[Any], waypoints: Sequence[Any]) -> tuple[list[Any], list[Any]]:
    """Velocity and acceleration at every waypoint of the rest-to-rest interpolating quintic. Generic.

    times: I scalars [s]; waypoints: I joint vectors [rad]. Returns (velocities, accelerations): I joint vectors
    each [rad/s], [rad/s²]; both are zero at the first and last waypoint.
    """
    n_way = len(times)
    zero = waypoints[0] * 0.0
    if n_way == 2:
        return [zero, zero], [zero, zero]
    knots = [times[0]] * (DEGREE + 1) + list(times[1:-1]) + [times[-1]] * (DEGREE + 1)
    # Row r (interior waypoint r = 1..I-2) sees control points c_r .. c_{r+4}; knot t_r is knots[5 + r].
    ders = [basis_derivatives(DEGREE + r, times[r], knots, 2) for r in range(1, n_way - 1)]
    control: list[Any] = [waypoints[0]] * 3 + [None] * (n_way - 2) + [waypoints[-1]] * 3
    m = n_way - 2  # unknowns c_3 .. c_{I}
    rows: list[list[Any]] = []
    rhs: list[Any] = []
    for r in range(1, n_way - 1):
        coeffs = ders[r - 1][0]
        row: list[Any] = [0.0] * 5
        b = waypoints[r]
        for j in range(5):
            col = r + j
            if 3 <= col <= n_way:
                row[j] = coeffs[j]
            else:
                b = b - coeffs[j] * control[col]
        rows.append(row)
        rhs.append(b)
    # Banded elimination without pivoting. Row ρ holds columns ρ-2 .. ρ+2 at positions 0..4.
    for piv in range(m):
        for below in (1, 2):
            rho = piv + below
            if rho >= m:
                break
            pos = 2 - below  # position of column `piv` in row `rho`
            factor = rows[rho][pos] / rows[piv][2]
            for shift in range(1, 3):
                rows[rho][pos + shift] = rows[rho][pos + shift] - factor * rows[piv][2 + shift]
            rhs[rho] = rhs[rho] - factor * rhs[piv]
    unknown: list[Any] = [None] * m
    for rho in range(m - 1, -1, -1):
        acc = rhs[rho]
        for shift in (1, 2):
            if rho + shift < m:
                acc = acc - rows[rho][2 + shift] * unknown[rho + shift]
        unknown[rho] = acc / rows[rho][2]
    control[3 : 3 + m] = unknown
    velocities = [zero]
    accelerations = [zero]
    for r in range(1, n_way - 1):
        d = ders[r - 1]
        velocities.append(sum((d[1][j] * control[r + j] for j in range(5)), zero))
        accelerations.append(sum((d[2][j] * control[r + j] for j in range(5)), zero))
    velocities.append(zero)
    accelerations.append(zero)
    return velocities, accelerations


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
    r = _JERK_GRAM_FACTOR
    total: Any = 0.0
    for row in range(3):
        combination = r[row, 0] * f[0] + r[row, 1] * f[1] + r[row, 2] * f[2]
        total = total + combination * combination
    return h * total


def span_ordinates(spline: BSpline, times: np.ndarray) -> tuple[np.ndarray, ...]:
    """Bézier ordinates of every span of `spline` with knots at `times` (I,) [s].

    Returns (B, D, E, F) of shapes (6, S, K), (9, S, K), (4, S, K), (5, S, K) for position, velocity,
    acceleration and jerk (`hull_ordinates`), S = I − 1 spans: each at every instant lies in its span's hull.
    """
    p = spline(times)
    v = spline(times, 1)
    a = spline(times, 2)
    h = np.diff(times)[:, None]
    ordinates = hull_ordinates(*span_bezier(h, p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:]))
    return tuple(np.stack(x) for x in ordinates)


def jerk_metric(spline: BSpline, times: np.ndarray) -> float:
    """J = Σ_k sqrt(∫₀ᵀ q⃛_k² dt / T), exact from the jerk Bézier ordinates of every span [rad/s³]."""
    p = spline(times)
    v = spline(times, 1)
    a = spline(times, 2)
    h = np.diff(times)[:, None]
    f = span_bezier(h, p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:])[3]
    energy = np.sum(span_jerk_energy(h, f), axis=0)
    return float(np.sum(np.sqrt(np.maximum(energy, 0.0) / times[-1])))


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
