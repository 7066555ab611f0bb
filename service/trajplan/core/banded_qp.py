"""The condensed QP of a long spline (one span per waypoint interval), kept banded: cost linear in the spans.

`condensed_qp` writes the knot states' steps as Δz_k = X_k u + o_k with X_k (n_z, S) dense. An entry of X_k is the
response of the C⁴ spline's knot states to one span's step, and it decays geometrically away from that span (by
about 0.44 a knot: 1.5e-6 of the largest entry 16 knots away, 1.7e-9 at 24, on a 200-waypoint tool path). Here every
entry more than `REACH` knots from its span is dropped, so X_k is banded, and with it:

- the reduced Hessian B = Σ Wᵀ H W of the span terms: banded, half-width `HALF_WIDTH` = 2·REACH + 2 spans;
- every hull row and knot-state bound in u: nonzero over at most 2·REACH + 3 consecutive spans.

The truncated columns are found by probing: spans `PERIOD` apart share one right-hand side of the banded
continuity solve (where their responses overlap, each is about 1e-10 of its largest entry or less), so the whole
truncated X costs PERIOD + 1 solves per joint, however long the path.

The QP's Hessian is B convexified, plus the floor δI and the jerk term's global part G Φ′ Gᵀ (`sqp`). The dense
condensed QP clips the reduced Hessian's eigenvalues; a long tool path's B has 100–300 eigenvalues below 0, too many
for a low-rank correction, so here only the negative curvature of the span blocks is scaled down, as little as keeps
B positive definite (`convexified`: banded, no eigenvectors), and Φ is clipped in the metric of that B
(`convex_coupling`), which touches it only where the sum would be indefinite. `interior_point` solves the QP:
Mehrotra's predictor-corrector with Gondzio's centrality correctors on the normal equations, LAPACK's banded Cholesky
(called from the compiled loop) and the rank-(K + 1) part by Woodbury's identity.

Every function here takes arrays and returns arrays; `sqp` owns the meaning of the iterate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address

from trajplan.core.condensed_qp import add_knot_state_terms

REACH = 16  # knots: a span's step moves the knot states at most this many knots away from it (truncated beyond)
PERIOD = 2 * REACH + 16  # spans sharing one probe: a neighbour's response is ≥ REACH + 15 knots off (0.44^31)
HALF_WIDTH = 2 * REACH + 2  # spans: the half-bandwidth of the reduced Hessian and of every product of two rows
ROW_WIDTH = 2 * REACH + 3  # spans: the columns a row can touch, from `row_start`


@njit(cache=True)
def truncated_sensitivity(probes: np.ndarray, n_spans: int, dof: int) -> tuple[np.ndarray, np.ndarray]:
    """From the solved probes (n_z, K·(PERIOD + 1): `condensed_qp.sensitivity_rhs` with period PERIOD, solved): X
    (K, n_z, 2·REACH + 2), row z (knot m = z // 2 + 1) holding ∂z/∂u_j for j = m − 1 − REACH + t at t (0 outside
    0 ≤ j < S), and the offset o (K, n_z)."""
    n_z = probes.shape[0]
    width = PERIOD + 1
    sensitivity = np.zeros((dof, n_z, 2 * REACH + 2))
    offset = np.empty((dof, n_z))
    for k in range(dof):
        for z in range(n_z):
            first = z // 2 - REACH  # m − 1 − REACH
            for t in range(2 * REACH + 2):
                j = first + t
                if 0 <= j < n_spans:
                    sensitivity[k, z, t] = probes[z, k * width + j % PERIOD]
            offset[k, z] = probes[z, k * width + PERIOD]
    return sensitivity, offset


@njit(cache=True)
def knot_state_steps(sensitivity: np.ndarray, offset: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(K, n_z): every inner knot state's step X_k u + o_k at the span step `u` (S,), true units."""
    dof, n_z, width = sensitivity.shape
    n_u = u.size
    out = np.empty((dof, n_z))
    for k in range(dof):
        for z in range(n_z):
            first = z // 2 - REACH
            total = 0.0
            for t in range(width):
                j = first + t
                if 0 <= j < n_u:
                    total += sensitivity[k, z, t] * u[j]
            out[k, z] = total + offset[k, z]
    return out


@njit(cache=True)
def reduced_objective(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, blocks: np.ndarray,
    local_gradients: np.ndarray, energy_gradients: np.ndarray, through_duration: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """`condensed_qp.reduced_objective` on the truncated X (no free knot positions): the Hessian B as a band (S,
    2·HALF_WIDTH + 1), B[i, j] at [i, j − i + HALF_WIDTH]; the linear term (S,); the gradients of T and each E_k
    (S, K + 1); the objective's gradient (S,) and its change along the offset.

    The knot-state part Σ_k X_kᵀ C_k X_k is summed knot by knot: the two states of a knot, of every joint, have
    their columns of X in the same window, so a knot's share is one small matrix product (2K rows; BLAS), and the
    two spans beside the knot add their cross terms with its states there too. Against one joint's rows at a time
    (the loop up to session 23): 2.05 → 1.16 ms at 200 spans, 10.6 → 5.9 ms at 1,000, the same band to 7.7e-14."""
    n_spans, dof, n_z = spans.size, sensitivity.shape[0], sensitivity.shape[1]
    w = HALF_WIDTH
    width = sensitivity.shape[2]
    band = np.zeros((n_spans, 2 * w + 1))
    cost = np.zeros(n_spans)
    gradient = np.zeros(n_spans)
    gradients = np.zeros((n_spans, dof + 1))
    offset_slope = 0.0
    coupling = np.zeros((dof, n_z, 7))  # C_k: row za, column zb − za + 3
    linear = np.zeros((dof, n_z))
    slope_rows = np.zeros((dof, n_z))
    energy_rows = np.zeros((dof, n_z))
    z_index = np.empty(7, dtype=np.int64)
    local_offset = np.empty(7)
    block_offsets = np.empty(7)
    for s in range(n_spans):
        gradient[s] += through_duration * spans[s]
        gradients[s, 0] = spans[s]
    for k in range(dof):
        for s in range(n_spans):
            z_index[:] = -1
            local_offset[:] = 0.0
            for end in range(2):
                knot = s + end
                if 1 <= knot <= n_spans - 1:
                    for c in range(2):
                        z_index[2 + 3 * end + c] = 2 * (knot - 1) + c
                        local_offset[2 + 3 * end + c] = offset[k, 2 * (knot - 1) + c]
            block = blocks[s, k]
            h = spans[s]
            slope = add_knot_state_terms(
                block, local_gradients[s, k], energy_gradients[s, k], z_index, local_offset, linear[k],
                slope_rows[k], energy_rows[k], coupling[k], block_offsets,
            )
            offset_slope += slope
            # the span's own row (the positions are waypoints: fixed)
            cost[s] += h * block_offsets[0]
            gradient[s] += h * local_gradients[s, k, 0]
            gradients[s, 1 + k] += h * energy_gradients[s, k, 0]
            band[s, w] += h * block[0, 0] * h
    # knot q's share, its columns first .. first + width − 1: Xᵀ (C X) from its 2K rows (row 2k + c: joint k, state
    # c), C X being the rows' band of 7 applied to the neighbouring rows of X, a window one column wider each side
    states = np.zeros((width, 2 * dof))  # the knot's rows of X, transposed
    coupled = np.zeros((2 * dof, width + 2))  # (C X) of those rows, columns first − 1 .. first + width
    product = np.empty((width, width + 2))
    cross = np.empty(width)
    for q in range(n_z // 2):
        first = q - REACH
        coupled[:] = 0.0
        for k in range(dof):
            for c in range(2):
                za = 2 * q + c
                row = 2 * k + c
                for t in range(width):
                    states[t, row] = sensitivity[k, za, t]
                for d in range(-3, 4):
                    zb = za + d
                    if 0 <= zb < n_z:
                        value = coupling[k, za, d + 3]
                        if value != 0.0:
                            shift = zb // 2 - q  # −1, 0 or 1: zb's columns start that much later
                            for t in range(width):
                                coupled[row, t + shift + 1] += value * sensitivity[k, zb, t]
                lin, slope, energy = linear[k, za], slope_rows[k, za], energy_rows[k, za]
                for t in range(width):
                    j = first + t
                    if 0 <= j < n_spans:
                        x = sensitivity[k, za, t]
                        cost[j] += x * lin
                        gradient[j] += x * slope
                        gradients[j, 1 + k] += x * energy
        np.dot(states, coupled, product)  # [t, t2]: B[first + t, first − 1 + t2]
        # the spans q (the knot is its right end) and q + 1 (its left) against the knot's states, both ways:
        # e_s Vᵀ + V e_sᵀ with V = Σ h_s·block[0, state]·X[state], at t_s = s − first
        for side in range(2):
            s = q + side
            t_s = REACH + side
            h = spans[s]
            cross[:] = 0.0
            for k in range(dof):
                for c in range(2):
                    coefficient = h * blocks[s, k, 0, 5 + c - 3 * side]
                    for t in range(width):
                        cross[t] += coefficient * sensitivity[k, 2 * q + c, t]
            for t2 in range(t_s + 1, width + 1):
                product[t_s, t2] += cross[t2 - 1]
            for t in range(t_s + 1):
                product[t, t_s + 1] += cross[t]
        for t in range(width):  # the upper triangle (j ≥ i), within the spans
            i = first + t
            if 0 <= i < n_spans:
                for t2 in range(t + 1, min(width + 2, n_spans - first + 1)):
                    band[i, t2 - t - 1 + w] += product[t, t2]
    # the upper triangle is whole: copy it below
    for i in range(n_spans):
        for d in range(1, w + 1):
            j = i + d
            if j < n_spans:
                band[j, w - d] = band[i, w + d]
    return band, cost + gradient, gradients, gradient, offset_slope


@njit(cache=True)
def band_product(band: np.ndarray, x: np.ndarray) -> np.ndarray:
    """B x (n,) for B stored as `reduced_objective`'s band (n, 2w + 1)."""
    n = x.size
    w = (band.shape[1] - 1) // 2
    out = np.zeros(n)
    for i in range(n):
        total = 0.0
        for d in range(-w, w + 1):
            j = i + d
            if 0 <= j < n:
                total += band[i, d + w] * x[j]
        out[i] = total
    return out


@njit(cache=True)
def hull_rows(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, row_spans: np.ndarray, row_joints: np.ndarray,
    row_derivatives: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each hull row's gradient in u over its `ROW_WIDTH` spans from `row_start` (M, ROW_WIDTH), and its change along
    the offset (M,): the rows of `condensed_qp.qp_arrays` on the truncated X. row_derivatives (M, 7) in the local
    variables (h, p0, v0, a0, p1, v1, a1)."""
    n_spans = spans.size
    m = row_spans.size
    values = np.zeros((m, ROW_WIDTH))
    along_offset = np.zeros(m)
    for i in range(m):
        s, k = row_spans[i], row_joints[i]
        derivative = row_derivatives[i]
        values[i, REACH + 1] += derivative[0] * spans[s]
        for end in range(2):
            knot = s + end
            if 1 <= knot <= n_spans - 1:
                for c in range(2):
                    z = 2 * (knot - 1) + c
                    d = derivative[2 + 3 * end + c]
                    for t in range(2 * REACH + 2):
                        values[i, end + t] += d * sensitivity[k, z, t]
                    along_offset[i] += d * offset[k, z]
    return values, along_offset


@njit(cache=True)
def knot_rows(
    sensitivity: np.ndarray, offset: np.ndarray, knot_held: np.ndarray, velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The held inner-knot velocity and acceleration bounds (`knot_held` (n_k,), layout order as in
    `condensed_qp.qp_arrays`) as rows in u, limit units: their first span (H,), values (H, ROW_WIDTH) and offsets
    (H,)."""
    dof, n_z = sensitivity.shape[0], sensitivity.shape[1]
    half = n_z // 2 * dof
    count = 0
    for index in range(knot_held.size):
        count += knot_held[index]
    starts = np.empty(count, dtype=np.int64)
    values = np.zeros((count, ROW_WIDTH))
    offsets = np.empty(count)
    row = 0
    for index in range(knot_held.size):
        if not knot_held[index]:
            continue
        c, rest = index // half, index % half
        knot, k = rest // dof + 1, rest % dof
        z = 2 * (knot - 1) + c
        limit = velocity_limit[k] if c == 0 else acceleration_limit[k]
        starts[row] = knot - 1 - REACH
        for t in range(2 * REACH + 2):
            values[row, t] = sensitivity[k, z, t] / limit
        offsets[row] = offset[k, z] / limit
        row += 1
    return starts, values, offsets


@njit(cache=True)
def rows_product(starts: np.ndarray, values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x (m,) for the banded rows (`starts` (m,), `values` (m, width))."""
    m, width = values.shape
    n = x.size
    out = np.zeros(m)
    for i in range(m):
        total = 0.0
        for t in range(width):
            j = starts[i] + t
            if 0 <= j < n:
                total += values[i, t] * x[j]
        out[i] = total
    return out


@njit(cache=True)
def rows_transposed_product(starts: np.ndarray, values: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """Aᵀ y (n,) for the banded rows and y (m,)."""
    m, width = values.shape
    out = np.zeros(n)
    for i in range(m):
        if y[i] == 0.0:
            continue
        for t in range(width):
            j = starts[i] + t
            if 0 <= j < n:
                out[j] += values[i, t] * y[i]
    return out


@njit(cache=True)
def normal_matrix(
    band: np.ndarray, diagonal: np.ndarray, starts: np.ndarray, values: np.ndarray, weights: np.ndarray
) -> np.ndarray:
    """B + diag(diagonal) + Aᵀ diag(weights) A, its lower triangle by columns (n, w + 1): entry (j + d, j) at
    [j, d], w the band's half-width (`_cholesky`'s layout: a column's entries are contiguous)."""
    n = band.shape[0]
    w = (band.shape[1] - 1) // 2
    out = np.zeros((n, w + 1))
    for j in range(n):
        for d in range(w + 1):
            if j + d < n:
                out[j, d] = band[j + d, w - d]
        out[j, 0] += diagonal[j]
    m, width = values.shape
    for r in range(m):
        weight = weights[r]
        if weight == 0.0:
            continue
        start = starts[r]
        for t2 in range(width):
            j = start + t2
            if j < 0 or j >= n or values[r, t2] == 0.0:
                continue
            vj = weight * values[r, t2]
            for t in range(t2, min(width, n - start)):
                out[j, t - t2] += vj * values[r, t]
    return out


@dataclass(frozen=True)
class BandedQp:
    """min ½ uᵀ(B + U C Uᵀ)u + cᵀu + price·σ + ½ σ_curvature·σ² over u (n,) and the elastic σ ≥ 0, subject to
    u_lower ≤ u ≤ u_upper and row_lower ≤ A u + elastic·σ ≤ row_upper (±inf where a side is open).

    band (n, 2w + 1): B by diagonals (`reduced_objective`), positive definite; low_rank (n, q) and coupling (q, q):
    U and C, with B + U C Uᵀ positive definite too (`convex_coupling`); rows: A's `starts` (m,) and `values`
    (m, width), `elastic` (m,) each row's coefficient of σ."""

    band: np.ndarray
    low_rank: np.ndarray
    coupling: np.ndarray
    cost: np.ndarray
    price: float
    sigma_curvature: float
    u_lower: np.ndarray
    u_upper: np.ndarray
    starts: np.ndarray
    values: np.ndarray
    elastic: np.ndarray
    row_lower: np.ndarray
    row_upper: np.ndarray


@dataclass(frozen=True)
class BandedSolution:
    """x (n,), σ, the rows' multipliers (m,) (positive at the upper side, negative at the lower), the
    interior-point iterations (−1 where it stopped at the acceptable tolerance), and whether it converged: then
    every row left out was tested at the solution too (`interior_point`'s `held`)."""

    x: np.ndarray
    sigma: float
    row_multipliers: np.ndarray
    iterations: int
    converged: bool


# LAPACK's banded Cholesky (dpbtrf) and its solve (dpbtrs), called from the compiled interior point by symbol name:
# numba links an external function by name when it loads a cached kernel, so the kernels stay on the disk cache (an
# address baked into the code would not). scipy's LAPACK (OpenBLAS) against the compiled loops that stood here,
# bands of half-width 34 (bench/RESULTS.md, session 24): the factor 0.084 → 0.058 ms at 200 spans and 0.68 → 0.30 ms
# at 1,000, a 7-column solve 0.079 → 0.056 and 0.55 → 0.28 ms.
for _routine in ("dpbtrf", "dpbtrs"):
    llvm.add_symbol(f"trajplan_{_routine}", get_cython_function_address("scipy.linalg.cython_lapack", _routine))
_ADDRESS = types.intp  # every Fortran argument is a pointer
_dpbtrf: Any = types.ExternalFunction("trajplan_dpbtrf", types.void(*[_ADDRESS] * 6))
_dpbtrs: Any = types.ExternalFunction("trajplan_dpbtrs", types.void(*[_ADDRESS] * 9))
_LOWER = ord("L")


@njit(cache=True)
def _cholesky(lower: np.ndarray) -> bool:
    """LAPACK's dpbtrf in place on a symmetric positive definite band, its lower triangle by columns (n, kd + 1)
    (`normal_matrix`; C-contiguous, it is LAPACK's lower band storage): L with L Lᵀ the matrix, in the same layout;
    False where a pivot is not positive."""
    if not lower.flags.c_contiguous:
        raise ValueError("the band must be C-contiguous: LAPACK reads it through its address")
    n, kd = lower.shape[0], lower.shape[1] - 1
    uplo = np.full(1, _LOWER, dtype=np.uint8)
    sizes = np.array([n, kd, kd + 1, 0], dtype=np.int32)  # n, kd, ldab, info
    _dpbtrf(uplo.ctypes.data, sizes[0:].ctypes.data, sizes[1:].ctypes.data, lower.ctypes.data,
            sizes[2:].ctypes.data, sizes[3:].ctypes.data)
    return sizes[3] == 0


@njit(cache=True)
def _cholesky_solve(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """(L Lᵀ)⁻¹ rhs (n, p) for `_cholesky`'s factor (LAPACK's dpbtrs)."""
    if not factor.flags.c_contiguous:
        raise ValueError("the factor must be C-contiguous: LAPACK reads it through its address")
    n, kd = factor.shape[0], factor.shape[1] - 1
    p = rhs.shape[1]
    solved = np.empty((p, n))  # LAPACK's column-major (n, p)
    solved[:] = rhs.T
    sizes = np.array([n, kd, p, kd + 1, n, 0], dtype=np.int32)  # n, kd, nrhs, ldab, ldb, info
    uplo = np.full(1, _LOWER, dtype=np.uint8)
    _dpbtrs(uplo.ctypes.data, sizes[0:].ctypes.data, sizes[1:].ctypes.data, sizes[2:].ctypes.data,
            factor.ctypes.data, sizes[3:].ctypes.data, solved.ctypes.data, sizes[4:].ctypes.data,
            sizes[5:].ctypes.data)
    return np.ascontiguousarray(solved.T)


@njit(cache=True)
def _interior_point(
    band: np.ndarray, gradients: np.ndarray, coupling: np.ndarray, cost: np.ndarray, price: float,
    sigma_curvature: float, u_lower: np.ndarray, u_upper: np.ndarray, all_starts: np.ndarray, all_values: np.ndarray,
    all_elastic: np.ndarray, all_lower: np.ndarray, all_upper: np.ndarray, tolerance: float, acceptable: float,
    max_iterations: int, correctors: int, all_dual_start: np.ndarray, held_start: np.ndarray, check_at: float,
    hold_tolerance: float,
) -> tuple[int, np.ndarray, float, np.ndarray, np.ndarray, int]:
    """`interior_point`'s loop over the M rows, from u = 0, σ = 1, unit slacks and every multiplier at least 1 (a
    row's at least its side of all_dual_start (M,)): (status 0 converged / 1 acceptable / 2 failed, u, σ, the rows'
    multipliers (M,), the box's, iterations). The inequalities, each g·z ≤ h over z = (u, σ) with its slack and
    multiplier: the held rows' upper and lower sides, the box's, and σ ≥ 0; a side that is open (±inf) is left
    out. The rows `held_start` (M,) names are held from the start; any other that an iterate within `check_at` of
    every test, or the converged one, breaks by more than `hold_tolerance` is held from that iterate on
    (`_broken_rows`, `_with_rows`)."""
    n, total, p = cost.size, all_upper.size, gradients.shape[1]
    gradients_t = np.ascontiguousarray(gradients.T)
    w = (band.shape[1] - 1) // 2
    kd = min(w, n - 1)
    held = np.nonzero(held_start)[0]
    starts, values, elastic = all_starts[held], all_values[held], all_elastic[held]
    row_lower, row_upper = all_lower[held], all_upper[held]
    m = held.size
    has = np.zeros((4, max(n, m)), dtype=np.bool_)  # rows up, rows down, box up, box down
    bounds = np.zeros((4, max(n, m)))
    sizes = np.array([m, m, n, n])
    for i in range(m):
        has[0, i], has[1, i] = np.isfinite(row_upper[i]), np.isfinite(row_lower[i])
        bounds[0, i], bounds[1, i] = row_upper[i] if has[0, i] else 0.0, row_lower[i] if has[1, i] else 0.0
    for j in range(n):
        has[2, j], has[3, j] = np.isfinite(u_upper[j]), np.isfinite(u_lower[j])
        bounds[2, j], bounds[3, j] = u_upper[j] if has[2, j] else 0.0, u_lower[j] if has[3, j] else 0.0
    count = 1
    for f in range(4):
        for i in range(sizes[f]):
            count += has[f, i]
    u = np.zeros(n)
    sigma = 1.0
    slack = np.ones((4, max(n, m)))
    dual = np.zeros((4, max(n, m)))
    value = rows_product(starts, values, u) + elastic * sigma
    row_dual_start = all_dual_start[held]
    for f in range(4):
        for i in range(sizes[f]):
            if has[f, i]:
                slack[f, i] = max(_family_slack(f, i, bounds, value, u), 1.0)
                side = row_dual_start[i] if f == 0 else (-row_dual_start[i] if f == 1 else 0.0)
                dual[f, i] = max(side, 1.0)
    sigma_slack, sigma_dual = sigma, max(price, 1.0)  # σ's bound carries the price: its dual residual starts at 0
    scale = 1.0
    for j in range(n):
        scale = max(scale, abs(cost[j]))
    best_u, best_sigma = u.copy(), sigma
    best_dual = dual.copy()
    status = 2
    primal = np.zeros((4, max(n, m)))
    weights = np.zeros((4, max(n, m)))
    watched = ~held_start  # the rows left out, each with its room at the reference point (`_broken_rows`)
    room = np.full(total, -np.inf)
    norms = np.zeros(total)
    for i in range(total):
        if watched[i]:
            norms[i] = np.abs(all_values[i]).sum()
    reference = np.array([sigma, -np.inf])  # σ at the reference point, and the least room per unit of movement
    reference_u = u.copy()
    iteration = 0
    while True:
        row_dual = dual[0, :m] - dual[1, :m]
        grad_u = band_product(band, u) + gradients @ (coupling @ (gradients_t @ u)) + cost
        grad_u += rows_transposed_product(starts, values, row_dual, n) + dual[2, :n] - dual[3, :n]
        grad_sigma = sigma_curvature * sigma + price + elastic @ row_dual - sigma_dual
        gap = sigma_slack * sigma_dual
        primal_norm = abs(sigma_slack - sigma)
        for f in range(4):
            for i in range(sizes[f]):
                if has[f, i]:
                    primal[f, i] = slack[f, i] - _family_slack(f, i, bounds, value, u)
                    primal_norm = max(primal_norm, abs(primal[f, i]))
                    gap += slack[f, i] * dual[f, i]
        dual_norm = max(np.abs(grad_u).max() if n else 0.0, abs(grad_sigma) / max(1.0, price)) / scale
        worst = max(primal_norm, dual_norm, gap / scale)
        if worst <= check_at or worst <= tolerance:
            broken = _broken_rows(all_starts, all_values, all_elastic, all_lower, all_upper, watched, u, sigma,
                                  hold_tolerance, room, norms, reference_u, reference)
            if broken.size:
                # the broken rows join (their slacks and multipliers about the central path), and the iteration
                # goes on from this iterate
                held = np.concatenate((held, broken))
                starts, values, elastic = all_starts[held], all_values[held], all_elastic[held]
                row_lower, row_upper = all_lower[held], all_upper[held]
                added_values = rows_product(starts[m:], values[m:], u) + elastic[m:] * sigma
                has, bounds, slack, dual, added = _with_rows(
                    has, bounds, slack, dual, m, n, row_lower[m:], row_upper[m:], added_values, gap / count
                )
                value = np.concatenate((value, added_values))  # the held rows' values at u, as before
                m, count, status = held.size, count + added, 2
                sizes[0], sizes[1] = m, m
                primal, weights = np.zeros((4, max(n, m))), np.zeros((4, max(n, m)))
                continue
        if worst <= tolerance:
            return 0, u, sigma, _scattered(row_dual, held, total), dual[2, :n] - dual[3, :n], iteration
        if worst <= acceptable:
            status, best_u, best_sigma, best_dual = 1, u.copy(), sigma, dual.copy()
        if iteration == max_iterations:
            break
        iteration += 1
        mu = gap / count
        for f in range(4):
            for i in range(sizes[f]):
                weights[f, i] = dual[f, i] / slack[f, i] if has[f, i] else 0.0
        sigma_weight = sigma_dual / sigma_slack
        row_weights = weights[0, :m] + weights[1, :m]
        normal = normal_matrix(band, weights[2, :n] + weights[3, :n], starts, values, row_weights)[:, : kd + 1].copy()
        if not _cholesky(normal):
            break
        z = _cholesky_solve(normal, gradients)
        small = np.eye(p) + coupling @ (gradients_t @ z)
        weighted = row_weights * elastic
        border = rows_transposed_product(starts, values, weighted, n)
        corner = sigma_curvature + weighted @ elastic + sigma_weight
        border_solved = _woodbury(normal, gradients_t, coupling, z, small, border)
        schur = corner - border @ border_solved
        if not schur > 0.0:
            break
        steps = np.zeros((2, 4, max(n, m)))
        sigma_steps = np.zeros((2, 2))
        du = np.zeros(n)
        d_sigma, alpha, centring = 0.0, 1.0, 0.0
        complementarity = np.zeros((4, max(n, m)))
        mehrotra = np.zeros((4, max(n, m)))
        mehrotra_sigma, rc_sigma = 0.0, 0.0
        kept_steps, kept_sigma_steps, kept_du = steps, sigma_steps, du
        kept_d_sigma, kept_alpha, trial = 0.0, 0.0, 1.0
        for corrector in range(2 + correctors):
            # the complementarity residual: s∘λ (affine), then s∘λ + Δs∘Δλ − centring·μ (Mehrotra), then that less
            # Gondzio's correction towards [β_min, β_max]·centring·μ at a longer step (each kept where it lengthens
            # the step)
            if corrector >= 2:
                if alpha >= _CORRECTED_ENOUGH:
                    break
                kept_steps, kept_sigma_steps, kept_du = steps.copy(), sigma_steps.copy(), du.copy()
                kept_d_sigma, kept_alpha = d_sigma, alpha
                trial = min(1.0, _CORRECTOR_REACH * alpha)
                target = centring * mu
                for f in range(4):
                    for i in range(sizes[f]):
                        if has[f, i]:
                            product = (slack[f, i] + trial * steps[0, f, i]) * (dual[f, i] + trial * steps[1, f, i])
                            complementarity[f, i] = mehrotra[f, i] - _centrality_correction(product, target)
                product = (sigma_slack + trial * sigma_steps[0, 0]) * (sigma_dual + trial * sigma_steps[0, 1])
                rc_sigma = mehrotra_sigma - _centrality_correction(product, target)
            else:
                for f in range(4):
                    for i in range(sizes[f]):
                        if has[f, i]:
                            rc = slack[f, i] * dual[f, i]
                            if corrector:
                                rc += steps[0, f, i] * steps[1, f, i] - centring * mu
                                mehrotra[f, i] = rc
                            complementarity[f, i] = rc
                rc_sigma = sigma_slack * sigma_dual
                if corrector:
                    rc_sigma += sigma_steps[0, 0] * sigma_steps[0, 1] - centring * mu
                    mehrotra_sigma = rc_sigma
            terms = np.zeros((4, max(n, m)))
            for f in range(4):
                for i in range(sizes[f]):
                    if has[f, i]:
                        terms[f, i] = weights[f, i] * primal[f, i] - complementarity[f, i] / slack[f, i]
            sigma_term = sigma_weight * (sigma_slack - sigma) - rc_sigma / sigma_slack
            row_term = terms[0, :m] - terms[1, :m]
            rhs_u = -grad_u - rows_transposed_product(starts, values, row_term, n) - (terms[2, :n] - terms[3, :n])
            rhs_sigma = -grad_sigma - elastic @ row_term + sigma_term
            y = _woodbury(normal, gradients_t, coupling, z, small, rhs_u)
            d_sigma = (rhs_sigma - border @ y) / schur
            du = y - border_solved * d_sigma
            d_value = rows_product(starts, values, du) + elastic * d_sigma
            alpha_primal, alpha_dual = 1.0, 1.0
            steps = np.zeros((2, 4, max(n, m)))
            for f in range(4):
                for i in range(sizes[f]):
                    if has[f, i]:
                        g_step = d_value[i] if f == 0 else (-d_value[i] if f == 1 else (du[i] if f == 2 else -du[i]))
                        ds = -primal[f, i] - g_step
                        dl = (-complementarity[f, i] - dual[f, i] * ds) / slack[f, i]
                        steps[0, f, i], steps[1, f, i] = ds, dl
                        if ds < 0.0:
                            alpha_primal = min(alpha_primal, -slack[f, i] / ds)
                        if dl < 0.0:
                            alpha_dual = min(alpha_dual, -dual[f, i] / dl)
            ds_sigma = -(sigma_slack - sigma) + d_sigma
            dl_sigma = (-rc_sigma - sigma_dual * ds_sigma) / sigma_slack
            sigma_steps = np.zeros((2, 2))
            sigma_steps[0, 0], sigma_steps[0, 1] = ds_sigma, dl_sigma
            if ds_sigma < 0.0:
                alpha_primal = min(alpha_primal, -sigma_slack / ds_sigma)
            if dl_sigma < 0.0:
                alpha_dual = min(alpha_dual, -sigma_dual / dl_sigma)
            alpha = min(alpha_primal, alpha_dual)
            if corrector == 0:
                gap_affine = (sigma_slack + alpha * ds_sigma) * (sigma_dual + alpha * dl_sigma)
                for f in range(4):
                    for i in range(sizes[f]):
                        if has[f, i]:
                            gap_affine += (slack[f, i] + alpha * steps[0, f, i]) * (dual[f, i] + alpha * steps[1, f, i])
                centring = (gap_affine / count / mu) ** 3
            elif corrector >= 2 and alpha < kept_alpha + _CORRECTOR_GAIN * (trial - kept_alpha):
                steps, sigma_steps, du, d_sigma, alpha = kept_steps, kept_sigma_steps, kept_du, kept_d_sigma, kept_alpha
                break
        alpha = min(1.0, _STEP_FRACTION * alpha)
        u = u + alpha * du
        sigma += alpha * d_sigma
        value = rows_product(starts, values, u) + elastic * sigma
        for f in range(4):
            for i in range(sizes[f]):
                if has[f, i]:
                    slack[f, i] += alpha * steps[0, f, i]
                    dual[f, i] += alpha * steps[1, f, i]
        sigma_slack += alpha * sigma_steps[0, 0]
        sigma_dual += alpha * sigma_steps[0, 1]
    if status == 2:
        return 2, u, sigma, np.zeros(total), np.zeros(n), -1
    best_rows = _scattered(best_dual[0, :m] - best_dual[1, :m], held, total)
    return status, best_u, best_sigma, best_rows, best_dual[2, :n] - best_dual[3, :n], -1


@njit(cache=True)
def _scattered(row_values: np.ndarray, held: np.ndarray, total: int) -> np.ndarray:
    """The held rows' values (h,) in place among all `total` rows, 0 at the others."""
    out = np.zeros(total)
    out[held] = row_values
    return out


@njit(cache=True)
def _broken_rows(
    starts: np.ndarray, values: np.ndarray, elastic: np.ndarray, row_lower: np.ndarray, row_upper: np.ndarray,
    watched: np.ndarray, u: np.ndarray, sigma: float, tolerance: float, room: np.ndarray, norms: np.ndarray,
    reference_u: np.ndarray, reference: np.ndarray,
) -> np.ndarray:
    """The `watched` rows (M,) whose value A u + elastic·σ lies more than `tolerance` outside its bounds; they are
    no longer watched. A row's value has moved from the reference point (reference_u, σ_ref = reference[0]) by at
    most `norms` (its ‖A_i‖₁) × max|u − reference_u| over its window + |elastic_i|·|σ − σ_ref|: only the rows whose
    `room` there (the distance to the nearer bound) is within that are evaluated, and none where every move is below
    reference[1], the least room per unit of movement. Where those rows are more than an eighth of all, every
    watched row is evaluated instead and the reference moves to (u, σ), rooms and all (in place)."""
    total, width = values.shape
    n = u.size
    moved_sigma = abs(sigma - reference[0])
    largest_move = moved_sigma
    for j in range(n):
        largest_move = max(largest_move, abs(u[j] - reference_u[j]))
    if largest_move < reference[1]:
        return np.empty(0, dtype=np.int64)
    # moved[s + width − 1]: max |u − reference_u| over the spans s … s + width − 1 (a row's window from its start s)
    moved = np.zeros(n + width)
    for j in range(n):
        change = abs(u[j] - reference_u[j])
        for s in range(j, j + width):
            moved[s] = max(moved[s], change)
    reach = np.empty(total)
    near = 0
    for i in range(total):
        if watched[i]:
            s = min(max(starts[i] + width - 1, 0), n + width - 1)
            reach[i] = norms[i] * moved[s] + abs(elastic[i]) * moved_sigma
            near += room[i] <= reach[i]
    refresh = near > total // 8
    if refresh:
        reference_u[:] = u
        reference[0], reference[1] = sigma, np.inf
    broken = []
    padded = np.zeros(n + 2 * width)  # u with `width` zeros each side: a row's window is one contiguous slice
    padded[width : width + n] = u
    for i in range(total):
        if not watched[i] or (not refresh and room[i] > reach[i]):
            continue
        row = elastic[i] * sigma
        for t in range(width):
            row += values[i, t] * padded[starts[i] + width + t]
        if row > row_upper[i] + tolerance or row < row_lower[i] - tolerance:
            broken.append(i)
            watched[i] = False
        elif refresh:
            room[i] = min(row_upper[i] - row, row - row_lower[i])
            reference[1] = min(reference[1], room[i] / (norms[i] + abs(elastic[i])))
    return np.array(broken, dtype=np.int64)


@njit(cache=True)
def _with_rows(
    has: np.ndarray, bounds: np.ndarray, slack: np.ndarray, dual: np.ndarray, m: int, n: int,
    added_lower: np.ndarray, added_upper: np.ndarray, added_values: np.ndarray, mu: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The interior point's per-inequality arrays (4, max(n, m)) grown by the a rows that join as rows m … m + a − 1:
    their bounds added_lower and added_upper (a,) and their values added_values (a,) at the iterate. Each side with
    a bound takes the slack max(its own, `_ADDED_SLACK`) and the multiplier max(μ, `_ADDED_MU`) / slack. Returns the
    grown has, bounds, slack and dual, and the sides added."""
    a = added_values.size
    size = max(n, m + a)
    grown = [np.zeros((4, size)), np.ones((4, size)), np.zeros((4, size))]
    old = [bounds, slack, dual]
    for g in range(3):
        grown[g][:, : old[g].shape[1]] = old[g]
    new_has = np.zeros((4, size), dtype=np.bool_)
    new_has[:, : has.shape[1]] = has
    new_bounds, new_slack, new_dual = grown
    sides = 0
    for r in range(a):
        i = m + r
        new_has[0, i], new_has[1, i] = np.isfinite(added_upper[r]), np.isfinite(added_lower[r])
        for f in range(2):
            if not new_has[f, i]:
                continue
            bound = added_upper[r] if f == 0 else added_lower[r]
            new_bounds[f, i] = bound
            own = bound - added_values[r] if f == 0 else added_values[r] - bound
            new_slack[f, i] = max(own, _ADDED_SLACK)
            new_dual[f, i] = max(mu, _ADDED_MU) / new_slack[f, i]
            sides += 1
    return new_has, new_bounds, new_slack, new_dual, sides


@njit(cache=True)
def _centrality_correction(product: float, target: float) -> float:
    """How far a complementarity product s·λ lies outside [β_min, β_max]·target (signed, the excess above capped at
    β_max·target)."""
    if product < _CENTRAL_LOW * target:
        return _CENTRAL_LOW * target - product
    if product > _CENTRAL_HIGH * target:
        return max(_CENTRAL_HIGH * target - product, -_CENTRAL_HIGH * target)
    return 0.0


@njit(cache=True)
def _family_slack(family: int, i: int, bounds: np.ndarray, value: np.ndarray, u: np.ndarray) -> float:
    """h − g·z of inequality i of a family (rows up, rows down, box up, box down) at the row values and u."""
    if family == 0:
        return bounds[0, i] - value[i]
    if family == 1:
        return value[i] - bounds[1, i]
    if family == 2:
        return bounds[2, i] - u[i]
    return u[i] - bounds[3, i]


@njit(cache=True)
def _woodbury(
    factor: np.ndarray, gradients_t: np.ndarray, coupling: np.ndarray, z: np.ndarray, small: np.ndarray,
    rhs: np.ndarray,
) -> np.ndarray:
    """(N + G C Gᵀ)⁻¹ rhs (n,) from N's Cholesky factor, Gᵀ (p, n), Z = N⁻¹ G and small = I + C Gᵀ Z."""
    y = _cholesky_solve(factor, rhs.reshape(-1, 1)).reshape(-1)
    return y - z @ np.linalg.solve(small, coupling @ (gradients_t @ y))


# At 60 (up to session 28), 5 QPs on 4 of core_solve's 16 paths of 1,000 waypoints planned in under 10 s stopped at
# the cap unconverged (first QPs: 8,400–8,900 rows, a few hundred held from the start, the rest joining in many
# rounds), each then solved again with every row held: 75–93 ms, then 152–211 ms. At 100, 4 of the 5 converge lazily
# in 68–97 iterations (86–150 ms); the plans of the 20 paths at 1,000 and at 200 waypoints are the same to 6 digits
# (bench/RESULTS.md, session 29)
_IPM_MAX_ITERATIONS = 100
# Gondzio's multiple centrality correctors: at most this many a step, each aimed at the step `_CORRECTOR_REACH` times
# longer, kept where the step grows by `_CORRECTOR_GAIN` of that; none where the step is `_CORRECTED_ENOUGH` already
_CENTRALITY_CORRECTORS = 1
_CORRECTOR_REACH = 1.5
_CORRECTOR_GAIN = 0.1
_CORRECTED_ENOUGH = 0.95
_CENTRAL_LOW, _CENTRAL_HIGH = 0.1, 10.0
_STEP_FRACTION = 0.99
_ACCEPTABLE = 1e-6
# A row left out is held once an iterate within this of every test breaks it (from the first iterates on: the
# interior point's own tests start near 1 at u = 0). Over the recorded QPs of 5 tool paths of 200 waypoints and
# one of 1,000 (bench/RESULTS.md, session 25): 871 / 986 interior-point iterations at 10, 954 / 1,013 at 1 and 1,089 /
# 1,057 at 0.1, against 884 / 973 at every iterate, whose tests of the rows left out cost more than they saved
_HOLD_CHECK_AT = 10.0
_HOLD_TOLERANCE = 1e-6  # a row left out counts as kept up to this (DAQP's own primal tolerance)
# A row that joins takes the slack max(its own, this) and the multiplier max(μ, _ADDED_MU) / slack: about the
# central path at the iterate (0.01 / 1e-3 and 1 / 0.1 took 1–3 % more iterations on the same QPs)
_ADDED_SLACK = 0.1
_ADDED_MU = 1e-2


def interior_point(
    qp: BandedQp, tolerance: float = 1e-8, duals: np.ndarray | None = None, held: np.ndarray | None = None
) -> BandedSolution | None:
    """Mehrotra's predictor-corrector interior point on `qp` (compiled: `_interior_point`), from u = 0, σ = 1 and
    unit slacks, with up to `_CENTRALITY_CORRECTORS` of Gondzio's correctors a step (each solve reuses the step's
    factor: on the banded QPs of a 200- / 1,000-waypoint tool path, 325 → 300 / 1,125 → 982 iterations in all, the
    steps the same to 2e-5 of their largest entry, bench/RESULTS.md session 23); None when it does not converge
    within `_IPM_MAX_ITERATIONS` or its normal equations are not positive definite, unless an iterate came within
    `_ACCEPTABLE` of every test (then the last such one: near the end the normal equations lose the digits the dual
    needs). Converged: primal and dual residuals at most `tolerance` (dual relative to s = max(1, |cost|∞), σ's also
    to the price) and the complementarity gap sᵀλ at most tolerance·s.

    `duals` (m,): the multipliers the rows are expected to take (the last SQP iteration's QP's), each row's
    starting multiplier at least that (else 1; 8.1 % fewer iterations over 20 tool paths of 200 waypoints,
    bench/RESULTS.md, session 24).

    `held` (m,): the rows the iteration holds from the start (None: all). Each other row joins the iteration at the
    first iterate within `_HOLD_CHECK_AT` of every test that breaks it by more than `_HOLD_TOLERANCE`, and the
    iteration goes on from there, so a converged solution keeps every row. A solution that stopped at `_ACCEPTABLE`
    (not `converged`) may break a row left out: the caller checks. Only rows near their bound are tested at an iterate
    (`_broken_rows`), so the rows left out cost little while they stay out."""
    m = qp.starts.size
    prior = np.zeros(m) if duals is None else duals
    if prior.shape != (m,):
        raise ValueError(f"{prior.size} duals for {m} rows")
    held = np.ones(m, dtype=np.bool_) if held is None else held
    if held.shape != (m,):
        raise ValueError(f"{held.size} held flags for {m} rows")  # the compiled loop does not check its indices
    status, u, sigma, row_multipliers, _, iterations = _interior_point(
        qp.band, qp.low_rank, qp.coupling, qp.cost, qp.price, qp.sigma_curvature, qp.u_lower, qp.u_upper,
        qp.starts.astype(np.int64), qp.values, qp.elastic, qp.row_lower, qp.row_upper, tolerance, _ACCEPTABLE,
        _IPM_MAX_ITERATIONS, _CENTRALITY_CORRECTORS, prior, held.astype(np.bool_), _HOLD_CHECK_AT, _HOLD_TOLERANCE,
    )
    if status == 2:
        return None
    return BandedSolution(u, sigma, row_multipliers, iterations, status == 0)


@njit(cache=True)
def largest_eigenvalue(band: np.ndarray, iterations: int = 30) -> float:
    """The largest |eigenvalue| of the symmetric banded matrix, by power iteration from a fixed start (within a few
    per cent: it sets a floor, relative to it)."""
    n = band.shape[0]
    x = np.ones(n) / np.sqrt(n)
    x[::2] *= -1.0
    estimate = 0.0
    for _ in range(iterations):
        y = band_product(band, x)
        norm = np.sqrt(np.sum(y * y))
        if norm == 0.0:
            return 0.0
        estimate, x = norm, y / norm
    return estimate


def convex_coupling(band: np.ndarray, gradients: np.ndarray, phi: np.ndarray, margin: float) -> np.ndarray:
    """Φ′ (p, p) closest to `phi` such that M + G Φ′ Gᵀ ≥ margin·M, for M the positive definite banded `band`
    (n, 2w + 1) and G = `gradients` (n, p).

    With S = Gᵀ M⁻¹ G = L Lᵀ, the eigenvalues of M⁻¹ (M + G Φ Gᵀ) other than 1 are 1 + eig(Lᵀ Φ L): those below
    margin − 1 are raised to it, which changes G Φ Gᵀ only along the directions that made the sum indefinite, by as
    little as the M-metric allows. Where S is singular (G not of full rank) Φ is clipped to positive semidefinite."""
    positive, m_inverse_g = _positive_definite_solve(band, np.ascontiguousarray(gradients))
    if not positive:
        return _psd(phi)
    s = gradients.T @ m_inverse_g
    try:
        lower = np.linalg.cholesky(0.5 * (s + s.T))
    except np.linalg.LinAlgError:
        return _psd(phi)
    values, vectors = np.linalg.eigh(lower.T @ phi @ lower)
    if values.min() >= margin - 1.0:
        return phi
    clipped = (vectors * np.maximum(values, margin - 1.0)) @ vectors.T
    inverse = np.linalg.inv(lower)
    out = inverse.T @ clipped @ inverse
    return 0.5 * (out + out.T)


def _psd(matrix: np.ndarray) -> np.ndarray:
    values, vectors = np.linalg.eigh(matrix)
    return (vectors * np.maximum(values, 0.0)) @ vectors.T


def negative_eigenpairs(blocks: np.ndarray, state_curvature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each span block's negative eigenvalue (S, K) (0 where it has none) and its unit eigenvector (S, K, 7), so
    that λ u uᵀ is the block's negative part V min(Λ, 0) Vᵀ, what `numpy.linalg.eigh` of every block gives. The
    blocks (S, K, 7, 7) over (h, p0, v0, a0, p1, v1, a1) have for their state part a multiple w_k ≥ 0 of the span's
    jerk-energy curvature E_s (`state_curvature` (S, 6, 6), positive semidefinite, shared by the joints), as
    `condensed_qp.local_terms` makes them. By Cauchy's interlacing such a block has at most one negative eigenvalue;
    in the basis of E_s's eigenvectors (one 6 × 6 eigendecomposition a span, not K of 7 × 7) the block is an
    arrowhead matrix, whose least eigenvalue is the root of its secular equation (`_arrowhead_eigenpairs`).
    The 5,994 blocks of a 1,000-waypoint random walk: 24.8 ms by numpy's eigh of each, 6.2 ms so (3.5 of them the
    6 × 6 eigh), the same parts to 2.2e-15 of each block's largest entry."""
    _, vectors = np.linalg.eigh(state_curvature)
    return _arrowhead_eigenpairs(blocks, vectors)


@njit(cache=True)
def _arrowhead_eigenpairs(blocks: np.ndarray, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`negative_eigenpairs` from the eigenvectors (S, 6, 6) of each span's E_s (columns)."""
    n_spans, dof = blocks.shape[0], blocks.shape[1]
    values = np.zeros((n_spans, dof))
    eigenvectors = np.zeros((n_spans, dof, 7))
    c = np.empty(6)
    d = np.empty(6)
    for s in range(n_spans):
        q = vectors[s]
        for k in range(dof):
            block = blocks[s, k]
            a = block[0, 0]
            scale = abs(a)
            for i in range(6):  # the arrowhead: c = Qᵀb, d_i = q_iᵀ C q_i
                ci, di = 0.0, 0.0
                for j in range(6):
                    ci += q[j, i] * block[0, 1 + j]
                    row = 0.0
                    for m in range(6):
                        row += block[1 + j, 1 + m] * q[m, i]
                    di += q[j, i] * row
                c[i], d[i] = ci, di
                scale = max(scale, abs(ci), abs(di))
            if scale == 0.0:
                continue
            lam = _least_arrowhead_eigenvalue(a, c, d, scale)
            if lam >= 0.0:
                continue
            norm = 1.0
            for i in range(6):
                vi = c[i] / (lam - d[i]) if c[i] != 0.0 else 0.0
                d[i] = vi  # reused: the eigenvector's part in the basis Q
                norm += vi * vi
            norm = np.sqrt(norm)
            u = eigenvectors[s, k]
            u[0] = 1.0 / norm
            for j in range(6):
                total = 0.0
                for i in range(6):
                    total += q[j, i] * d[i]
                u[1 + j] = total / norm
            values[s, k] = lam
    return values, eigenvectors


def negative_band(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, values: np.ndarray, vectors: np.ndarray
) -> np.ndarray:
    """B₋ = Σ Wᵀ (λ u uᵀ) W (S, 2·HALF_WIDTH + 1), `reduced_objective`'s band of the blocks' negative parts, from
    their eigenpairs (`negative_eigenpairs`: values (S, K), vectors (S, K, 7)). Each part has rank one, so its share
    is λ g gᵀ with g = Wᵀu: the row that `hull_rows` makes of a local gradient u, and the sum is the Aᵀ diag(λ) A of
    `normal_matrix`. Against the general Xᵀ C X of `reduced_objective`: 8.8 → 3.0 ms on a 1,000-waypoint random
    walk, 1.74 → 0.55 ms at 200 (`hull_rows` and `normal_matrix` as written out by hand: 2.6 and 0.51 ms), the same
    band to 1e-12 of its largest entry."""
    n_spans = spans.size
    w = HALF_WIDTH
    s_idx, k_idx = np.nonzero(values)
    rows, _ = hull_rows(spans, sensitivity, offset, s_idx, k_idx, vectors[s_idx, k_idx])
    starts = s_idx - 1 - REACH  # `hull_rows`' first column
    lower = normal_matrix(np.zeros((n_spans, 2 * w + 1)), np.zeros(n_spans), starts, rows, values[s_idx, k_idx])
    band = np.zeros((n_spans, 2 * w + 1))
    for d in range(min(w, n_spans - 1) + 1):  # lower[j, d] is entry (j + d, j)
        band[: n_spans - d, w + d] = lower[: n_spans - d, d]
        band[d:, w - d] = lower[: n_spans - d, d]
    return band


@njit(cache=True)
def _least_arrowhead_eigenvalue(a: float, c: np.ndarray, d: np.ndarray, scale: float) -> float:
    """The least eigenvalue of [[a, cᵀ], [c, diag(d)]] where it is below 0 and below every d_i (0 otherwise): the
    root of f(λ) = a − λ − Σ c_i² / (d_i − λ), which falls on (−∞, min d), where f is decreasing and concave. Newton's
    method from the bracket's left end: its first step lands right of the root (concavity), from where it converges
    monotonically; a step that leaves the bracket bisects it instead. To the last bits of the matrix's `scale`."""
    top = 0.0
    norm = 0.0
    for i in range(6):
        top = min(top, d[i])
        norm += c[i] * c[i]
    if norm == 0.0:  # diagonal: its least eigenvalue a or one of d (rounding of E's zeros), taken as 0
        return a if a < top else 0.0
    low = min(a, top) - np.sqrt(norm) - 1e-300  # every eigenvalue of the arrowhead is at least this
    high = top
    x = low
    for _ in range(100):
        f, slope = a - x, -1.0
        for i in range(6):
            gap = d[i] - x
            if gap <= 0.0:  # x rounded onto min d ≤ 0: an eigenvalue of rounding size, taken as 0
                return 0.0
            ratio = c[i] / gap
            f -= c[i] * ratio
            slope -= ratio * ratio
        if f > 0.0:
            low = x
        else:
            high = x
        newton = f / slope
        if abs(newton) <= 1e-15 * max(abs(x), 1e-15 * scale):
            break
        x -= newton
        if not low < x < high:
            x = 0.5 * (low + high)
    return x if x < top else 0.0


@njit(cache=True)
def positive_definite(band: np.ndarray) -> bool:
    """Whether the symmetric banded matrix (n, 2w + 1) is positive definite (a banded Cholesky succeeds)."""
    return _positive_definite_less(band, band, 0.0)


@njit(cache=True)
def _positive_definite_less(band: np.ndarray, part: np.ndarray, factor: float) -> bool:
    """Whether band − factor·part (both (n, 2w + 1), symmetric) is positive definite, without forming it."""
    return _cholesky(_lower_columns(band, part, factor))


@njit(cache=True)
def _positive_definite_solve(band: np.ndarray, rhs: np.ndarray) -> tuple[bool, np.ndarray]:
    """M⁻¹ rhs (n, p) for the symmetric banded M (n, 2w + 1), and whether M is positive definite (else rhs as it
    is)."""
    lower = _lower_columns(band, band, 0.0)
    if not _cholesky(lower):
        return False, rhs.copy()
    return True, _cholesky_solve(lower, rhs)


@njit(cache=True)
def _lower_columns(band: np.ndarray, part: np.ndarray, factor: float) -> np.ndarray:
    """The lower triangle of band − factor·part (both (n, 2w + 1)) in `_cholesky`'s layout (n, kd + 1), entry
    (j + d, j) at [j, d], kd = min(w, n − 1) (LAPACK wants at most n − 1 subdiagonals)."""
    n = band.shape[0]
    w = (band.shape[1] - 1) // 2
    kd = min(w, n - 1)
    lower = np.zeros((n, kd + 1))
    for j in range(n):
        for d in range(min(kd, n - 1 - j) + 1):
            lower[j, d] = band[j + d, w - d] - factor * part[j + d, w - d]
    return lower


def convexified(band: np.ndarray, negative_band: np.ndarray, steps: int = 10) -> tuple[np.ndarray, float]:
    """B_θ = B − (1 − θ)·B₋ (n, 2w + 1) for the largest θ in [0, 1] (to 2^−steps) at which it is positive definite,
    and θ. B₋ is the part of B that the span blocks' negative eigenvalues make (`reduced_objective` of the blocks'
    negative parts), so B − B₋ = Σ Wᵀ H⁺ W is positive semidefinite: θ = 0 always qualifies (the caller adds the
    floor), θ = 1 is B itself, and in between only the negative local curvature is scaled down, as little as keeps
    the sum convex. B is banded and so is B_θ: no eigenvectors (a long tool path's B had 100–300 eigenvalues below
    0, too many for a low-rank correction)."""
    if positive_definite(band):
        return band, 1.0
    low, high = 0.0, 1.0
    for _ in range(steps):
        middle = 0.5 * (low + high)
        if _positive_definite_less(band, negative_band, 1.0 - middle):
            low = middle
        else:
            high = middle
    return band - (1.0 - low) * negative_band, low
