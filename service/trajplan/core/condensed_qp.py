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
from scipy.linalg import get_lapack_funcs

from trajplan.core.span_kernel import BANDWIDTH, JERK_END, JERK_START, SNAP_END, SNAP_START, continuity_coefficients

_GBTRF, _GBTRS = get_lapack_funcs(("gbtrf", "gbtrs"), (np.zeros(1),))
_EQUATION_ROWS = np.array([[JERK_END, JERK_START], [SNAP_END, SNAP_START]])


class ContinuityFactor:
    """The LU factors of a `continuity_band` matrix (banded, partial pivoting), for solves with it and its
    transpose."""

    def __init__(self, band: np.ndarray) -> None:
        self.lu, self.pivots, info = _GBTRF(band, BANDWIDTH, BANDWIDTH)
        if info != 0:
            raise np.linalg.LinAlgError(f"the continuity system is singular (gbtrf info {info})")

    def solve(self, rhs: np.ndarray, transposed: bool = False) -> np.ndarray:
        solution, info = _GBTRS(self.lu, BANDWIDTH, BANDWIDTH, rhs, self.pivots, trans=1 if transposed else 0)
        if info != 0:
            raise np.linalg.LinAlgError(f"gbtrs info {info}")
        return solution


@njit(cache=True)
def sensitivity_rhs(
    spans: np.ndarray, value: np.ndarray, d_h: np.ndarray, rows: np.ndarray, row_scale: np.ndarray,
    free_slot: np.ndarray, n_u: int,
) -> np.ndarray:
    """(n_z, K·(n_u + 1)): for joint k, columns k·(n_u + 1) .. + n_u − 1 are −(scaled ∂c/∂u) and the last one is
    −(scaled c), so that the factor's solve gives X_k and o_k. value (S, R, 6), d_h and rows (S, K, R) from the
    span kernel; free_slot (S + 1,): the free knot's index f, −1 for a waypoint."""
    n_spans, dof = spans.size, rows.shape[1]
    n_z = 2 * (n_spans - 1)
    width = n_u + 1
    rhs = np.zeros((n_z, dof * width))
    for knot in range(1, n_spans):
        for q in range(2):
            row = 2 * (knot - 1) + q
            end_row, start_row = _EQUATION_ROWS[q, 0], _EQUATION_ROWS[q, 1]
            scale = row_scale[row]
            coefficients = continuity_coefficients(value, knot, q)
            for k in range(dof):
                base = k * width
                rhs[row, base + knot - 1] -= scale * d_h[knot - 1, k, end_row] * spans[knot - 1]
                rhs[row, base + knot] += scale * d_h[knot, k, start_row] * spans[knot]
                for m in range(3):
                    slot = free_slot[knot - 1 + m]
                    if slot >= 0:
                        rhs[row, base + n_spans + slot * dof + k] -= scale * coefficients[m, 0]
                residual = rows[knot - 1, k, end_row] - rows[knot, k, start_row]
                rhs[row, base + n_u] -= scale * residual
    return rhs


@njit(cache=True)
def local_map(
    s: int, k: int, spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    n_u: int,
) -> tuple[np.ndarray, np.ndarray]:
    """W (7, n_u) and the local offset (7,) of span s and joint k: its local step is W u + offset.
    sensitivity (K, n_z, n_u) and offset (K, n_z): the X_k and o_k of the module docstring."""
    n_spans, dof = spans.size, sensitivity.shape[0]
    w = np.zeros((7, n_u))
    o = np.zeros(7)
    w[0, s] = spans[s]
    for end in range(2):
        knot = s + end
        slot = free_slot[knot]
        if slot >= 0:
            w[1 + 3 * end, n_spans + slot * dof + k] = 1.0
        if 1 <= knot <= n_spans - 1:
            for c in range(2):
                z = 2 * (knot - 1) + c
                w[2 + 3 * end + c] = sensitivity[k, z]
                o[2 + 3 * end + c] = offset[k, z]
    return w, o


@njit(cache=True)
def reduced_objective(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    blocks: np.ndarray, local_gradients: np.ndarray, energy_gradients: np.ndarray, through_duration: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The QP's objective in u: Hessian Σ Wᵀ B W (n_u, n_u), linear term Σ Wᵀ (g + B o) (n_u,), and the
    gradients of T and of each joint's jerk energy E_k in u (n_u, K + 1) for the global curvature.
    blocks (S, K, 7, 7): the Lagrangian's Hessian per span and joint in its local variables (true units);
    local_gradients (S, K, 7): the objective's; energy_gradients (S, K, 7): E_k's."""
    n_spans, dof, n_u = spans.size, sensitivity.shape[0], sensitivity.shape[2]
    hessian = np.zeros((n_u, n_u))
    cost = np.zeros(n_u)
    gradients = np.zeros((n_u, dof + 1))
    for s in range(n_spans):
        cost[s] += through_duration * spans[s]
        gradients[s, 0] = spans[s]
        for k in range(dof):
            w, o = local_map(s, k, spans, sensitivity, offset, free_slot, n_u)
            block = blocks[s, k]
            bw = block @ w
            hessian += w.T @ bw
            cost += w.T @ (local_gradients[s, k] + block @ o)
            gradients[:, 1 + k] += w.T @ energy_gradients[s, k]
    return hessian, cost, gradients


@njit(cache=True)
def hull_rows(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray,
    row_spans: np.ndarray, row_joints: np.ndarray, row_derivatives: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The screened hull rows in u: matrix (M, n_u) and each row's change at u = 0 (M,) from the offset.
    row_derivatives (M, 7): each row's factor × its gradient in the local variables of (row_spans, row_joints)."""
    n_u = sensitivity.shape[2]
    m = row_spans.size
    matrix = np.zeros((m, n_u))
    shift = np.zeros(m)
    for i in range(m):
        w, o = local_map(row_spans[i], row_joints[i], spans, sensitivity, offset, free_slot, n_u)
        matrix[i] = row_derivatives[i] @ w
        shift[i] = row_derivatives[i] @ o
    return matrix, shift


@njit(cache=True)
def knot_state_residual(
    spans: np.ndarray, sensitivity: np.ndarray, offset: np.ndarray, free_slot: np.ndarray, blocks: np.ndarray,
    local_gradients: np.ndarray, step: np.ndarray, row_spans: np.ndarray, row_joints: np.ndarray,
    row_derivatives: np.ndarray, row_multipliers: np.ndarray,
) -> np.ndarray:
    """(n_z, K): the KKT residual g + B Δ + Σ μ ∇row over the knot velocities and accelerations at the QP's
    solution `step` (n_u,) (without the knot-state bounds): what the continuity multipliers must cancel."""
    n_spans, dof, n_u = spans.size, sensitivity.shape[0], sensitivity.shape[2]
    residual = np.zeros((2 * (n_spans - 1), dof))
    local = np.zeros((n_spans, dof, 7))
    for s in range(n_spans):
        for k in range(dof):
            w, o = local_map(s, k, spans, sensitivity, offset, free_slot, n_u)
            local[s, k] = local_gradients[s, k] + blocks[s, k] @ (w @ step + o)
    for i in range(row_spans.size):
        local[row_spans[i], row_joints[i]] += row_multipliers[i] * row_derivatives[i]
    for s in range(n_spans):
        for end in range(2):
            knot = s + end
            if 1 <= knot <= n_spans - 1:
                for c in range(2):
                    for k in range(dof):
                        residual[2 * (knot - 1) + c, k] += local[s, k, 2 + 3 * end + c]
    return residual
