"""The per-span kernel of the engine: every constrained quantity of one knot span, with its exact first and second
derivatives, evaluated for all spans and joints at once in loops compiled once (numba, cached on disk; nothing
built per path length), and the C⁴ conditions between spans as one banded system.

On a span of length h a joint's quintic is fixed by its end states z = (p0, v0, a0, p1, v1, a1). Every Bézier
ordinate the optimiser bounds (`spline.hull_ordinates`), the jerk and snap at both ends (for C⁴ continuity) and
the span's jerk energy are homogeneous in time: a quantity of derivative order r is Σ_j C_rj · h^(d_j − r) · z_j,
with d = (0, 1, 2, 0, 1, 2) the orders of z. So one constant matrix C (from `spline.span_bezier` at h = 1) and
the exponents give the value and every derivative in closed form:

    ∂/∂z_j = C_rj h^E_rj,   ∂/∂h = Σ_j C_rj E_rj h^(E_rj − 1) z_j,   ∂²/∂h∂z_j, ∂²/∂h² likewise,   ∂²/∂z² = 0.

The jerk energy h·FᵀGF is Σ_ij M_ij h^(d_i + d_j − 5) z_i z_j with M constant (quadratic in z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from trajplan.core.spline import JERK_GRAM, hull_ordinates, span_bezier
from trajplan.core.time_scaling import best_time_scale, feasible_time_scale

STATE_ORDERS = np.array([0, 1, 2, 0, 1, 2])
# Which ordinates are rows of the hull constraints. Position and velocity/acceleration ordinates at the span ends
# are knot values, bounded once per knot (positions are waypoints or bounded knot variables; knot velocities
# and accelerations are bounded variables); jerk at a knot is not a variable, so every jerk ordinate is a row
# (the value shared by two neighbouring spans is bounded twice: harmless).
_POSITION_ROWS = slice(1, 5)
_VELOCITY_ROWS = slice(1, 8)
_ACCELERATION_ROWS = slice(1, 3)


def _coefficients() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """C (R, 6), exponents E (R, 6), each row's limit (R,) and the energy matrix M (6, 6), all at h = 1.

    Rows: position, velocity, acceleration, jerk hull ordinates, then jerk and snap at the span's start and end
    (for the continuity equations). Limits: 0 position, 1 velocity, 2 acceleration, 3 jerk, −1 continuity."""
    columns: list[np.ndarray] = []
    for j in range(6):
        z = np.zeros(6)
        z[j] = 1.0
        b, d, e, f = span_bezier(1.0, *z)
        jerk = f
        b, d, e, f = hull_ordinates(list(b), list(d), list(e), list(f))
        snap_start, snap_end = 2 * (jerk[1] - jerk[0]), 2 * (jerk[2] - jerk[1])
        rows = [*b[_POSITION_ROWS], *d[_VELOCITY_ROWS], *e[_ACCELERATION_ROWS], *f, jerk[0], jerk[2]]
        rows += [snap_start, snap_end]
        columns.append(np.array(rows, dtype=float))
    coefficients = np.stack(columns, axis=1)
    counts = (4, 7, 2, 5)
    order = np.concatenate([np.full(n, r) for r, n in enumerate(counts)] + [np.array([3, 3, 4, 4])])
    limit = np.concatenate([np.full(n, r) for r, n in enumerate(counts)] + [np.full(4, -1)])
    exponents = STATE_ORDERS[None, :] - order[:, None]
    jerk_rows = np.stack([np.array(span_bezier(1.0, *np.eye(6)[j])[3], dtype=float) for j in range(6)], axis=1)
    energy = jerk_rows.T @ JERK_GRAM @ jerk_rows
    return coefficients, exponents.astype(float), limit, energy


COEFFICIENTS, EXPONENTS, ROW_LIMIT, ENERGY_MATRIX = _coefficients()
ENERGY_EXPONENTS = (STATE_ORDERS[:, None] + STATE_ORDERS[None, :] - 5).astype(float)
N_ROWS = COEFFICIENTS.shape[0]
HULL_ROWS = np.flatnonzero(ROW_LIMIT >= 0)  # rows bounded by a limit
JERK_START, JERK_END, SNAP_START, SNAP_END = N_ROWS - 4, N_ROWS - 3, N_ROWS - 2, N_ROWS - 1


@dataclass  # not frozen: made once per QP, and a frozen dataclass's fields cost 0.1 µs each to set
class SpanTerms:
    """The kernel evaluated on S spans and K joints.

    rows (S, K, R): every row value; d_state (S, R, 6): ∂row/∂z (the same for every joint); d_h (S, K, R);
    dd_h_state (S, R, 6): ∂²row/∂h∂z; dd_h (S, K, R): ∂²row/∂h². energy (S, K) [rad²/s⁵], with
    energy_d_state (S, K, 6), energy_d_h (S, K), energy_dd_state (S, 6, 6) (same for every joint),
    energy_dd_h_state (S, K, 6), energy_dd_h (S, K).
    """

    rows: np.ndarray
    d_state: np.ndarray
    d_h: np.ndarray
    dd_h_state: np.ndarray
    dd_h: np.ndarray
    energy: np.ndarray
    energy_d_state: np.ndarray
    energy_d_h: np.ndarray
    energy_dd_state: np.ndarray
    energy_dd_h_state: np.ndarray
    energy_dd_h: np.ndarray


def span_terms(spans: np.ndarray, states: np.ndarray) -> SpanTerms:
    """Evaluate the kernel. spans (S,) [s] > 0; states (S, K, 6): (p0, v0, a0, p1, v1, a1) per span and joint."""
    (
        value, first, second, rows, d_h, dd_h, energy_d_state, energy, energy_dd_h_state, energy_d_h, energy_dd_h,
        energy_dd_state,
    ) = _span_terms(np.ascontiguousarray(spans, dtype=float), np.ascontiguousarray(states, dtype=float))
    return SpanTerms(
        rows=rows,
        d_state=value,
        d_h=d_h,
        dd_h_state=first,
        dd_h=dd_h,
        energy=energy,
        energy_d_state=energy_d_state,
        energy_d_h=energy_d_h,
        energy_dd_state=energy_dd_state,
        energy_dd_h_state=energy_dd_h_state,
        energy_dd_h=energy_dd_h,
    )


@njit(cache=True)
def _span_terms(spans: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """The powers and their contractions with the end states in one compiled call (the twelve arrays in the
    order `span_terms` unpacks them)."""
    value, first, second = span_powers(spans)
    e_value, e_first, e_second = _energy_powers(spans)
    return (value, first, second, *_contract(value, first, second, e_value, e_first, e_second, states))


_INT_EXPONENTS = EXPONENTS.astype(np.int64)
_INT_ENERGY_EXPONENTS = ENERGY_EXPONENTS.astype(np.int64)


@njit(cache=True)
def _powers(h: float) -> np.ndarray:
    """h^e for e = −5 .. 2 at index e + 5 (every exponent of the kernel), by multiplication."""
    out = np.empty(8)
    out[5] = 1.0
    out[6], out[7] = h, h * h
    inverse = 1.0 / h
    for e in range(4, -1, -1):
        out[e] = out[e + 1] * inverse
    return out


@njit(cache=True)
def energy_products(
    spans: np.ndarray, positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray
) -> np.ndarray:
    """(P, P, K) [rad²/s⁵]: the integrals ∫ q⃛_a q⃛_b dt over the whole trajectory, per joint, for every pair of P
    splines on the same `spans` (S,) given by their knot states (P, S + 1, K) (the jerk energy's quadratic form
    per span, `ENERGY_MATRIX`, between two splines; a and b equal: each one's own energy)."""
    n_parts, dof = positions.shape[0], positions.shape[2]
    out = np.zeros((n_parts, n_parts, dof))
    za = np.empty(6)
    zb = np.empty(6)
    for s in range(spans.size):
        powers = _powers(spans[s])
        for k in range(dof):
            for a in range(n_parts):
                za[0], za[1], za[2] = positions[a, s, k], velocities[a, s, k], accelerations[a, s, k]
                za[3], za[4], za[5] = positions[a, s + 1, k], velocities[a, s + 1, k], accelerations[a, s + 1, k]
                for b in range(a, n_parts):
                    zb[0], zb[1], zb[2] = positions[b, s, k], velocities[b, s, k], accelerations[b, s, k]
                    zb[3], zb[4], zb[5] = positions[b, s + 1, k], velocities[b, s + 1, k], accelerations[b, s + 1, k]
                    total = 0.0
                    for i in range(6):
                        for j in range(6):
                            total += ENERGY_MATRIX[i, j] * powers[_INT_ENERGY_EXPONENTS[i, j] + 5] * za[i] * zb[j]
                    out[a, b, k] += total
                    if b != a:
                        out[b, a, k] += total
    return out


@njit(cache=True)
def span_powers(spans: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C_rj h^E_rj (S, R, 6) and its first and second derivatives in h: the rows' linear maps of the end states."""
    return _scaled_powers(spans, COEFFICIENTS, EXPONENTS, _INT_EXPONENTS)


@njit(cache=True)
def _row_values(spans: np.ndarray) -> np.ndarray:
    """C_rj h^E_rj (S, R, 6) alone: `span_powers` without its derivatives in h (a trial point's projection
    needs no more; 5–12× faster than `span_powers` at 11–999 spans)."""
    return _scaled_values(spans, COEFFICIENTS, _INT_EXPONENTS)


@njit(cache=True)
def _energy_powers(spans: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M_ij h^(d_i + d_j − 5) (S, 6, 6) and its first and second derivatives in h: the jerk energy's quadratic
    form in the end states."""
    return _scaled_powers(spans, ENERGY_MATRIX, ENERGY_EXPONENTS, _INT_ENERGY_EXPONENTS)


@njit(cache=True)
def _scaled_values(spans: np.ndarray, coefficients: np.ndarray, int_exponents: np.ndarray) -> np.ndarray:
    """coefficients (A, B) × h^exponents for every span h: (S, A, B). int_exponents: the exponents as integers in
    −5 .. 2 (the powers come from `_powers`)."""
    n_spans, n_a, n_b = spans.size, coefficients.shape[0], coefficients.shape[1]
    value = np.empty((n_spans, n_a, n_b))
    for s in range(n_spans):
        powers = _powers(spans[s])
        for a in range(n_a):
            for b in range(n_b):
                value[s, a, b] = coefficients[a, b] * powers[int_exponents[a, b] + 5]
    return value


@njit(cache=True)
def _scaled_powers(
    spans: np.ndarray, coefficients: np.ndarray, exponents: np.ndarray, int_exponents: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_scaled_values` with its first and second derivatives in h: (S, A, B) each."""
    value = _scaled_values(spans, coefficients, int_exponents)
    first = np.empty_like(value)
    second = np.empty_like(value)
    for s in range(spans.size):
        h = spans[s]
        for a in range(value.shape[1]):
            for b in range(value.shape[2]):
                exponent = exponents[a, b]
                v = value[s, a, b]
                first[s, a, b] = v * exponent / h
                second[s, a, b] = v * exponent * (exponent - 1) / (h * h)
    return value, first, second


@njit(cache=True)
def _contract(value, first, second, e_value, e_first, e_second, states):
    """The kernel's contractions with the end states: what `span_terms` returns (the energy's derivatives in the
    states are 2·M z, 2·M' z and 2·M; the energy is clipped at 0 against rounding)."""
    n_spans, n_rows, dof = value.shape[0], value.shape[1], states.shape[1]
    rows = np.zeros((n_spans, dof, n_rows))
    d_h = np.zeros((n_spans, dof, n_rows))
    dd_h = np.zeros((n_spans, dof, n_rows))
    mz = np.zeros((n_spans, dof, 6))
    first_z = np.zeros((n_spans, dof, 6))
    energy = np.zeros((n_spans, dof))
    energy_d_h = np.zeros((n_spans, dof))
    energy_dd_h = np.zeros((n_spans, dof))
    for s in range(n_spans):
        for k in range(dof):
            z = states[s, k]
            for r in range(n_rows):
                a = b = c = 0.0
                for j in range(6):
                    a += value[s, r, j] * z[j]
                    b += first[s, r, j] * z[j]
                    c += second[s, r, j] * z[j]
                rows[s, k, r], d_h[s, k, r], dd_h[s, k, r] = a, b, c
            for i in range(6):
                a = b = c = 0.0
                for j in range(6):
                    a += e_value[s, i, j] * z[j]
                    b += e_first[s, i, j] * z[j]
                    c += e_second[s, i, j] * z[j]
                mz[s, k, i], first_z[s, k, i] = 2 * a, 2 * b
                energy[s, k] += z[i] * a
                energy_d_h[s, k] += z[i] * b
                energy_dd_h[s, k] += z[i] * c
            energy[s, k] = max(energy[s, k], 0.0)
    return rows, d_h, dd_h, mz, energy, first_z, energy_d_h, energy_dd_h, 2 * e_value


# The C⁴ conditions at the S − 1 inner knots (jerk and snap equal on both sides) as a banded linear system in the
# inner knots' velocities and accelerations, unknown 2(m − 1) + c − 1 for knot m and order c ∈ {1, 2}, equation
# 2(i − 1) + q at inner knot i (q = 0 jerk, 1 snap). Each equation touches knots i − 1, i, i + 1: bandwidth 3
# both sides, stored as LAPACK's banded LU stores it (3 extra rows for the pivoting's fill; `band_factor`).
BANDWIDTH = 3
EQUATION_ROWS = np.array([[JERK_END, JERK_START], [SNAP_END, SNAP_START]])  # (end row, start row) per q


@njit(cache=True)
def continuity_coefficients(value: np.ndarray, knot: int, q: int) -> np.ndarray:
    """(3, 3): the coefficient of (p, v, a) of knots knot − 1, knot, knot + 1 in equation q at inner `knot`,
    from `span_powers`' value (S, R, 6). The equation reads row_end(span knot − 1) − row_start(span knot) = 0."""
    end_row, start_row = EQUATION_ROWS[q, 0], EQUATION_ROWS[q, 1]
    out = np.empty((3, 3))
    for c in range(3):
        out[0, c] = value[knot - 1, end_row, c]
        out[1, c] = value[knot - 1, end_row, 3 + c] - value[knot, start_row, c]
        out[2, c] = -value[knot, start_row, 3 + c]
    return out


@njit(cache=True)
def continuity_band(value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The continuity system's matrix in the unknown knot velocities and accelerations, each equation divided
    by its largest coefficient: (band (10, n), row_scale (n,)) for n = 2(S − 1) unknowns; the matrix is
    row_scale[:, None] × (the equations' own coefficients)."""
    n_spans = value.shape[0]
    n = 2 * (n_spans - 1)
    band = np.zeros((3 * BANDWIDTH + 1, n))
    row_scale = np.empty(n)
    for knot in range(1, n_spans):
        for q in range(2):
            row = 2 * (knot - 1) + q
            coefficients = continuity_coefficients(value, knot, q)
            largest = 0.0
            for m in range(3):
                for c in range(1, 3):
                    largest = max(largest, abs(coefficients[m, c]))
            row_scale[row] = 1.0 / largest
            for m in range(3):
                neighbour = knot - 1 + m
                if 1 <= neighbour <= n_spans - 1:
                    for c in range(1, 3):
                        col = 2 * (neighbour - 1) + c - 1
                        band[2 * BANDWIDTH + row - col, col] = coefficients[m, c] * row_scale[row]
    return band, row_scale


@njit(cache=True)
def continuity_rhs(
    value: np.ndarray, row_scale: np.ndarray, positions: np.ndarray, end_velocities: np.ndarray,
    end_accelerations: np.ndarray,
) -> np.ndarray:
    """(n, K): minus the scaled equations' known part (every knot position, the end knots' velocities and
    accelerations), so that band · unknowns = rhs is the C⁴ spline through `positions` (S + 1, K)."""
    n_spans, dof = value.shape[0], positions.shape[1]
    rhs = np.zeros((2 * (n_spans - 1), dof))
    for knot in range(1, n_spans):
        for q in range(2):
            row = 2 * (knot - 1) + q
            coefficients = continuity_coefficients(value, knot, q)
            for m in range(3):
                neighbour = knot - 1 + m
                end = 0 if neighbour == 0 else (1 if neighbour == n_spans else -1)
                for k in range(dof):
                    known = coefficients[m, 0] * positions[neighbour, k]
                    if end >= 0:
                        known += coefficients[m, 1] * end_velocities[end, k]
                        known += coefficients[m, 2] * end_accelerations[end, k]
                    rhs[row, k] -= known * row_scale[row]
    return rhs


def knot_derivatives(
    spans: np.ndarray, positions: np.ndarray, end_velocities: np.ndarray, end_accelerations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (S + 1, K) at every knot of the quintic spline through `positions` (S + 1, K)
    [rad] on `spans` (S,) [s] that is C⁴ at every inner knot and has the given end derivatives (2, K) (first
    row: start): the interpolating spline's knot states, from one banded solve for all joints.
    Raises np.linalg.LinAlgError when the continuity system is singular."""
    velocities, accelerations, singular = _knot_derivatives(
        np.ascontiguousarray(spans, dtype=float), np.ascontiguousarray(positions, dtype=float),
        np.ascontiguousarray(end_velocities, dtype=float), np.ascontiguousarray(end_accelerations, dtype=float),
    )
    if singular:
        raise np.linalg.LinAlgError(f"the continuity system is singular (pivot {singular} is 0)")
    return velocities, accelerations


@njit(cache=True)
def _knot_derivatives(
    spans: np.ndarray, positions: np.ndarray, end_velocities: np.ndarray, end_accelerations: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """`knot_derivatives` in one compiled call (it runs for every trial point); the last value is the LU's
    first zero pivot (1-based), 0 when the system is regular."""
    n_spans = spans.size
    velocities = np.empty_like(positions)
    accelerations = np.empty_like(positions)
    velocities[0], velocities[n_spans] = end_velocities[0], end_velocities[1]
    accelerations[0], accelerations[n_spans] = end_accelerations[0], end_accelerations[1]
    if n_spans == 1:
        return velocities, accelerations, 0
    value = _row_values(spans)
    band, row_scale = continuity_band(value)
    rhs = continuity_rhs(value, row_scale, positions, end_velocities, end_accelerations)
    pivots, singular = band_factor(band)
    if singular:
        return velocities, accelerations, singular
    unknowns = band_solve(band, pivots, rhs, False)
    for m in range(n_spans - 1):
        velocities[m + 1] = unknowns[2 * m]
        accelerations[m + 1] = unknowns[2 * m + 1]
    return velocities, accelerations, 0


@njit(cache=True)
def band_solve(lu: np.ndarray, pivots: np.ndarray, b: np.ndarray, transposed: bool) -> np.ndarray:
    """LAPACK's gbtrs on the factors of `band_factor` (kl = ku = BANDWIDTH; L's multipliers below the diagonal row kd,
    U in rows 0..kd), in place on b (n, m), every right-hand side in one sweep of contiguous rows: gbtrs itself
    solves one column at a time, 10× slower here for the hundreds of columns of the sensitivities."""
    n, m = b.shape
    kl = BANDWIDTH
    kd = 2 * BANDWIDTH
    if not transposed:
        for j in range(n - 1):  # L⁻¹ P
            lm = min(kl, n - j - 1)
            pivot = pivots[j]
            if pivot != j:
                for c in range(m):
                    b[j, c], b[pivot, c] = b[pivot, c], b[j, c]
            for i in range(1, lm + 1):
                factor = lu[kd + i, j]
                if factor != 0.0:
                    for c in range(m):
                        b[j + i, c] -= factor * b[j, c]
        for j in range(n - 1, -1, -1):  # U⁻¹
            diagonal = lu[kd, j]
            for c in range(m):
                b[j, c] /= diagonal
            for i in range(max(0, j - kd), j):
                factor = lu[kd + i - j, j]
                if factor != 0.0:
                    for c in range(m):
                        b[i, c] -= factor * b[j, c]
        return b
    for j in range(n):  # U⁻ᵀ
        for i in range(max(0, j - kd), j):
            factor = lu[kd + i - j, j]
            if factor != 0.0:
                for c in range(m):
                    b[j, c] -= factor * b[i, c]
        diagonal = lu[kd, j]
        for c in range(m):
            b[j, c] /= diagonal
    for j in range(n - 2, -1, -1):  # Pᵀ L⁻ᵀ
        lm = min(kl, n - j - 1)
        for i in range(1, lm + 1):
            factor = lu[kd + i, j]
            if factor != 0.0:
                for c in range(m):
                    b[j, c] -= factor * b[j + i, c]
        pivot = pivots[j]
        if pivot != j:
            for c in range(m):
                b[j, c], b[pivot, c] = b[pivot, c], b[j, c]
    return b


@njit(cache=True)
def band_factor(band: np.ndarray) -> tuple[np.ndarray, int]:
    """LAPACK's gbtf2 (the unblocked banded LU with partial pivoting that gbtrf runs at this bandwidth) in place on
    a `continuity_band` matrix (kl = ku = BANDWIDTH): the pivots (n,) and the first zero pivot (1-based), 0 when
    none. Compiled, so that a trial point's knot states are one call (LAPACK's own agreed to 2e-15 and the same
    pivots on 11–199 spans)."""
    n = band.shape[1]
    kl = ku = BANDWIDTH
    kv = ku + kl
    pivots = np.empty(n, dtype=np.int64)
    last_column, singular = 0, 0
    for j in range(n):
        below = min(kl, n - j - 1)
        pivot, largest = 0, abs(band[kv, j])
        for i in range(1, below + 1):
            if abs(band[kv + i, j]) > largest:
                pivot, largest = i, abs(band[kv + i, j])
        pivots[j] = j + pivot
        if band[kv + pivot, j] == 0.0:
            if singular == 0:
                singular = j + 1
            continue
        last_column = max(last_column, min(j + ku + pivot, n - 1))
        if pivot != 0:  # swap rows j and j + pivot over columns j .. last_column
            for c in range(j, last_column + 1):
                upper, lower = band[kv + j - c, c], band[kv + j + pivot - c, c]
                band[kv + j - c, c], band[kv + j + pivot - c, c] = lower, upper
        inverse = 1.0 / band[kv, j]
        for i in range(1, below + 1):
            band[kv + i, j] *= inverse
        for c in range(j + 1, last_column + 1):
            factor = band[kv + j - c, c]
            if factor != 0.0:
                for i in range(1, below + 1):
                    band[kv + j + i - c, c] -= band[kv + i, j] * factor
    return pivots, singular




_HULL_KINDS = ROW_LIMIT[HULL_ROWS].astype(np.int64)
_FIRST_JERK_HULL_ROW = int(np.flatnonzero(_HULL_KINDS == 3)[0])


@njit(cache=True)
def span_hull(
    spans: np.ndarray, positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray,
    centre: np.ndarray, row_scale: np.ndarray, row_exists: np.ndarray, velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray, bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """What a trial point needs, without derivatives, from its knot states (S + 1, K) on `spans` (S,) [s]: each
    span's end states (S, K, 6) (p0, v0, a0, p1, v1, a1, as `span_terms` takes them), the hull rows (S, K, R_hull)
    relative to their limits (position from the range's `centre` (K,); `row_scale` (K, R_hull) the inverse
    limits; rows that do not exist and an inner knot's first jerk row, held by its left span already, are 0),
    each span's jerk energy (S, K) [rad²/s⁵], every knot's velocity and acceleration over its limit (K,)
    (S + 1, K, 2), the largest |row| (6,) of each limit kind (position, velocity, acceleration, jerk) on the
    hull and then of the knot velocities and accelerations, and the l1 excess over `bound` of all of those."""
    n_spans, dof = spans.size, positions.shape[1]
    n_hull = HULL_ROWS.size
    states = np.empty((n_spans, dof, 6))
    hull = np.zeros((n_spans, dof, n_hull))
    energy = np.zeros((n_spans, dof))
    maxima = np.zeros(6)
    for s in range(n_spans):
        powers = _powers(spans[s])
        for k in range(dof):
            z = states[s, k]
            z[0], z[1], z[2] = positions[s, k], velocities[s, k], accelerations[s, k]
            z[3], z[4], z[5] = positions[s + 1, k], velocities[s + 1, k], accelerations[s + 1, k]
            for i in range(n_hull):
                if not row_exists[k, i] or (s > 0 and i == _FIRST_JERK_HULL_ROW):
                    continue
                r = HULL_ROWS[i]
                value = 0.0
                for j in range(6):
                    value += COEFFICIENTS[r, j] * powers[_INT_EXPONENTS[r, j] + 5] * z[j]
                if _HULL_KINDS[i] == 0:
                    value -= centre[k]
                value *= row_scale[k, i]
                hull[s, k, i] = value
                kind = _HULL_KINDS[i]
                maxima[kind] = max(maxima[kind], abs(value))
            total = 0.0
            for i in range(6):
                for j in range(6):
                    total += ENERGY_MATRIX[i, j] * powers[_INT_ENERGY_EXPONENTS[i, j] + 5] * z[i] * z[j]
            energy[s, k] = max(total, 0.0)
    knot_ratios = np.empty((n_spans + 1, dof, 2))
    for k in range(dof):
        for knot in range(n_spans + 1):
            ratio = velocities[knot, k] / velocity_limit[k]
            knot_ratios[knot, k, 0] = ratio
            maxima[4] = max(maxima[4], abs(ratio))
        for knot in range(n_spans + 1):
            ratio = accelerations[knot, k] / acceleration_limit[k]
            knot_ratios[knot, k, 1] = ratio
            maxima[5] = max(maxima[5], abs(ratio))
    return states, hull, energy, knot_ratios, maxima, _excess(hull, knot_ratios, bound)


@njit(cache=True)
def screened_rows(
    hull: np.ndarray, knot_ratios: np.ndarray, multipliers: np.ndarray, extra_hull: np.ndarray,
    extra_knots: np.ndarray, row_exists: np.ndarray, threshold: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which rows a QP holds, in one compiled pass: the hull rows (S, K, R_hull) that exist and are at least
    `threshold` of their limit, have a nonzero multiplier (`multipliers` (S, K, N_ROWS), or shape (0, 0, 0) for
    none) or are flagged in `extra_hull` (same shape as `hull`, or (0, 0, 0)); the inner knots' velocity and
    acceleration bounds (S + 1, K, 2) at least `threshold` or flagged in `extra_knots`. Returns both masks, the
    held hull rows' span, joint and hull-row indices (M,) in row-major order, and the side (±1) each is bounded on."""
    n_spans, dof, n_hull = hull.shape
    active = np.zeros((n_spans, dof, n_hull), dtype=np.bool_)
    count = 0
    for s in range(n_spans):
        for k in range(dof):
            for i in range(n_hull):
                held = abs(hull[s, k, i]) >= threshold
                if multipliers.shape[0] > 0 and abs(multipliers[s, k, HULL_ROWS[i]]) > 0:
                    held = True
                if extra_hull.shape[0] > 0 and extra_hull[s, k, i]:
                    held = True
                if held and row_exists[k, i]:
                    active[s, k, i] = True
                    count += 1
    s_idx = np.empty(count, dtype=np.int64)
    k_idx = np.empty(count, dtype=np.int64)
    r_idx = np.empty(count, dtype=np.int64)
    sign = np.empty(count)
    row = 0
    for s in range(n_spans):
        for k in range(dof):
            for i in range(n_hull):
                if active[s, k, i]:
                    s_idx[row], k_idx[row], r_idx[row] = s, k, i
                    sign[row] = 1.0 if hull[s, k, i] >= 0 else -1.0
                    row += 1
    knots = np.zeros(knot_ratios.shape, dtype=np.bool_)
    for knot in range(1, knot_ratios.shape[0] - 1):  # the end knots' states are given, not variables
        for k in range(dof):
            for c in range(2):
                knots[knot, k, c] = abs(knot_ratios[knot, k, c]) >= threshold or (
                    extra_knots.shape[0] > 0 and extra_knots[knot, k, c]
                )
    return active, knots, s_idx, k_idx, r_idx, sign


@njit(cache=True)
def row_gradients(
    d_h: np.ndarray, d_state: np.ndarray, row_scale: np.ndarray, s_idx: np.ndarray, k_idx: np.ndarray,
    r_idx: np.ndarray, sign: np.ndarray,
) -> np.ndarray:
    """(M, 7): the gradient of hull row r_idx (of `HULL_ROWS`) of span s_idx and joint k_idx (each (M,)) in the
    span's local variables (h, p0, v0, a0, p1, v1, a1), times its limit scale `row_scale` (K, R_hull) and its
    `sign` (M,) (ones: unsigned). d_h (S, K, R) and d_state (S, R, 6) as in SpanTerms."""
    out = np.empty((s_idx.size, 7))
    for m in range(s_idx.size):
        s, k, i = s_idx[m], k_idx[m], r_idx[m]
        row = HULL_ROWS[i]
        scale = row_scale[k, i]
        out[m, 0] = d_h[s, k, row] * scale * sign[m]
        for j in range(6):
            out[m, 1 + j] = d_state[s, row, j] * scale * sign[m]
    return out


@njit(cache=True)
def trial_point(
    spans: np.ndarray, positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray,
    centre: np.ndarray, row_scale: np.ndarray, row_exists: np.ndarray, velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray, bound: float, duration: float, jerk_weight: float, epsilon: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, float]:
    """`span_hull` and the objective it gives in one compiled call: its six values, then each joint's jerk energy
    over every span E_k (K,), sqrt(E_k / T + `epsilon`) (K,) and λ Σ sqrt(E_k / T + ε) + (1 − λ) T, for the
    `duration` T = Σ spans [s] and the `jerk_weight` λ. The sums run in numpy's order for these shapes (over the
    spans one after another; over K < 8 joints likewise), so the figures are numpy's to the last bit."""
    states, hull, energy, knot_ratios, maxima, excess = span_hull(
        spans, positions, velocities, accelerations, centre, row_scale, row_exists, velocity_limit,
        acceleration_limit, bound,
    )
    n_spans, dof = energy.shape
    energy_total = np.zeros(dof)
    for s in range(n_spans):
        for k in range(dof):
            energy_total[k] += energy[s, k]
    jerk_rms = np.sqrt(energy_total / duration + epsilon)
    jerk = 0.0
    for k in range(dof):
        jerk += jerk_rms[k]
    objective = jerk_weight * jerk + (1 - jerk_weight) * duration
    return states, hull, energy, knot_ratios, maxima, excess, energy_total, jerk_rms, objective


@njit(cache=True)
def time_scaled_point(
    spans: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray, states: np.ndarray, hull: np.ndarray,
    energy: np.ndarray, knot_ratios: np.ndarray, maxima: np.ndarray, jerk_rms: np.ndarray, duration: float,
    jerk_weight: float, epsilon: float, bound: float, min_span: float,
) -> tuple[
    float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float,
    np.ndarray, np.ndarray, float, float,
]:
    """A trial point at rest (`trial_point`'s figures of it: states (S, K, 6), hull (S, K, R_hull), energy (S, K),
    knot_ratios (S + 1, K, 2), maxima (6,), jerk_rms (K,), on `spans` (S,) [s] of `duration` T with the knot
    velocities and accelerations (S + 1, K)) scaled uniformly in time by its best factor s: the least that keeps
    every velocity, acceleration and jerk row within `bound` and no span below `min_span` [s], or, where larger,
    (3λJ / ((1 − λ)T))^¼, which minimises λ·J/s³ + (1 − λ)·T·s. Returns s, then, where |s − 1| > 1e-12, the
    scaled point's spans, knot velocities and accelerations, `trial_point`'s nine figures and its duration
    (elsewhere the point needs no scaling, and only s is meant). Every span × s keeps the path and divides a
    quantity of time order r (a hull row of kind r, a knot velocity r = 1, acceleration 2, the jerk energy 5) by
    s^r, so the figures are scaled, not evaluated again from the scaled states: the same up to rounding."""
    n_spans, dof, n_hull = hull.shape
    velocity = max(maxima[1], maxima[4])
    acceleration = max(maxima[2], maxima[5])
    feasible = feasible_time_scale(velocity / bound, acceleration / bound, maxima[3] / bound) * (1 + 1e-12)
    jerk = 0.0
    for k in range(dof):
        jerk += jerk_rms[k]
    factor = max(feasible, best_time_scale(jerk, duration, jerk_weight), min_span / spans.min())
    energy_total = np.zeros(dof)
    if abs(factor - 1.0) <= 1e-12:  # the point as it is: only the factor is meant
        return (factor, spans, velocities, accelerations, states, hull, energy, knot_ratios, maxima, 0.0,
                energy_total, jerk_rms, 0.0, duration)
    powers = np.array([1.0, factor, factor * factor, factor * factor * factor])  # s^r for the hull kinds r
    fifth = powers[2] * powers[3]
    scaled_spans = spans * factor
    scaled_duration = 0.0
    for s in range(n_spans):
        scaled_duration += scaled_spans[s]
    scaled_velocities = velocities / factor
    scaled_accelerations = accelerations / powers[2]
    scaled_states = np.empty_like(states)
    scaled_hull = np.empty_like(hull)
    scaled_energy = np.empty_like(energy)
    scaled_maxima = np.zeros(6)
    for s in range(n_spans):
        for k in range(dof):
            for j in range(6):
                scaled_states[s, k, j] = states[s, k, j] / powers[STATE_ORDERS[j]]
            for i in range(n_hull):
                kind = _HULL_KINDS[i]
                value = hull[s, k, i] / powers[kind]
                scaled_hull[s, k, i] = value
                scaled_maxima[kind] = max(scaled_maxima[kind], abs(value))
            scaled_energy[s, k] = energy[s, k] / fifth
            energy_total[k] += scaled_energy[s, k]
    scaled_ratios = np.empty_like(knot_ratios)
    for knot in range(n_spans + 1):
        for k in range(dof):
            for c in range(2):
                ratio = knot_ratios[knot, k, c] / powers[1 + c]
                scaled_ratios[knot, k, c] = ratio
                scaled_maxima[4 + c] = max(scaled_maxima[4 + c], abs(ratio))
    scaled_rms = np.sqrt(energy_total / scaled_duration + epsilon)
    scaled_jerk = 0.0
    for k in range(dof):
        scaled_jerk += scaled_rms[k]
    objective = jerk_weight * scaled_jerk + (1 - jerk_weight) * scaled_duration
    return (factor, scaled_spans, scaled_velocities, scaled_accelerations, scaled_states, scaled_hull, scaled_energy,
            scaled_ratios, scaled_maxima, _excess(scaled_hull, scaled_ratios, bound), energy_total, scaled_rms,
            objective, scaled_duration)


@njit(cache=True)
def _excess(hull: np.ndarray, knot_ratios: np.ndarray, bound: float) -> float:
    """The l1 excess over `bound` of every hull row (S, K, R_hull) and knot ratio (S + 1, K, 2), summed span by span
    over the hull rows, then over each joint's knot velocities and accelerations (rows that do not exist are 0)."""
    n_spans, dof, n_hull = hull.shape
    excess = 0.0
    for s in range(n_spans):
        for k in range(dof):
            for i in range(n_hull):
                excess += max(abs(hull[s, k, i]) - bound, 0.0)
    for k in range(dof):
        for c in range(2):
            for knot in range(n_spans + 1):
                excess += max(abs(knot_ratios[knot, k, c]) - bound, 0.0)
    return excess


@njit(cache=True)
def missed_rows(
    hull: np.ndarray, screened: np.ndarray, knot_ratios: np.ndarray, knots_screened: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The hull rows (S, K, R_hull) and knot states (S + 1, K, 2) outside their limits (|ratio| > 1) that a QP did
    not hold (`screened`, `knots_screened`, the same shapes), and whether there is any."""
    missed = np.zeros(hull.shape, dtype=np.bool_)
    missed_knots = np.zeros(knot_ratios.shape, dtype=np.bool_)
    found = False
    for s in range(hull.shape[0]):
        for k in range(hull.shape[1]):
            for i in range(hull.shape[2]):
                if abs(hull[s, k, i]) > 1.0 and not screened[s, k, i]:
                    missed[s, k, i] = True
                    found = True
    for knot in range(knot_ratios.shape[0]):
        for k in range(knot_ratios.shape[1]):
            for c in range(2):
                if abs(knot_ratios[knot, k, c]) > 1.0 and not knots_screened[knot, k, c]:
                    missed_knots[knot, k, c] = True
                    found = True
    return missed, missed_knots, found


@njit(cache=True)
def projected_point(
    spans: np.ndarray, positions: np.ndarray, end_velocities: np.ndarray, end_accelerations: np.ndarray,
    centre: np.ndarray, row_scale: np.ndarray, row_exists: np.ndarray, velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray, bound: float, duration: float, jerk_weight: float, epsilon: float,
) -> tuple[
    int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray,
    np.ndarray, float,
]:
    """`knot_derivatives` and `trial_point` in one compiled call (a trial point of the line search is both): the
    LU's first zero pivot (1-based; 0 when the continuity system is regular, and only then are the rest
    meaningful), the knot velocities and accelerations (S + 1, K), then `trial_point`'s nine values."""
    velocities, accelerations, singular = _knot_derivatives(spans, positions, end_velocities, end_accelerations)
    if singular:  # the inner knots' states were not solved for
        velocities[:] = 0.0
        accelerations[:] = 0.0
    states, hull, energy, knot_ratios, maxima, excess, energy_total, jerk_rms, objective = trial_point(
        spans, positions, velocities, accelerations, centre, row_scale, row_exists, velocity_limit,
        acceleration_limit, bound, duration, jerk_weight, epsilon,
    )
    return (singular, velocities, accelerations, states, hull, energy, knot_ratios, maxima, excess, energy_total,
            jerk_rms, objective)
