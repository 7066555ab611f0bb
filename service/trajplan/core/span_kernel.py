"""The per-span kernel of the engine: every constrained quantity of one knot span, with its exact first and second
derivatives, evaluated for all spans and joints at once (numpy, no code generation, no build per path length).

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

from trajplan.core.spline import JERK_GRAM, hull_ordinates, span_bezier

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


@dataclass(frozen=True)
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
    h = spans[:, None, None]
    power = h ** EXPONENTS[None]  # (S, R, 6)
    value = COEFFICIENTS[None] * power
    first = value * EXPONENTS[None] / h
    second = first * (EXPONENTS[None] - 1) / h
    rows = np.einsum("srj,skj->skr", value, states)
    d_h = np.einsum("srj,skj->skr", first, states)
    dd_h = np.einsum("srj,skj->skr", second, states)

    e_power = h ** ENERGY_EXPONENTS[None]  # (S, 6, 6)
    e_value = ENERGY_MATRIX[None] * e_power
    e_first = e_value * ENERGY_EXPONENTS[None] / h
    e_second = e_first * (ENERGY_EXPONENTS[None] - 1) / h
    mz = np.einsum("sij,skj->ski", e_value, states)
    energy = np.einsum("ski,ski->sk", states, mz)
    first_z = np.einsum("sij,skj->ski", e_first, states)
    return SpanTerms(
        rows=rows,
        d_state=value,
        d_h=d_h,
        dd_h_state=first,
        dd_h=dd_h,
        energy=np.maximum(energy, 0.0),
        energy_d_state=2 * mz,
        energy_d_h=np.einsum("ski,ski->sk", states, first_z),
        energy_dd_state=2 * e_value,
        energy_dd_h_state=2 * first_z,
        energy_dd_h=np.einsum("ski,sij,skj->sk", states, e_second, states),
    )
