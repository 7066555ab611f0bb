"""The SQP's QP condensed onto its independent variables, assembled span by span in compiled loops (numba).

The QP's variables are the spans' relative steps u_s (Δh_s = h_s·u_s) and the steps of the knot positions that
are no waypoint, u = (u_spans (S), u_positions (F·K), position of free knot f and joint k at S + f·K + k). The
inner knots' velocity and acceleration steps follow from the linearised C⁴ conditions, per joint,

    Δz_k = X_k u + o_k       X_k (n_z, n_u), o_k (n_z,), n_z = 2(S − 1) (knot m's velocity at 2(m − 1),
                                                                          its acceleration at 2(m − 1) + 1),

from one banded LU (`span_kernel.continuity_band`, the same matrix for every joint). Every span and joint then
has a local map W (7, n_u) from u to its local step (Δh_s, Δp0, Δv0, Δa0, Δp1, Δv1, Δa1) in true units, and the
reduced Hessian, gradient and constraint rows are sums of small products over the spans: the cost of one QP is
linear in S·n_u, with no sparse-matrix machinery.

Every function here takes arrays and returns arrays; `sqp` owns the meaning of the iterate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trajplan.core.span_kernel import (
    EQUATION_ROWS,
    band_factor,
    band_solve,
    continuity_band,
    continuity_coefficients,
)


class ContinuityFactor:
    """The LU factors of a `continuity_band` matrix (`span_kernel.band_factor`: LAPACK's banded LU with partial
    pivoting), for solves with it and its transpose."""

    def __init__(self, band: np.ndarray) -> None:
        lu = np.array(band, dtype=float, order="C")
        pivots, singular = band_factor(lu)
        self._take(lu, pivots, singular)

    @classmethod
    def of_factors(cls, lu: np.ndarray, pivots: np.ndarray, singular: int) -> ContinuityFactor:
        """The factor `band_factor` already made (in `lu`, with its `pivots` and first zero pivot `singular`)."""
        factor = cls.__new__(cls)
        factor._take(lu, pivots, singular)
        return factor

    def _take(self, lu: np.ndarray, pivots: np.ndarray, singular: int) -> None:
        if singular:
            raise np.linalg.LinAlgError(f"the continuity system is singular (pivot {singular} is 0)")
        self.lu, self.pivots = lu, pivots

    def solve(self, rhs: np.ndarray, transposed: bool = False, overwrite: bool = False) -> np.ndarray:
        """The solution (n, m) for every column of `rhs` (n, m) at once; with `overwrite`, in `rhs` itself where it
        is a C-ordered float array (the sensitivities' right-hand sides: 4 MB at 200 waypoints, not copied)."""
        if not (overwrite and rhs.dtype == np.float64 and rhs.flags.c_contiguous):
            rhs = np.array(rhs, dtype=float, order="C")
        return band_solve(self.lu, self.pivots, rhs, transposed)


@njit(cache=True)
def condensed_objective(
    spans: np.ndarray, d_state: np.ndarray, d_h: np.ndarray, rows: np.ndarray, weights: np.ndarray,
    dd_h: np.ndarray, dd_h_state: np.ndarray, energy_dd_h: np.ndarray, energy_dd_h_state: np.ndarray,
    energy_dd_state: np.ndarray, energy_d_h: np.ndarray, energy_d_state: np.ndarray, energy_weight: np.ndarray,
    free_slot: np.ndarray, n_u: int, through_duration: float,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, np.ndarray, float,
]:
    """The condensed QP's objective around an iterate in one compiled call: `local_terms`, the continuity band
    (`span_kernel.continuity_band`) and its LU, the sensitivities X (K, n_z, n_u) and offsets o (K, n_z) from
    `sensitivity_rhs`, and `reduced_objective`. Returns (blocks, local_gradients, energy_gradients, lu, pivots,
    first zero pivot (0: none), row_scale, X, o, hessian, cost, gradients, gradient, offset_slope); with one span
    the factor's arrays are empty and X, o have no rows. The kernel's arrays as in SpanTerms; the steps are those
    of the separate calls, so the results are the same to the last bit."""
    blocks, local_gradients, energy_gradients = local_terms(
        weights, dd_h, dd_h_state, energy_dd_h, energy_dd_h_state, energy_dd_state, energy_d_h, energy_d_state,
        energy_weight,
    )
    n_spans, dof = spans.size, rows.shape[1]
    n_z = 2 * (n_spans - 1)
    lu, pivots, singular, row_scale = np.zeros((0, 0)), np.zeros(0, dtype=np.int64), 0, np.zeros(0)
    sensitivity, offset = np.zeros((dof, n_z, n_u)), np.zeros((dof, n_z))
    if n_spans > 1:
        lu, row_scale = continuity_band(d_state)
        pivots, singular = band_factor(lu)
        if singular:
            return (blocks, local_gradients, energy_gradients, lu, pivots, singular, row_scale, sensitivity, offset,
                    np.zeros((n_u, n_u)), np.zeros(n_u), np.zeros((n_u, dof + 1)), np.zeros(n_u), 0.0)
        solved = band_solve(lu, pivots, sensitivity_rhs(spans, d_state, d_h, rows, row_scale, free_slot, n_u,
                                                        n_spans), False)
        for z in range(n_z):  # solved (n_z, K·(n_u + 1)): joint k's X columns, then its offset
            for k in range(dof):
                for j in range(n_u):
                    sensitivity[k, z, j] = solved[z, k * (n_u + 1) + j]
                offset[k, z] = solved[z, k * (n_u + 1) + n_u]
    hessian, cost, gradients, gradient, offset_slope = reduced_objective(
        spans, sensitivity, offset, free_slot, blocks, local_gradients, energy_gradients, through_duration
    )
    return (blocks, local_gradients, energy_gradients, lu, pivots, singular, row_scale, sensitivity, offset,
            hessian, cost, gradients, gradient, offset_slope)


@njit(cache=True)
def sensitivity_rhs(
    spans: np.ndarray, value: np.ndarray, d_h: np.ndarray, rows: np.ndarray, row_scale: np.ndarray,
    free_slot: np.ndarray, n_u: int, period: int,
) -> np.ndarray:
    """(n_z, K·(n_u + 1)): for joint k, columns k·(n_u + 1) .. + n_u − 1 are −(scaled ∂c/∂u) and the last one is
    −(scaled c), so that the factor's solve gives X_k and o_k. value (S, R, 6), d_h and rows (S, K, R) from the
    span kernel; free_slot (S + 1,): the free knot's index f, −1 for a waypoint. Span j's column is j mod `period`:
    S for the whole X; a shorter period sums the spans that far apart into one column (`banded_qp`'s probes, with
    n_u = period and no free knots)."""
    n_spans, dof = spans.size, rows.shape[1]
    n_z = 2 * (n_spans - 1)
    width = n_u + 1
    rhs = np.zeros((n_z, dof * width))
    for knot in range(1, n_spans):
        for q in range(2):
            row = 2 * (knot - 1) + q
            end_row, start_row = EQUATION_ROWS[q, 0], EQUATION_ROWS[q, 1]
            scale = row_scale[row]
            coefficients = continuity_coefficients(value, knot, q)
            for k in range(dof):
                base = k * width
                rhs[row, base + (knot - 1) % period] -= scale * d_h[knot - 1, k, end_row] * spans[knot - 1]
                rhs[row, base + knot % period] += scale * d_h[knot, k, start_row] * spans[knot]
                for m in range(3):
                    slot = free_slot[knot - 1 + m]
                    if slot >= 0:
                        rhs[row, base + n_spans + slot * dof + k] -= scale * coefficients[m, 0]
                residual = rows[knot - 1, k, end_row] - rows[knot, k, start_row]
                rhs[row, base + n_u] -= scale * residual
    return rhs


@njit(cache=True)
def knot_state_steps(sensitivity: np.ndarray, offset: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(K, n_z): every inner knot state's step X_k u + o_k at the independent step `u` (n_u,), true units. Summed
    in order (not by BLAS, whose order differs): the continuity multipliers follow from these, and rounding there
    changes later iterates."""
    dof, n_z, n_u = sensitivity.shape
    out = np.empty((dof, n_z))
    for k in range(dof):
        for z in range(n_z):
            total = 0.0
            for j in range(n_u):
                total += sensitivity[k, z, j] * u[j]
            out[k, z] = total + offset[k, z]
    return out


@njit(cache=True)
def _local_step(
    s: int, k: int, spans: np.ndarray, knot_states: np.ndarray, free_slot: np.ndarray, u: np.ndarray,
    out: np.ndarray,
) -> None:
    """out (7,) = W u + offset of span s and joint k (the local map of the module docstring), without forming W,
    from `knot_states` (K, n_z) = `knot_state_steps` at u."""
    n_spans, dof = spans.size, knot_states.shape[0]
    out[:] = 0.0
    out[0] = spans[s] * u[s]
    for end in range(2):
        knot = s + end
        slot = free_slot[knot]
        if slot >= 0:
            out[1 + 3 * end] = u[n_spans + slot * dof + k]
        if 1 <= knot <= n_spans - 1:
            for c in range(2):
                out[2 + 3 * end + c] = knot_states[k, 2 * (knot - 1) + c]


@njit(cache=True)
def _add_mapped_row(
    s: int, k: int, spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    derivative: np.ndarray, out: np.ndarray,
) -> float:
    """Add derivativeᵀ W (n_u,) of span s and joint k (its local map) to `out` and return derivativeᵀ offset: a
    row with local gradient `derivative` (7,) in u, without forming W."""
    n_spans, dof, n_u = spans.size, sensitivity.shape[0], sensitivity.shape[2]
    out[s] += derivative[0] * spans[s]
    along_offset = 0.0
    for end in range(2):
        knot = s + end
        slot = free_slot[knot]
        if slot >= 0:
            out[n_spans + slot * dof + k] += derivative[1 + 3 * end]
        if 1 <= knot <= n_spans - 1:
            for c in range(2):
                z = 2 * (knot - 1) + c
                d = derivative[2 + 3 * end + c]
                for j in range(n_u):
                    out[j] += d * sensitivity[k, z, j]
                along_offset += d * offset[k, z]
    return along_offset


@njit(cache=True)
def local_terms(
    weights: np.ndarray, dd_h: np.ndarray, dd_h_state: np.ndarray, energy_dd_h: np.ndarray,
    energy_dd_h_state: np.ndarray, energy_dd_state: np.ndarray, energy_d_h: np.ndarray, energy_d_state: np.ndarray,
    energy_weight: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per span and joint, over the local variables (h, p0, v0, a0, p1, v1, a1) in true units: the Lagrangian's
    Hessian (S, K, 7, 7) (the rows weighted by `weights` (S, K, R), the jerk energies by `energy_weight` (K,)),
    the objective's gradient (S, K, 7) and the jerk energy's (S, K, 7). The kernel's arrays as in SpanTerms."""
    n_spans, dof, n_rows = weights.shape
    blocks = np.zeros((n_spans, dof, 7, 7))
    gradients = np.zeros((n_spans, dof, 7))
    energy_gradients = np.zeros((n_spans, dof, 7))
    for s in range(n_spans):
        for k in range(dof):
            ew = energy_weight[k]
            hh = energy_dd_h[s, k] * ew
            for r in range(n_rows):
                hh += weights[s, k, r] * dd_h[s, k, r]
            blocks[s, k, 0, 0] = hh
            for j in range(6):
                hz = energy_dd_h_state[s, k, j] * ew
                for r in range(n_rows):
                    hz += weights[s, k, r] * dd_h_state[s, r, j]
                blocks[s, k, 0, 1 + j] = hz
                blocks[s, k, 1 + j, 0] = hz
                for i in range(6):
                    blocks[s, k, 1 + i, 1 + j] = energy_dd_state[s, i, j] * ew
                energy_gradients[s, k, 1 + j] = energy_d_state[s, k, j]
            energy_gradients[s, k, 0] = energy_d_h[s, k]
            for j in range(7):
                gradients[s, k, j] = energy_gradients[s, k, j] * ew
    return blocks, gradients, energy_gradients


@njit(cache=True)
def _local_indices(
    s: int, k: int, spans: np.ndarray, offset: np.ndarray, free_slot: np.ndarray, z_index: np.ndarray,
    u_index: np.ndarray, u_scale: np.ndarray, local_offset: np.ndarray,
) -> None:
    """Where span s's local variables (h, p0, v0, a0, p1, v1, a1) of joint k sit, written into the (7,) arrays
    given: each one's knot-state index `z_index` (−1 if none), its u index `u_index` with its scale `u_scale` (a
    span: h_s; a free position: 1; else −1 and 0), its offset `local_offset`. Filled in place: the reduced
    objective asks for them once per span and joint, and these four new arrays each time, with the one
    `add_knot_state_terms` made, were more than a quarter of its time (12 waypoints: 38.4 → 27.5 µs a call)."""
    n_spans, dof = spans.size, offset.shape[0]
    z_index[:] = -1
    u_index[:] = -1
    u_scale[:] = 0.0
    local_offset[:] = 0.0
    u_index[0], u_scale[0] = s, spans[s]
    for end in range(2):
        knot = s + end
        slot = free_slot[knot]
        if slot >= 0:
            u_index[1 + 3 * end], u_scale[1 + 3 * end] = n_spans + slot * dof + k, 1.0
        if 1 <= knot <= n_spans - 1:
            for c in range(2):
                z_index[2 + 3 * end + c] = 2 * (knot - 1) + c
                local_offset[2 + 3 * end + c] = offset[k, 2 * (knot - 1) + c]


# A span's knot-state variables are its two knots' velocities and accelerations: 2(s − 1) … 2s + 1
_COUPLING_BAND = 3


@njit(cache=True)
def _banded_product(band: np.ndarray, x: np.ndarray) -> np.ndarray:
    """C X (n, m) for C (n, n) stored by diagonals, band (n, 2w + 1) with C[i, j] = band[i, j − i + w]."""
    n, m = x.shape
    width = (band.shape[1] - 1) // 2
    out = np.zeros((n, m))
    for i in range(n):
        for d in range(-width, width + 1):
            j = i + d
            value = band[i, d + width]
            if 0 <= j < n and value != 0.0:
                for c in range(m):
                    out[i, c] += value * x[j, c]
    return out


@njit(cache=True)
def add_knot_state_terms(
    block: np.ndarray, gradient: np.ndarray, energy_gradient: np.ndarray, z_index: np.ndarray,
    local_offset: np.ndarray, linear: np.ndarray, slope_rows: np.ndarray, energy_rows: np.ndarray,
    coupling: np.ndarray, block_offsets: np.ndarray,
) -> float:
    """One span and joint's share of the reduced objective's knot-state rows: its block (7, 7) times the local
    offset into `linear`, its gradient (7,) into `slope_rows`, its jerk energy's gradient (7,) into `energy_rows`
    and its block's knot-state entries into the band `coupling` (n_z, 7), C[za, zb] at [za, zb − za + 3], each at
    the local variables' knot-state indices `z_index` (7,) (−1: none). Writes the block times the local offset
    into `block_offsets` (7,) and returns the gradient along it."""
    block_offsets[:] = 0.0
    slope = 0.0
    for a in range(7):
        for b in range(7):
            block_offsets[a] += block[a, b] * local_offset[b]
        slope += gradient[a] * local_offset[a]
        za = z_index[a]
        if za >= 0:
            linear[za] += block_offsets[a]
            slope_rows[za] += gradient[a]
            energy_rows[za] += energy_gradient[a]
            for b in range(7):
                if z_index[b] >= 0:
                    coupling[za, z_index[b] - za + _COUPLING_BAND] += block[a, b]
    return slope


@njit(cache=True)
def reduced_objective(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    blocks: np.ndarray, local_gradients: np.ndarray, energy_gradients: np.ndarray, through_duration: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The QP's objective in u: Hessian Σ Wᵀ B W (n_u, n_u), linear term Σ Wᵀ (g + B o) (n_u,), the gradients
    of T and of each joint's jerk energy E_k in u (n_u, K + 1) for the global curvature, the objective's gradient
    in u (n_u,) and its change along the offset, Σ gᵀo. blocks (S, K, 7, 7): the Lagrangian's Hessian per span
    and joint in its local variables (true units); local_gradients (S, K, 7): the objective's; energy_gradients
    (S, K, 7): E_k's.

    Per joint, the local rows of W that are knot states are rows of X_k, so their part of the sum is X_kᵀ C_k X_k
    with C_k (n_z, n_z) banded, gathered from the blocks: one matrix product per joint, not one per span; the
    span and free-position rows are unit vectors (scaled), added where they are. C_k couples the states of one
    span's two knots only (indices at most `_COUPLING_BAND` apart), so C_k X_k is a banded product."""
    n_spans, dof, n_u = spans.size, sensitivity.shape[0], sensitivity.shape[2]
    n_z = sensitivity.shape[1]
    hessian = np.zeros((n_u, n_u))
    cost = np.zeros(n_u)
    gradient = np.zeros(n_u)
    gradients = np.zeros((n_u, dof + 1))
    offset_slope = 0.0
    for s in range(n_spans):
        gradient[s] += through_duration * spans[s]
        gradients[s, 0] = spans[s]
    z_index, u_index = np.empty(7, dtype=np.int64), np.empty(7, dtype=np.int64)
    u_scale, local_offset, block_offsets = np.empty(7), np.empty(7), np.empty(7)
    for k in range(dof):
        coupling = np.zeros((n_z, 2 * _COUPLING_BAND + 1))  # row za, column zb − za + band
        linear = np.zeros(n_z)  # Σ B o over the knot-state rows
        slope_rows = np.zeros(n_z)
        energy_rows = np.zeros(n_z)
        for s in range(n_spans):
            _local_indices(s, k, spans, offset, free_slot, z_index, u_index, u_scale, local_offset)
            block = blocks[s, k]
            slope = add_knot_state_terms(
                block, local_gradients[s, k], energy_gradients[s, k], z_index, local_offset, linear, slope_rows,
                energy_rows, coupling, block_offsets,
            )
            offset_slope += slope
            for a in range(7):
                if z_index[a] < 0 and u_index[a] >= 0:
                    ua, wa = u_index[a], u_scale[a]
                    cost[ua] += wa * block_offsets[a]
                    gradient[ua] += wa * local_gradients[s, k, a]
                    gradients[ua, 1 + k] += wa * energy_gradients[s, k, a]
                    for b in range(7):
                        if u_index[b] >= 0:
                            hessian[ua, u_index[b]] += wa * block[a, b] * u_scale[b]
                        elif z_index[b] >= 0:  # a span or position row against a knot-state row, both ways
                            row = sensitivity[k, z_index[b]]
                            for j in range(n_u):
                                value = wa * block[a, b] * row[j]
                                hessian[ua, j] += value
                                hessian[j, ua] += value
        x = np.ascontiguousarray(sensitivity[k])
        hessian += x.T @ _banded_product(coupling, x)
        cost += x.T @ linear
        gradient += x.T @ slope_rows
        gradients[:, 1 + k] += x.T @ energy_rows
    return hessian, cost + gradient, gradients, gradient, offset_slope


@njit(cache=True)
def qp_arrays(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    row_spans: np.ndarray, row_joints: np.ndarray, row_derivatives: np.ndarray, row_values: np.ndarray,
    velocity_limit: np.ndarray, acceleration_limit: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray,
    knot_lower: np.ndarray, knot_upper: np.ndarray, knot_held: np.ndarray, bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DAQP's rows and bounds over (u, σ) (σ ≥ 0 the elastic slack of the hull rows, priced by the caller):
    rows (M + H, n_u + 1), upper and lower (n_u + 1 + M + H,) with the n_u + 1 simple bounds first (u's box
    `u_lower`/`u_upper`, then σ's), then the M held hull rows (value `row_values` (M,), signed and limit-relative,
    with `row_derivatives` (M, 7) in the local variables), then the H inner-knot velocity and acceleration bounds
    that `knot_held` (n_k,) holds, of the n_k = 2(S − 1)K in layout order (every velocity, knot-major, then every
    acceleration; `knot_lower`/`knot_upper` their box in limit units, as the full-space QP has it): each the knot
    state's step in limit units, rows · u + offset (`knot_steps`)."""
    n_spans, dof, n_u = spans.size, sensitivity.shape[0], sensitivity.shape[2]
    m = row_spans.size
    n_knot = 2 * (n_spans - 1) * dof
    slot = np.cumsum(knot_held.astype(np.int64)) - 1  # each held knot state's row after the hull rows
    n_held = int(slot[-1]) + 1 if n_knot > 0 else 0
    rows = np.zeros((m + n_held, n_u + 1))
    upper = np.empty(n_u + 1 + m + n_held)
    lower = np.empty(n_u + 1 + m + n_held)
    lower[:n_u], upper[:n_u] = u_lower, u_upper
    lower[n_u], upper[n_u] = 0.0, np.inf
    for i in range(m):
        along_offset = _add_mapped_row(
            row_spans[i], row_joints[i], spans, sensitivity, offset, free_slot, row_derivatives[i], rows[i]
        )
        rows[i, n_u] = -1.0
        upper[n_u + 1 + i] = bound - row_values[i] - along_offset
        lower[n_u + 1 + i] = -np.inf
    half = n_knot // 2
    for knot in range(1, n_spans):
        for k in range(dof):
            for c in range(2):
                index = c * half + (knot - 1) * dof + k
                if not knot_held[index]:
                    continue
                z = 2 * (knot - 1) + c
                limit = velocity_limit[k] if c == 0 else acceleration_limit[k]
                row = m + slot[index]
                for j in range(n_u):
                    rows[row, j] = sensitivity[k, z, j] / limit
                knot_offset = offset[k, z] / limit
                upper[n_u + 1 + row] = knot_upper[index] - knot_offset
                lower[n_u + 1 + row] = knot_lower[index] - knot_offset
    return rows, upper, lower


@njit(cache=True)
def knot_steps(knot_states: np.ndarray, velocity_limit: np.ndarray, acceleration_limit: np.ndarray) -> np.ndarray:
    """(n_k,): the inner knots' velocity and acceleration steps `knot_states` (K, n_z) (`knot_state_steps`) in limit
    units and layout order (`qp_arrays`)."""
    dof, n_z = knot_states.shape
    half = n_z // 2 * dof
    out = np.empty(2 * half)
    for k in range(dof):
        for z in range(n_z):
            c = z % 2
            limit = velocity_limit[k] if c == 0 else acceleration_limit[k]
            out[c * half + (z // 2) * dof + k] = knot_states[k, z] / limit
    return out


@njit(cache=True)
def full_step(
    step_u: np.ndarray, n_spans: int, knot_states: np.ndarray, velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
) -> np.ndarray:
    """The step in the QP's variable order (`sqp._Layout`: the S spans, the inner knots' velocities and
    accelerations in limit units, the free positions) from the condensed step `step_u` (S + F·K,: the spans, then
    the free positions) and its knot states' steps (K, n_z) (`knot_state_steps`; `knot_steps` orders them)."""
    knots = knot_steps(knot_states, velocity_limit, acceleration_limit)
    out = np.empty(step_u.size + knots.size)
    out[:n_spans] = step_u[:n_spans]
    out[n_spans : n_spans + knots.size] = knots
    out[n_spans + knots.size :] = step_u[n_spans:]
    return out


@njit(cache=True)
def knot_state_residual(
    spans: np.ndarray, knot_states: np.ndarray, free_slot: np.ndarray, blocks: np.ndarray,
    local_gradients: np.ndarray, step: np.ndarray, row_spans: np.ndarray, row_joints: np.ndarray,
    row_derivatives: np.ndarray, row_multipliers: np.ndarray, bound_multipliers: np.ndarray,
) -> np.ndarray:
    """(n_z, K): the KKT residual g + B Δ + Σ μ ∇row + the knot-state bounds' multipliers over the knot
    velocities and accelerations at the QP's solution `step` (n_u,), whose knot states' steps are `knot_states`
    (K, n_z) (`knot_state_steps`): what the continuity multipliers must cancel. bound_multipliers (n_z·K,): in
    the QP's knot-state order (every inner knot's velocities, knot-major, then their accelerations), in true
    units."""
    n_spans, dof = spans.size, knot_states.shape[0]
    residual = np.zeros((2 * (n_spans - 1), dof))
    local = np.zeros((n_spans, dof, 7))
    delta = np.empty(7)
    for s in range(n_spans):
        for k in range(dof):
            _local_step(s, k, spans, knot_states, free_slot, step, delta)
            for a in range(7):
                total = local_gradients[s, k, a]
                for b in range(7):
                    total += blocks[s, k, a, b] * delta[b]
                local[s, k, a] = total
    for i in range(row_spans.size):
        local[row_spans[i], row_joints[i]] += row_multipliers[i] * row_derivatives[i]
    for s in range(n_spans):
        for end in range(2):
            knot = s + end
            if 1 <= knot <= n_spans - 1:
                for c in range(2):
                    for k in range(dof):
                        residual[2 * (knot - 1) + c, k] += local[s, k, 2 + 3 * end + c]
    half = bound_multipliers.size // 2
    for z in range(residual.shape[0]):
        for k in range(dof):
            residual[z, k] += bound_multipliers[(z % 2) * half + (z // 2) * dof + k]
    return residual


@njit(cache=True)
def step_multipliers(
    n_rows: int, s_idx: np.ndarray, k_idx: np.ndarray, hull_rows: np.ndarray, sign: np.ndarray,
    row_multipliers: np.ndarray, held: np.ndarray, knot_limit: np.ndarray, lu: np.ndarray, pivots: np.ndarray,
    row_scale: np.ndarray, spans: np.ndarray, blocks: np.ndarray, local_gradients: np.ndarray, step: np.ndarray,
    knot_states: np.ndarray, free_slot: np.ndarray, row_derivatives: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """A condensed QP's multipliers on the kernel rows (S, K, `n_rows`), signed, its held hull rows' own (M,),
    clipped at 0, and the largest of those (0 for none). row_multipliers: the M held hull rows' (at span s_idx,
    joint k_idx, kernel row hull_rows, bounded on the side `sign`), then the knot-state bounds' that `held`
    (n_z·K,) names, in units of their limits `knot_limit` (n_z·K,). The C⁴ equations' multipliers (on their jerk
    and snap rows) come from the KKT conditions over the knot states, Mᵀ y = −(g + HΔ + Σ μ ∇row + bounds'
    multipliers) (`knot_state_residual`), solved with the continuity factor (`lu`, `pivots`, `row_scale`; empty
    for one span) transposed. The other arrays as `knot_state_residual` takes them."""
    n_spans, dof = spans.size, knot_states.shape[0]
    m = s_idx.size
    hull_multiplier = np.empty(m)
    largest = 0.0
    for i in range(m):
        value = row_multipliers[i]
        hull_multiplier[i] = value if value >= 0.0 or np.isnan(value) else 0.0  # np.maximum(value, 0.0)
        if hull_multiplier[i] > largest or np.isnan(value):  # numpy's max(initial=0.0): NaN wins
            largest = hull_multiplier[i]
    out = np.zeros((n_spans, dof, n_rows))
    for i in range(m):
        out[s_idx[i], k_idx[i], hull_rows[i]] = hull_multiplier[i] * sign[i]
    if n_spans == 1:
        return out, hull_multiplier, largest
    bound_multipliers = np.zeros(held.size)
    taken = m
    for i in range(held.size):
        if held[i]:
            bound_multipliers[i] = row_multipliers[taken]
            taken += 1
    for i in range(held.size):
        bound_multipliers[i] = bound_multipliers[i] / knot_limit[i]
    residual = knot_state_residual(
        spans, knot_states, free_slot, blocks, local_gradients, step, s_idx, k_idx, row_derivatives,
        hull_multiplier, bound_multipliers,
    )
    solved = band_solve(lu, pivots, -residual, True)
    for z in range(solved.shape[0]):
        end_row, start_row = EQUATION_ROWS[z % 2, 0], EQUATION_ROWS[z % 2, 1]
        for k in range(dof):
            equality = row_scale[z] * solved[z, k]
            out[z // 2, k, end_row] += equality
            out[z // 2 + 1, k, start_row] -= equality
    return out, hull_multiplier, largest


@njit(cache=True)
def step_box(
    spans: np.ndarray, knot_ratios: np.ndarray, free_positions: np.ndarray, joint_lower: np.ndarray,
    joint_upper: np.ndarray, min_span: float, growth: float, position_step: float, bound: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The box of a QP's scaled step (n,) over its variables in the engine's order (each span's relative step,
    the inner knots' velocities then accelerations over their limits, knot-major, then each free knot position's
    step): a span moves by −0.5 … `growth` of itself and stays above `min_span` [s]; a knot state stays within
    ±`bound` of its limit from its ratio now (`knot_ratios` (S + 1, K, 2)); a free position (F, K) [rad] stays in
    its joint's range (`joint_lower`, `joint_upper` (K,), ±inf where open) and moves at most `position_step`.
    Every side contains 0 (the step may stay where it is)."""
    n_spans, dof = spans.size, knot_ratios.shape[1]
    n_inner = n_spans - 1
    n_free = free_positions.shape[0]
    n = n_spans + 2 * n_inner * dof + n_free * dof
    lower, upper = np.empty(n), np.empty(n)
    for s in range(n_spans):
        shrink = (min_span - spans[s]) / spans[s]
        lower[s] = min(max(-0.5, shrink), 0.0)
        upper[s] = max(growth, 0.0)
    i = n_spans
    for c in range(2):
        for knot in range(1, n_inner + 1):
            for k in range(dof):
                ratio = knot_ratios[knot, k, c]
                lower[i] = min(-bound - ratio, 0.0)
                upper[i] = max(bound - ratio, 0.0)
                i += 1
    for f in range(n_free):
        for k in range(dof):
            lower[i] = min(max(joint_lower[k] - free_positions[f, k], -position_step), 0.0)
            upper[i] = max(min(joint_upper[k] - free_positions[f, k], position_step), 0.0)
            i += 1
    return lower, upper


@njit(cache=True)
def elastic_curvature(diagonal: np.ndarray, relative: float, least: float) -> float:
    """The elastic variable's curvature in a QP whose Hessian has the `diagonal` (n,): `relative` × its largest
    |entry|, at least `least`."""
    largest = 0.0
    for i in range(diagonal.size):
        largest = max(largest, abs(diagonal[i]))
    return max(relative * largest, least)


@njit(cache=True)
def elastic_qp(
    hessian: np.ndarray, cost: np.ndarray, relative: float, least: float, price: float
) -> tuple[np.ndarray, np.ndarray]:
    """The dense QP's Hessian (n + 1, n + 1) and cost (n + 1,) over (u, σ): `hessian` (n, n) and `cost` (n,) with
    the elastic σ uncoupled, its curvature `elastic_curvature` of the Hessian's diagonal, its price `price`."""
    n = cost.size
    out = np.zeros((n + 1, n + 1))
    out[:n, :n] = hessian
    out[n, n] = elastic_curvature(np.diag(hessian), relative, least)
    priced = np.empty(n + 1)
    priced[:n] = cost
    priced[n] = price
    return out, priced


@njit(cache=True)
def lazy_round(
    rows: np.ndarray, upper: np.ndarray, lower: np.ndarray, multipliers: np.ndarray, working: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One lazy round's DAQP arguments: of the m `rows` (m, n) those `working` (m,) holds, the bounds (n + W,) of
    the n simple bounds and those W rows (`upper`, `lower` (n + m,): the bounds', then the rows'), and DAQP's start
    flags (n + W,) from `multipliers` (n + m,): 1 active at the upper side (> 0), 3 at the lower (< 0), 0 not."""
    m, n = rows.shape
    held = 0
    for i in range(m):
        held += working[i]
    held_rows = np.empty((held, n))
    held_upper, held_lower = np.empty(n + held), np.empty(n + held)
    sense = np.zeros(n + held, dtype=np.int32)
    slot = 0
    for i in range(n + m):
        if i >= n:
            if not working[i - n]:
                continue
            held_rows[slot - n] = rows[i - n]
        held_upper[slot], held_lower[slot] = upper[i], lower[i]
        value = multipliers[i]
        sense[slot] = 1 if value > 0.0 else (3 if value < 0.0 else 0)
        slot += 1
    return held_rows, held_upper, held_lower, sense


@njit(cache=True)
def scatter_held(multipliers: np.ndarray, held_multipliers: np.ndarray, working: np.ndarray) -> None:
    """Write a lazy round's multipliers (n + W,) of the simple bounds and the W `working` rows into `multipliers`
    (n + m,), every row left out at 0 (in place)."""
    m = working.size
    n = multipliers.size - m
    multipliers[:n] = held_multipliers[:n]
    slot = n
    for i in range(m):
        if working[i]:
            multipliers[n + i] = held_multipliers[slot]
            slot += 1
        else:
            multipliers[n + i] = 0.0


@njit(cache=True)
def hold_broken_rows(
    values: np.ndarray, upper: np.ndarray, lower: np.ndarray, working: np.ndarray, tolerance: float
) -> bool:
    """Mark in `working` (m,) every row not in it whose value (m,) breaks its bounds (m,) by more than `tolerance`;
    whether any did (a lazy round's test: the rows it left out that the solution violates join the next one)."""
    broke = False
    for i in range(values.size):
        if not working[i] and (values[i] > upper[i] + tolerance or values[i] < lower[i] - tolerance):
            working[i] = True
            broke = True
    return broke


@njit(cache=True)
def objective_weights(
    jerk_weight: float, duration: float, energy_total: np.ndarray, jerk_rms: np.ndarray
) -> tuple[np.ndarray, float]:
    """∂f/∂E_k (K,) and ∂f/∂h through T alone, for f = λ Σ sqrt(E_k/T + ε) + (1 − λ) T at the duration T [s], the
    joints' jerk energies E (K,) and rms = sqrt(E/T + ε) (K,). Summed over the joints one after another, as numpy
    sums fewer than 8 values."""
    twice = 2 * duration
    energy_weight = np.empty(jerk_rms.size)
    total = 0.0
    for k in range(jerk_rms.size):
        energy_weight[k] = jerk_weight / (twice * jerk_rms[k])
        total += (energy_total[k] / duration) / (twice * jerk_rms[k])
    return energy_weight, (1 - jerk_weight) - jerk_weight * total


@njit(cache=True)
def jerk_curvature(jerk_weight: float, duration: float, energy: np.ndarray, rms: np.ndarray) -> np.ndarray:
    """φ's exact Hessian (K + 1, K + 1) in (T, E_1..E_K) for φ = λ Σ sqrt(E_k/T + ε) + (1 − λ) T, at the duration
    T [s], the joints' jerk energies E (K,) and rms = sqrt(E/T + ε) (K,)."""
    dof = energy.size
    hessian = np.zeros((dof + 1, dof + 1))
    for k in range(dof):
        e, r = energy[k], rms[k]
        hessian[0, 0] += jerk_weight * (e / (duration**3 * r) - e * e / (4 * duration**4 * r**3))
        cross = jerk_weight * (-1 / (2 * duration**2 * r) + e / (4 * duration**3 * r**3))
        hessian[0, 1 + k] = hessian[1 + k, 0] = cross
        hessian[1 + k, 1 + k] = -jerk_weight / (4 * duration**2 * r**3)
    return hessian


@njit(cache=True)
def clipped(matrix: np.ndarray, floor: float) -> np.ndarray:
    """The symmetric `matrix` (n, n) with its eigenvalues raised to at least `floor` × the largest |eigenvalue|:
    the reduced Hessian made convex. Compiled, it costs half of numpy's eigh and rebuild at the condensed QP's
    sizes (11 × 11: 12 against 23 µs, the same result to the last bit); `sqp._clipped` clips the sparse QP's
    thousands of 7 × 7 blocks, where numpy's batched eigh is faster."""
    values, vectors = np.linalg.eigh(matrix)
    top = max(np.abs(values).max(), 1e-12)
    values = np.maximum(values, floor * top)
    return (vectors * values) @ vectors.T
