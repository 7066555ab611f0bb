"""The engine's compiled pieces against independent references: the C⁴ projection against scipy's interpolating
spline, and the condensed QP's sensitivities, gradient and hull rows against finite differences of the projection
itself (which they linearise)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline
from trajplan.core import span_kernel as kernel
from trajplan.core import sqp
from trajplan.core.paths import random_walk
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.spline import times_from_intervals


def _local_map(s: int, k: int, spans, sensitivity, offset, free_slot, n_u: int):  # type: ignore[no-untyped-def]
    """The definition: W (7, n_u) and the local offset (7,) of span s and joint k, its local step W u + offset
    (`condensed_qp`'s module docstring), built on its own."""
    n_spans, dof = spans.size, sensitivity.shape[0]
    w, o = np.zeros((7, n_u)), np.zeros(7)
    w[0, s] = spans[s]
    for end in range(2):
        knot = s + end
        if free_slot[knot] >= 0:
            w[1 + 3 * end, n_spans + free_slot[knot] * dof + k] = 1.0
        if 1 <= knot <= n_spans - 1:
            for c in range(2):
                z = 2 * (knot - 1) + c
                w[2 + 3 * end + c], o[2 + 3 * end + c] = sensitivity[k, z], offset[k, z]
    return w, o


@pytest.mark.parametrize("n_spans", [1, 2, 5, 40, 300])
def test_knot_derivatives_are_those_of_the_interpolating_spline(n_spans: int) -> None:
    rng = np.random.default_rng(n_spans)
    spans = rng.uniform(0.05, 2.0, n_spans)
    positions = np.cumsum(rng.normal(size=(n_spans + 1, 3)), axis=0)
    ends_v, ends_a = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    times = times_from_intervals(spans)
    reference = make_interp_spline(
        times, positions, k=5, bc_type=([(1, ends_v[0]), (2, ends_a[0])], [(1, ends_v[1]), (2, ends_a[1])])
    )
    velocities, accelerations = kernel.knot_derivatives(spans, positions, ends_v, ends_a)
    assert np.allclose(velocities, reference(times, 1), rtol=1e-9, atol=1e-9 * np.abs(velocities).max())
    assert np.allclose(accelerations, reference(times, 2), rtol=1e-9, atol=1e-9 * np.abs(accelerations).max())


def _condensed(n_waypoints: int, seed: int, knots_per_interval: int = 1):  # type: ignore[no-untyped-def]
    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(seed)
    problem = PlanProblem.create(profile, random_walk(profile, n_waypoints, rng), 0.6)
    n_spans = knots_per_interval * (n_waypoints - 1)
    spans = rng.uniform(0.4, 1.2, n_spans)
    positions = np.repeat(problem.waypoints, knots_per_interval, axis=0)[: n_spans + 1].copy()
    free = np.arange(n_spans + 1) % knots_per_interval != 0
    positions[free] += 0.05 * rng.normal(size=(int(free.sum()), problem.dof))
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.full(problem.n_waypoints - 1, knots_per_interval))
    current = sqp._project(scaling, spans, positions)
    return scaling, layout, current, sqp._CondensedSystem.create(scaling, layout, current, None)


def _moved(scaling, layout, current, u: np.ndarray):  # type: ignore[no-untyped-def]
    """The projected iterate at the independent step u (spans × (1 + u_s), free positions + u)."""
    n_spans = layout.n_spans
    positions = current.positions.copy()
    positions[layout.free_knots] += u[n_spans:].reshape(-1, layout.dof)
    return sqp._project(scaling, current.spans * (1 + u[:n_spans]), positions)


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval"), [(2, 1), (6, 1), (12, 1), (5, 2)])
def test_condensed_linearisation_matches_finite_differences(n_waypoints: int, knots_per_interval: int) -> None:
    scaling, layout, current, system = _condensed(n_waypoints, n_waypoints, knots_per_interval)
    n_u = layout.u_columns.size
    step = 1e-6
    for column in range(n_u):
        u = np.zeros(n_u)
        u[column] = step
        ahead, behind = _moved(scaling, layout, current, u), _moved(scaling, layout, current, -u)
        objective = (ahead.objective - behind.objective) / (2 * step)
        assert system.gradient[column] == pytest.approx(objective, rel=1e-5, abs=1e-7)
        if layout.n_spans > 1:
            velocity = (ahead.velocities[1:-1] - behind.velocities[1:-1]) / (2 * step)  # (S − 1, K)
            assert np.allclose(system.sensitivity[:, 0::2, column].T, velocity, rtol=1e-5, atol=1e-6)
        hull = (ahead.hull - behind.hull) / (2 * step)
        # every row but those the iterate sets to 0 (an inner knot's jerk, held by its left span)
        screen = sqp._Screen.create(scaling, current, None, sqp.SolverSettings(screen_threshold=1e-12), None)
        derivatives = sqp._row_derivatives(scaling, current, screen)
        n_knot = 2 * (layout.n_spans - 1) * layout.dof
        every_other = np.arange(n_knot) % 2 == 0  # half the knot states held, to check where each one's row goes
        rows, _, _ = sqp.condensed_qp.qp_arrays(
            current.spans, system.sensitivity, system.offset, layout.free_slot, screen.s_idx, screen.k_idx,
            derivatives, np.zeros(screen.s_idx.size), scaling.velocity, scaling.acceleration, np.zeros(n_u),
            np.zeros(n_u), np.zeros(n_knot), np.zeros(n_knot), every_other, 1.0,
        )  # the rows DAQP gets: the held hull rows first, then the held knot states (in limit units)
        expected = screen.sign * hull[screen.s_idx, screen.k_idx, screen.r_idx]
        m = screen.s_idx.size
        assert np.allclose(rows[:m, column], expected, rtol=1e-5, atol=1e-6)
        if layout.n_spans > 1:
            knot_velocity = velocity / scaling.velocity  # (S − 1, K), knot-major as the layout orders them
            acceleration = (ahead.accelerations[1:-1] - behind.accelerations[1:-1]) / (2 * step)
            knot_acceleration = acceleration / scaling.acceleration
            knot_states = np.concatenate([knot_velocity.ravel(), knot_acceleration.ravel()])
            assert rows.shape[0] == m + every_other.sum()
            assert np.allclose(rows[m:, column], knot_states[every_other], rtol=1e-5, atol=1e-6)
            unit = np.zeros(n_u)
            unit[column] = 1.0
            steps = sqp.condensed_qp.knot_steps(
                sqp.condensed_qp.knot_state_steps(system.sensitivity, np.zeros_like(system.offset), unit),
                scaling.velocity, scaling.acceleration,
            )
            assert np.allclose(steps, knot_states, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval"), [(2, 1), (7, 1), (5, 2), (4, 3)])
def test_reduced_objective_is_the_sum_over_spans_of_its_local_maps(n_waypoints: int, knots_per_interval: int) -> None:
    """The grouped assembly (X_kᵀ C_k X_k per joint) against the definition: Σ over spans and joints of Wᵀ B W,
    Wᵀ (g + B o), Wᵀ g_E, with each span's local map W built on its own, for random symmetric blocks."""
    scaling, layout, current, system = _condensed(n_waypoints, 3 * n_waypoints, knots_per_interval)
    rng = np.random.default_rng(n_waypoints)
    n_spans, dof = layout.n_spans, layout.dof
    blocks = rng.normal(size=(n_spans, dof, 7, 7))
    blocks = blocks + blocks.transpose(0, 1, 3, 2)
    gradients, energy = rng.normal(size=(2, n_spans, dof, 7))
    offset = rng.normal(size=system.offset.shape)  # a linearisation point off the manifold
    args = (current.spans, system.sensitivity, offset, layout.free_slot)
    hessian, cost, energy_u, gradient, slope = sqp.condensed_qp.reduced_objective(
        *args, blocks, gradients, energy, 0.7
    )
    n_u = layout.u_columns.size
    want_h, want_c, want_g, want_slope = np.zeros((n_u, n_u)), np.zeros(n_u), np.zeros(n_u), 0.0
    want_e = np.zeros((n_u, dof + 1))
    for s in range(n_spans):
        want_g[s] += 0.7 * current.spans[s]
        want_e[s, 0] = current.spans[s]
        for k in range(dof):
            w, o = _local_map(s, k, *args, n_u)
            want_h += w.T @ blocks[s, k] @ w
            want_c += w.T @ (blocks[s, k] @ o)
            want_g += w.T @ gradients[s, k]
            want_e[:, 1 + k] += w.T @ energy[s, k]
            want_slope += gradients[s, k] @ o
    assert np.allclose(hessian, want_h, rtol=1e-10, atol=1e-10 * np.abs(want_h).max())
    assert np.allclose(gradient, want_g, rtol=1e-10, atol=1e-12)
    assert np.allclose(cost, want_c + want_g, rtol=1e-10, atol=1e-12)
    assert np.allclose(energy_u, want_e, rtol=1e-10, atol=1e-12)
    assert slope == pytest.approx(want_slope, rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("n_spans", [2, 3, 12, 200])
def test_the_continuity_factor_solves_the_system_and_its_transpose(n_spans: int) -> None:
    rng = np.random.default_rng(n_spans)
    value, _, _ = kernel.span_powers(rng.uniform(0.05, 2.0, n_spans))
    band, _ = kernel.continuity_band(value)
    n = band.shape[1]
    dense = np.zeros((n, n))  # the matrix of the band (LAPACK gbsv storage: A[i, j] = band[2b + i − j, j])
    for j in range(n):
        for i in range(max(0, j - 3), min(n, j + 4)):
            dense[i, j] = band[6 + i - j, j]
    factor = sqp.condensed_qp.ContinuityFactor(band.copy())
    rhs = rng.normal(size=(n, 5))
    assert np.allclose(dense @ factor.solve(rhs), rhs, atol=1e-9)
    assert np.allclose(dense.T @ factor.solve(rhs, transposed=True), rhs, atol=1e-9)


def test_the_span_kernel_matches_the_bezier_maths_and_its_own_derivatives() -> None:
    """span_terms' rows against spline.span_bezier / hull_ordinates on the same end states, its h-derivatives
    against central differences, its jerk energy against spline.span_jerk_energy."""
    from trajplan.core.spline import hull_ordinates, span_bezier, span_jerk_energy

    rng = np.random.default_rng(5)
    spans, states = rng.uniform(0.2, 1.5, 7), rng.normal(size=(7, 3, 6))
    terms = kernel.span_terms(spans, states)
    for s in range(7):
        b, d, e, f = span_bezier(spans[s], *states[s].T)
        hull = np.concatenate([np.stack(x) for x in hull_ordinates(b, d, e, f)])  # (R_all, K)
        limits = np.concatenate([np.full(len(x), kind) for kind, x in enumerate(hull_ordinates(b, d, e, f))])
        for kind in range(4):  # every kernel row of a kind is one of the spline's ordinates of that kind
            rows = terms.rows[s][:, kind == kernel.ROW_LIMIT]
            reference = hull[limits == kind]
            assert all(np.isclose(reference, row[None, :], rtol=1e-9, atol=1e-9).all(axis=1).any() for row in rows.T)
        assert np.allclose(terms.energy[s], span_jerk_energy(spans[s], f), rtol=1e-9)
    step = 1e-6
    ahead, behind = kernel.span_terms(spans + step, states), kernel.span_terms(spans - step, states)
    assert np.allclose(terms.d_h, (ahead.rows - behind.rows) / (2 * step), rtol=1e-5, atol=1e-5)
    assert np.allclose(terms.dd_h, (ahead.d_h - behind.d_h) / (2 * step), rtol=1e-5, atol=1e-4)
    assert np.allclose(terms.energy_d_h, (ahead.energy - behind.energy) / (2 * step), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval"), [(2, 1), (7, 1), (5, 2)])
def test_the_step_multipliers_solve_the_transposed_continuity_system(n_waypoints: int, knots_per_interval: int) -> None:
    """condensed_qp.step_multipliers: the held hull rows' multipliers clipped at 0 and signed at their rows, and the
    C⁴ equations' multipliers y on their jerk and snap rows with Aᵀ (y / row_scale) = −r, A the continuity band's
    matrix written out densely and solved by numpy, r the KKT residual with the knot-state bounds' multipliers in
    units of their limits."""
    scaling, layout, current, system = _condensed(n_waypoints, 7 * n_waypoints, knots_per_interval)
    rng = np.random.default_rng(n_waypoints)
    screen = sqp._Screen.create(scaling, current, None, sqp.SolverSettings(screen_threshold=0.3), None)
    m, n_u = screen.s_idx.size, layout.u_columns.size
    n_knot = 2 * (layout.n_spans - 1) * layout.dof
    held = rng.random(n_knot) < 0.5
    row_multipliers = rng.normal(size=m + int(held.sum()))
    step_u = 0.1 * rng.normal(size=n_u)
    knot_states = sqp.condensed_qp.knot_state_steps(system.sensitivity, system.offset, step_u)
    derivatives = sqp._row_derivatives(scaling, current, screen)
    limit = scaling.inner_knot_state_limits(layout.n_spans - 1)
    factor = system.factor
    out, hull_multiplier, largest = sqp.condensed_qp.step_multipliers(
        kernel.N_ROWS, screen.s_idx, screen.k_idx, screen.hull_rows, screen.sign, row_multipliers, held, limit,
        np.zeros((0, 0)) if factor is None else factor.lu, np.zeros(0, dtype=np.int64) if factor is None else
        factor.pivots, system.row_scale, current.spans, system.blocks, system.local_gradients, step_u, knot_states,
        layout.free_slot, derivatives,
    )
    assert np.array_equal(hull_multiplier, np.maximum(row_multipliers[:m], 0.0))
    assert largest == hull_multiplier.max(initial=0.0)
    assert np.array_equal(out[screen.s_idx, screen.k_idx, screen.hull_rows], hull_multiplier * screen.sign)
    if factor is None:
        assert not out[..., kernel.N_ROWS - 4 :].any()
        return
    bounds = np.zeros(n_knot)
    bounds[held] = row_multipliers[m:]
    residual = sqp.condensed_qp.knot_state_residual(
        current.spans, knot_states, layout.free_slot, system.blocks, system.local_gradients, step_u, screen.s_idx,
        screen.k_idx, derivatives, hull_multiplier, bounds / limit,
    )
    y = np.empty_like(residual)  # (n_z, K): knot m's jerk equation at 2(m − 1), its snap equation at 2(m − 1) + 1
    y[0::2], y[1::2] = out[:-1, :, kernel.JERK_END], out[:-1, :, kernel.SNAP_END]
    assert np.allclose(out[1:, :, kernel.JERK_START], -y[0::2]) and np.allclose(out[1:, :, kernel.SNAP_START], -y[1::2])
    band, _ = kernel.continuity_band(current.terms.d_state)
    n = band.shape[1]
    dense = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - 3), min(n, j + 4)):
            dense[i, j] = band[6 + i - j, j]
    expected = np.linalg.solve(dense.T, -residual) * system.row_scale[:, None]
    assert np.allclose(y, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())


def test_the_fused_condensed_objective_is_its_parts_to_the_last_bit() -> None:
    """condensed_qp.condensed_objective against local_terms, the continuity factor, sensitivity_rhs and
    reduced_objective called one by one (the engine took them so before they were fused)."""
    scaling, layout, current, _ = _condensed(9, 4, 2)
    rng = np.random.default_rng(4)
    terms = current.terms
    weights = rng.normal(size=(layout.n_spans, layout.dof, kernel.N_ROWS))
    energy_weight = rng.uniform(0.1, 1.0, layout.dof)
    n_u, n_spans, dof = layout.u_columns.size, layout.n_spans, layout.dof
    fused = sqp.condensed_qp.condensed_objective(
        current.spans, terms.d_state, terms.d_h, terms.rows, weights, terms.dd_h, terms.dd_h_state,
        terms.energy_dd_h, terms.energy_dd_h_state, terms.energy_dd_state, terms.energy_d_h, terms.energy_d_state,
        energy_weight, layout.free_slot, n_u, 0.3,
    )
    parts = sqp.condensed_qp.local_terms(
        weights, terms.dd_h, terms.dd_h_state, terms.energy_dd_h, terms.energy_dd_h_state, terms.energy_dd_state,
        terms.energy_d_h, terms.energy_d_state, energy_weight,
    )
    band, row_scale = kernel.continuity_band(terms.d_state)
    factor = sqp.condensed_qp.ContinuityFactor(band)
    rhs = sqp.condensed_qp.sensitivity_rhs(
        current.spans, terms.d_state, terms.d_h, terms.rows, row_scale, layout.free_slot, n_u, n_spans
    )
    solved = factor.solve(rhs).reshape(2 * (n_spans - 1), dof, n_u + 1).transpose(1, 0, 2)
    sensitivity, offset = np.ascontiguousarray(solved[:, :, :n_u]), np.ascontiguousarray(solved[:, :, n_u])
    objective = sqp.condensed_qp.reduced_objective(current.spans, sensitivity, offset, layout.free_slot, *parts, 0.3)
    expected = (*parts, factor.lu, factor.pivots, 0, row_scale, sensitivity, offset, *objective)
    assert len(fused) == len(expected)
    for got, want in zip(fused, expected, strict=True):
        assert np.array_equal(got, want)


@pytest.mark.parametrize("n_spans", [1, 5, 11, 40])
def test_a_trial_points_objective_is_numpys_to_the_last_bit(n_spans: int) -> None:
    """span_kernel.trial_point: span_hull's values, and the energy totals, jerk RMS and objective as numpy sums
    them (the iterate took them so before they were compiled)."""
    scaling, _, current, _ = _condensed(n_spans + 1, n_spans)
    hull_args = (current.spans, current.positions, current.velocities, current.accelerations, scaling.centre,
                 scaling.row_scale, scaling.row_exists, scaling.velocity, scaling.acceleration, 1.0)
    duration = float(current.spans.sum())
    got = kernel.trial_point(*hull_args, duration, 0.4, 1e-10)
    hull = kernel.span_hull(*hull_args)
    energy_total = hull[2].sum(axis=0)
    jerk_rms = np.sqrt(energy_total / duration + 1e-10)
    expected = (*hull, energy_total, jerk_rms, float(0.4 * jerk_rms.sum() + (1 - 0.4) * duration))
    for value, want in zip(got, expected, strict=True):
        assert np.array_equal(value, want)


@pytest.mark.parametrize(("n_spans", "jerk_weight"), [(1, 0.4), (11, 0.0), (11, 0.7), (40, 0.95)])
def test_a_time_scaled_trial_point_is_the_scaled_states_evaluated(n_spans: int, jerk_weight: float) -> None:
    """span_kernel.time_scaled_point: the factor by its definition (the least scale inside the velocity,
    acceleration and jerk bound, or λJ/s³ + (1 − λ)Ts's minimiser where larger), and every figure, scaled, against
    `trial_point` of the scaled spans and knot states (the same up to rounding)."""
    scaling, _, current, _ = _condensed(n_spans + 1, n_spans)
    bound, epsilon = 1.0 - 2e-6, 1e-10
    duration = float(current.spans.sum())
    point = (current.spans, current.positions, current.velocities, current.accelerations, scaling.centre,
             scaling.row_scale, scaling.row_exists, scaling.velocity, scaling.acceleration, bound)
    states, hull, energy, knot_ratios, maxima, _, _, jerk_rms, _ = kernel.trial_point(
        *point, duration, jerk_weight, epsilon
    )
    factor, *scaled = kernel.time_scaled_point(
        current.spans, current.velocities, current.accelerations, states, hull, energy, knot_ratios, maxima,
        jerk_rms, duration, jerk_weight, epsilon, bound, 1e-3,
    )
    velocity, acceleration = max(maxima[1], maxima[4]), max(maxima[2], maxima[5])
    feasible = max(velocity / bound, np.sqrt(acceleration / bound), np.cbrt(maxima[3] / bound)) * (1 + 1e-12)
    best = (3 * jerk_weight * jerk_rms.sum() / ((1 - jerk_weight) * duration)) ** 0.25 if jerk_weight else 0.0
    assert factor == pytest.approx(max(feasible, best), rel=1e-14)
    assert abs(factor - 1.0) > 1e-12
    spans = current.spans * factor
    velocities, accelerations = current.velocities / factor, current.accelerations / factor**2
    expected = (spans, velocities, accelerations, *kernel.trial_point(
        spans, current.positions, velocities, accelerations, *point[4:], float(spans.sum()), jerk_weight, epsilon
    ), float(spans.sum()))
    assert len(scaled) == len(expected)
    for got, want in zip(scaled, expected, strict=True):
        want = np.asarray(want)
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * max(float(np.abs(want).max()), 1.0))
    moving = kernel.ROW_LIMIT[kernel.HULL_ROWS] > 0  # the hull rows that time scaling moves
    limited = max(np.abs(scaled[4][..., moving]).max(), np.abs(scaled[6]).max())
    assert limited <= bound * (1 + 1e-12) and (best > feasible or limited >= bound * (1 - 1e-9))


def test_the_objective_weights_and_missed_rows_are_numpys_to_the_last_bit() -> None:
    """condensed_qp.objective_weights against f's derivatives written in numpy (∂f/∂E_k = λ / (2T rms_k),
    ∂f/∂T = (1 − λ) − λ Σ E_k/T / (2T rms_k)); span_kernel.missed_rows against numpy's masks."""
    rng = np.random.default_rng(3)
    for dof in (1, 6, 7):
        energy, duration, lam = rng.uniform(0.0, 50.0, dof), float(rng.uniform(0.5, 9.0)), float(rng.uniform(0, 1))
        rms = np.sqrt(energy / duration + 1e-10)
        weight, through = sqp.condensed_qp.objective_weights(lam, duration, energy, rms)
        assert np.array_equal(weight, lam / (2 * duration * rms))
        assert through == (1 - lam) - lam * float(np.sum(energy / duration / (2 * duration * rms)))
    hull, knots = rng.uniform(-1.3, 1.3, (5, 3, kernel.HULL_ROWS.size)), rng.uniform(-1.3, 1.3, (6, 3, 2))
    screened, knots_screened = rng.random(hull.shape) < 0.5, rng.random(knots.shape) < 0.5
    missed, missed_knots, found = kernel.missed_rows(hull, screened, knots, knots_screened)
    assert np.array_equal(missed, (np.abs(hull) > 1.0) & ~screened)
    assert np.array_equal(missed_knots, (np.abs(knots) > 1.0) & ~knots_screened)
    assert found == bool(missed.any() or missed_knots.any())
    assert not kernel.missed_rows(hull, np.ones_like(screened), knots, np.ones_like(knots_screened))[2]


def test_the_held_rows_gradients_are_the_kernels_rows_differentiated() -> None:
    """kernel.row_gradients (M, 7) against central differences of the rows themselves in h and in each end state,
    times each row's limit scale and sign, for rows of every kind on random spans and states."""
    rng = np.random.default_rng(11)
    n_spans, dof = 5, 3
    spans, states = rng.uniform(0.2, 1.5, n_spans), rng.normal(size=(n_spans, dof, 6))
    terms = kernel.span_terms(spans, states)
    n_hull = kernel.HULL_ROWS.size
    row_scale = rng.uniform(0.5, 2.0, (dof, n_hull))
    s_idx, k_idx, r_idx = rng.integers(0, n_spans, 40), rng.integers(0, dof, 40), rng.integers(0, n_hull, 40)
    sign = rng.choice([-1.0, 1.0], 40)
    gradients = kernel.row_gradients(terms.d_h, terms.d_state, row_scale, s_idx, k_idx, r_idx, sign)
    step = 1e-6
    expected = np.empty((40, 7))
    for m, (s, k, i) in enumerate(zip(s_idx, k_idx, r_idx, strict=True)):
        row = kernel.HULL_ROWS[i]
        ahead, behind = spans.copy(), spans.copy()
        ahead[s] += step
        behind[s] -= step
        expected[m, 0] = (kernel.span_terms(ahead, states).rows[s, k, row]
                          - kernel.span_terms(behind, states).rows[s, k, row]) / (2 * step)
        for j in range(6):
            up, down = states.copy(), states.copy()
            up[s, k, j] += step
            down[s, k, j] -= step
            expected[m, 1 + j] = (kernel.span_terms(spans, up).rows[s, k, row]
                                  - kernel.span_terms(spans, down).rows[s, k, row]) / (2 * step)
        expected[m] *= row_scale[k, i] * sign[m]
    assert np.allclose(gradients, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval"), [(2, 1), (7, 1), (5, 2), (4, 3)])
def test_the_local_steps_and_rows_are_those_of_the_local_maps(n_waypoints: int, knots_per_interval: int) -> None:
    """W u + o and dᵀW, dᵀo, accumulated without forming W (`_local_step`, `_add_mapped_row`), against the
    local map W itself, for random steps and row gradients."""
    _, layout, current, system = _condensed(n_waypoints, 5 * n_waypoints, knots_per_interval)
    rng = np.random.default_rng(n_waypoints)
    args = (current.spans, system.sensitivity, system.offset, layout.free_slot)
    n_u = layout.u_columns.size
    u, derivative = rng.normal(size=n_u), rng.normal(size=7)
    for s in range(layout.n_spans):
        for k in range(layout.dof):
            w, o = _local_map(s, k, *args, n_u)
            step = np.empty(7)
            knot_states = sqp.condensed_qp.knot_state_steps(system.sensitivity, system.offset, u)
            sqp.condensed_qp._local_step(s, k, current.spans, knot_states, layout.free_slot, u, step)
            assert np.allclose(step, w @ u + o, rtol=1e-12, atol=1e-12)
            row = np.zeros(n_u)
            along_offset = sqp.condensed_qp._add_mapped_row(s, k, *args, derivative, row)
            assert np.allclose(row, derivative @ w, rtol=1e-12, atol=1e-12)
            assert along_offset == pytest.approx(derivative @ o, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("n_spans", [2, 3, 12, 200])
def test_the_band_factor_is_lapacks(n_spans: int) -> None:
    """`span_kernel.band_factor` (gbtf2 compiled) against LAPACK's gbtrf on the same continuity matrix."""
    from scipy.linalg import get_lapack_funcs

    (gbtrf,) = get_lapack_funcs(("gbtrf",), (np.zeros(1),))
    value, _, _ = kernel.span_powers(np.random.default_rng(n_spans).uniform(0.05, 2.0, n_spans))
    band, _ = kernel.continuity_band(value)
    lu, pivots, info = gbtrf(band.copy(), kernel.BANDWIDTH, kernel.BANDWIDTH)
    ours = band.copy()
    our_pivots, singular = kernel.band_factor(ours)
    assert info == 0 and singular == 0
    assert np.array_equal(our_pivots, pivots)
    assert np.allclose(ours, lu, rtol=1e-12, atol=1e-12 * np.abs(lu).max())


def test_a_lazy_rounds_arguments_and_the_elastic_qp_are_numpys() -> None:
    """condensed_qp.lazy_round against numpy's masks (the working rows, the bounds of the simple bounds and those
    rows, DAQP's start flags 1 / 3 / 0 from the multipliers' signs), scatter_held as its inverse (the rows left out
    at 0), and elastic_qp against the bordered Hessian and priced cost written in numpy."""
    rng = np.random.default_rng(5)
    n, m = 4, 9
    rows, upper, lower = rng.normal(size=(m, n)), rng.normal(size=n + m), rng.normal(size=n + m)
    multipliers = rng.choice([-1.5, 0.0, 2.0], n + m)
    working = rng.random(m) < 0.5
    held_rows, held_upper, held_lower, sense = sqp.condensed_qp.lazy_round(rows, upper, lower, multipliers, working)
    held = np.concatenate([np.ones(n, dtype=bool), working])
    assert np.array_equal(held_rows, rows[working])
    assert np.array_equal(held_upper, upper[held]) and np.array_equal(held_lower, lower[held])
    assert sense.dtype == np.int32
    assert np.array_equal(sense, np.where(multipliers[held] > 0, 1, np.where(multipliers[held] < 0, 3, 0)))
    scattered = np.full(n + m, np.nan)
    sqp.condensed_qp.scatter_held(scattered, multipliers[held], working)
    assert np.array_equal(scattered, np.where(held, multipliers, 0.0))
    hessian, cost = rng.normal(size=(n, n)), rng.normal(size=n)
    bordered, priced = sqp.condensed_qp.elastic_qp(hessian, cost, 1e-6, 1e-8, 1e4)
    want = np.zeros((n + 1, n + 1))
    want[:n, :n] = hessian
    want[n, n] = max(1e-6 * float(np.abs(np.diagonal(hessian)).max()), 1e-8)
    assert np.array_equal(bordered, want) and np.array_equal(priced, np.append(cost, 1e4))
    assert sqp.condensed_qp.elastic_qp(1e-9 * hessian, cost, 1e-6, 1e-8, 1e4)[0][n, n] == 1e-8
