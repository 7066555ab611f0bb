"""The banded condensed QP (`banded_qp`) against the dense one (`condensed_qp`), whose own tests check it against
finite differences; its interior point against DAQP; its eigenpairs and coupling against numpy's dense eigh."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from trajplan.core import banded_qp, condensed_qp, sqp
from trajplan.core import span_kernel as kernel
from trajplan.core.paths import random_walk
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.warm_start import heuristic_time_law
from trajplan.learn.dataset import tool_path


def _iterate(n_waypoints: int, seed: int):  # type: ignore[no-untyped-def]
    """A random-walk problem at random spans (one span an interval), its scaling and its projected iterate."""
    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(seed)
    problem = PlanProblem.create(profile, random_walk(profile, n_waypoints, rng), 0.6)
    spans = rng.uniform(0.4, 1.2, n_waypoints - 1)
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.ones(n_waypoints - 1, dtype=int))
    return scaling, layout, sqp._project(scaling, spans, np.array(problem.waypoints, dtype=float)), rng


def _dense_band(band: np.ndarray) -> np.ndarray:
    n, w = band.shape[0], (band.shape[1] - 1) // 2
    dense = np.zeros((n, n))
    for i in range(n):
        for d in range(-w, w + 1):
            if 0 <= i + d < n:
                dense[i, i + d] = band[i, d + w]
    return dense


def _widened(sensitivity: np.ndarray, n_spans: int) -> np.ndarray:
    """The truncated X (K, n_z, 2·REACH + 2) as the dense (K, n_z, S) it stands for."""
    dof, n_z, width = sensitivity.shape
    dense = np.zeros((dof, n_z, n_spans))
    for z in range(n_z):
        for t in range(width):
            j = z // 2 - banded_qp.REACH + t
            if 0 <= j < n_spans:
                dense[:, z, j] = sensitivity[:, z, t]
    return dense


def _systems(n_waypoints: int, seed: int):  # type: ignore[no-untyped-def]
    scaling, layout, current, rng = _iterate(n_waypoints, seed)
    multipliers = rng.normal(scale=0.3, size=(layout.n_spans, layout.dof, kernel.N_ROWS))
    dense = sqp._CondensedSystem.create(scaling, layout, current, multipliers)
    banded = sqp._BandedSystem.create(scaling, current, multipliers, sqp._CLIP_FLOOR)
    return scaling, layout, current, dense, banded


@pytest.mark.parametrize("n_waypoints", [2, 3, 12])
def test_within_reach_the_banded_objective_is_the_dense_one(n_waypoints: int) -> None:
    """Up to REACH spans nothing is truncated: X, B, the linear term and the gradients are the dense QP's."""
    scaling, layout, current, dense, banded = _systems(n_waypoints, n_waypoints)
    n_spans = layout.n_spans
    assert np.allclose(_widened(banded.sensitivity, n_spans), dense.sensitivity, rtol=0, atol=1e-12)
    assert np.allclose(banded.offset, dense.offset, rtol=0, atol=1e-12)
    gradients = banded.energy_gradients
    b = _dense_band(banded.exact_band)
    exact = b + gradients @ banded.jerk_curvature @ gradients.T
    assert np.allclose(exact, dense.hessian, rtol=1e-10, atol=1e-10 * np.abs(dense.hessian).max())
    assert np.allclose(banded.cost, dense.cost, rtol=1e-10, atol=1e-12)
    assert np.allclose(banded.gradient, dense.gradient, rtol=1e-10, atol=1e-12)
    assert banded.offset_slope == pytest.approx(dense.offset_slope, rel=1e-10, abs=1e-14)
    u = np.random.default_rng(0).normal(size=n_spans)
    assert banded.exact_curvature(u) == pytest.approx(float(u @ dense.hessian @ u), rel=1e-9)


def test_beyond_reach_only_entries_below_1e5_of_their_span_are_dropped() -> None:
    """At 80 spans the truncated X is the dense one inside the band, and every entry it drops is below 1e-5 of its
    span's largest (the response decays by about 0.44 a knot); B is the dense B to the same order."""
    scaling, layout, current, dense, banded = _systems(81, 5)
    n_spans = layout.n_spans
    widened = _widened(banded.sensitivity, n_spans)
    kept = widened != 0
    largest = np.broadcast_to(np.abs(dense.sensitivity).max(axis=1, keepdims=True), widened.shape)
    # inside: exact up to the probes' overlap, spans PERIOD apart (about 1e-10 of the column's largest)
    assert (np.abs(widened - dense.sensitivity)[kept] <= 1e-9 * largest[kept]).all()
    assert (np.abs(dense.sensitivity[~kept]) <= 1e-5 * largest[~kept]).all()
    gradients = banded.energy_gradients
    b = _dense_band(banded.exact_band)
    exact = b + gradients @ banded.jerk_curvature @ gradients.T
    assert np.abs(exact - dense.hessian).max() <= 1e-4 * np.abs(dense.hessian).max()


def test_the_banded_rows_are_the_dense_qps_rows() -> None:
    """Hull rows and knot-state bounds in u, within reach: `condensed_qp.qp_arrays`' rows."""
    scaling, layout, current, dense, banded = _systems(12, 3)
    n_spans, k = layout.n_spans, layout.dof
    screen = sqp._Screen.create(scaling, current, None, sqp.SolverSettings(screen_threshold=0.0), None)
    derivatives = sqp._row_derivatives(scaling, current, screen)
    held = np.ones(2 * (n_spans - 1) * k, dtype=bool)
    zeros = np.zeros(n_spans)
    knot_box = np.zeros(held.size)
    rows, _, _ = condensed_qp.qp_arrays(
        current.spans, dense.sensitivity, dense.offset, layout.free_slot, screen.s_idx, screen.k_idx, derivatives,
        np.zeros(screen.s_idx.size), scaling.velocity, scaling.acceleration, zeros, zeros, knot_box, knot_box, held,
        1.0,
    )
    values, _ = banded_qp.hull_rows(
        current.spans, banded.sensitivity, banded.offset, screen.s_idx, screen.k_idx, derivatives
    )
    starts, knot_values, offsets = banded_qp.knot_rows(
        banded.sensitivity, banded.offset, held, scaling.velocity, scaling.acceleration
    )
    all_starts = np.concatenate([screen.s_idx - 1 - banded_qp.REACH, starts])
    all_values = np.concatenate([values, knot_values])
    for j in range(n_spans):
        unit = np.zeros(n_spans)
        unit[j] = 1.0
        assert np.allclose(banded_qp.rows_product(all_starts, all_values, unit), rows[:, j], rtol=1e-10, atol=1e-12)


def _random_qp(seed: int, infeasible: bool = False) -> tuple[banded_qp.BandedQp, np.ndarray, np.ndarray]:
    """A banded QP (B positive definite, a low-rank part with a negative coefficient, the sum convex), and its dense
    Hessian and rows."""
    rng = np.random.default_rng(seed)
    n, m, w = 90, 240, banded_qp.HALF_WIDTH
    b = np.zeros((n, n))
    for i in range(n):
        for j in range(i, min(n, i + 5)):
            b[i, j] = b[j, i] = rng.normal(scale=0.2)
    b += np.diag(2 + rng.random(n))
    low_rank = rng.normal(size=(n, 2))
    coupling = np.diag([0.4, -0.001])
    band = np.zeros((n, 2 * w + 1))
    for i in range(n):
        for j in range(max(0, i - w), min(n, i + w + 1)):
            band[i, j - i + w] = b[i, j]
    starts = rng.integers(-4, n - 8, m)
    row_values = np.zeros((m, banded_qp.ROW_WIDTH))
    for i in range(m):
        width = int(rng.integers(2, 9))
        row_values[i, :width] = rng.normal(size=width)
    elastic = np.where(np.arange(m) < m // 2, -1.0, 0.0)
    shift = -0.4 if infeasible else 0.05
    upper = rng.random(m) * 0.5 + np.where(elastic < 0, shift, 0.05)
    lower = np.where(elastic < 0, -np.inf, -rng.random(m) - 0.2)
    qp = banded_qp.BandedQp(
        band, low_rank, coupling, rng.normal(size=n), 1e3, 1e-6, np.full(n, -0.5), np.ones(n), starts, row_values,
        elastic, lower, upper,
    )
    dense_rows = np.zeros((m, n))
    for i in range(m):
        for t in range(banded_qp.ROW_WIDTH):
            if 0 <= starts[i] + t < n:
                dense_rows[i, starts[i] + t] = row_values[i, t]
    return qp, b + low_rank @ coupling @ low_rank.T, dense_rows


@pytest.mark.parametrize(("seed", "infeasible"), [(1, False), (2, False), (3, True)])
@pytest.mark.parametrize("held", ["all", "half", "none"])
def test_the_interior_point_solves_what_daqp_solves(seed: int, infeasible: bool, held: str) -> None:
    """Every row held from the start, or only some (each other one joins where an iterate breaks it): the solution
    over every row, as DAQP's."""
    qp, hessian, rows = _random_qp(seed, infeasible)
    n, m = qp.cost.size, rows.shape[0]
    assert np.linalg.eigvalsh(hessian).min() > 0
    held_rows = {"all": np.ones(m, dtype=bool), "half": np.arange(m) % 2 == 0, "none": np.zeros(m, dtype=bool)}[held]
    solution = banded_qp.interior_point(qp, held=held_rows)
    assert solution is not None
    full = np.zeros((n + 1, n + 1))
    full[:n, :n], full[n, n] = hessian, qp.sigma_curvature
    cost = np.append(qp.cost, qp.price)
    x, _, flag, info = daqp.solve(
        full, cost, np.hstack([rows, qp.elastic[:, None]]), np.concatenate([qp.u_upper, [np.inf], qp.row_upper]),
        np.concatenate([qp.u_lower, [0.0], qp.row_lower]), np.zeros(n + 1 + m, dtype=np.int32),
    )
    assert flag == 1
    ours = np.append(solution.x, solution.sigma)

    def objective(z: np.ndarray) -> float:
        return float(0.5 * z @ full @ z + cost @ z)

    assert objective(ours) == pytest.approx(objective(x), rel=1e-7, abs=1e-7)
    assert np.abs(ours - x).max() <= 1e-4
    assert (solution.sigma > 1e-3) == infeasible  # the elastic variable relaxes only what cannot be kept
    lam = np.asarray(info["lam"])
    assert np.abs(solution.row_multipliers - lam[n + 1 :]).max() <= 1e-3 * max(1.0, np.abs(lam).max())


def test_centrality_correctors_solve_the_same_qps_in_fewer_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    """Gondzio's correctors change the interior point's path, not its solution; over these QPs they save
    iterations (recorded path QPs, bench/RESULTS.md session 23: 325 → 300 at 200 waypoints, 1,125 → 982 at 1,000)."""
    qps = [_random_qp(seed, infeasible)[0] for seed, infeasible in [(1, False), (2, False), (3, True), (4, False)]]
    solved = {}
    for correctors in (0, 1):
        monkeypatch.setattr(banded_qp, "_CENTRALITY_CORRECTORS", correctors)
        solved[correctors] = [banded_qp.interior_point(qp) for qp in qps]
    for plain, corrected in zip(solved[0], solved[1], strict=True):
        assert plain is not None and corrected is not None
        assert np.abs(corrected.x - plain.x).max() <= 1e-5
        assert corrected.sigma == pytest.approx(plain.sigma, abs=1e-6)
    assert sum(s.iterations for s in solved[1]) < sum(s.iterations for s in solved[0])


def _recorded_lazy_qps(monkeypatch: pytest.MonkeyPatch) -> list[tuple[banded_qp.BandedQp, np.ndarray, np.ndarray]]:
    """The banded QPs of a 200-waypoint tool path (`bench/core_solve.py`'s path 19) as the SQP gives them to the
    interior point: each with the rows it holds from the start and the multipliers it starts from."""
    rng = np.random.default_rng(200)
    for _ in range(20):
        waypoints = tool_path(load_profile("kinova_gen3_6dof"), rng, 200)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    recorded: list[tuple[banded_qp.BandedQp, np.ndarray, np.ndarray]] = []
    solve = banded_qp.interior_point

    def recording(  # type: ignore[no-untyped-def]
        qp: banded_qp.BandedQp, tolerance: float = 1e-8, duals: np.ndarray | None = None,
        held: np.ndarray | None = None,
    ):
        if duals is not None and held is not None:
            recorded.append((qp, duals.copy(), held.copy()))
        return solve(qp, tolerance, duals, held)

    monkeypatch.setattr(banded_qp, "interior_point", recording)
    plan(PlanProblem.create(load_profile("kinova_gen3_6dof"), waypoints, jerk_weight), sqp.SqpSolver())
    monkeypatch.setattr(banded_qp, "interior_point", solve)
    assert len(recorded) >= 10
    return recorded


def test_rows_held_as_they_break_solve_a_paths_qps_over_every_row(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a path's QPs, the rows the SQP holds from the start (a few of the thousands it screens) and the others
    joining where an iterate breaks them: the same solution as with every row held, and every row kept."""
    for qp, duals, held in _recorded_lazy_qps(monkeypatch):
        assert 0 < held.sum() < 0.2 * held.size  # most rows are left out
        lazy, every = banded_qp.interior_point(qp, duals=duals, held=held), banded_qp.interior_point(qp)
        assert lazy is not None and every is not None
        assert _qp_objective(qp, lazy) == pytest.approx(_qp_objective(qp, every), rel=1e-7, abs=1e-8)
        row_values = banded_qp.rows_product(qp.starts, qp.values, lazy.x) + qp.elastic * lazy.sigma
        assert np.all(row_values <= qp.row_upper + 1e-6) and np.all(row_values >= qp.row_lower - 1e-6)


def test_the_last_multipliers_solve_the_same_qps_in_fewer_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a path's QPs, the interior point started from the multipliers the rows had in the last SQP iteration's
    QP (`duals`) and from its own start: the same solutions, and the started ones took fewer iterations in all
    (bench/RESULTS.md, session 24: 7,541 → 6,933 over 20 such paths; on random QPs, which converge in 9–10
    iterations from the own start, a start does not save any)."""
    started_iterations = own_iterations = 0
    for qp, duals, held in _recorded_lazy_qps(monkeypatch):
        if not duals.any():
            continue
        started, own = banded_qp.interior_point(qp, duals=duals, held=held), banded_qp.interior_point(qp, held=held)
        assert started is not None and own is not None
        # to the interior point's tolerance (its gap at most 1e-8 of the cost's scale)
        assert _qp_objective(qp, started) == pytest.approx(_qp_objective(qp, own), rel=1e-7, abs=1e-8)
        assert np.abs(started.x - own.x).max() <= 1e-4  # the QPs are degenerate: the interior point's own scatter
        started_iterations, own_iterations = started_iterations + started.iterations, own_iterations + own.iterations
    assert started_iterations < own_iterations


def test_a_held_solution_that_breaks_a_row_left_out_is_solved_again_with_every_row(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """`sqp._banded_lazy_solution` returns only solutions that keep every row: where the interior point stopped at
    its acceptable tolerance with a broken row left out (here: the first solve, its rows never tested, stopped after
    3 iterations), the QP is solved again with every row held."""
    qp, _, _ = _random_qp(2)
    system = sqp._BandedSystem.__new__(sqp._BandedSystem)
    for name, value in (("band", qp.band), ("energy_gradients", qp.low_rank), ("coupling", qp.coupling),
                        ("cost", qp.cost)):
        object.__setattr__(system, name, value)
    held = np.zeros(qp.starts.size, dtype=bool)
    calls: list[tuple[np.ndarray | None, banded_qp.BandedSolution | None]] = []
    solve = banded_qp.interior_point

    def recording(  # type: ignore[no-untyped-def]
        qp: banded_qp.BandedQp, tolerance: float = 1e-8, duals: np.ndarray | None = None,
        held: np.ndarray | None = None,
    ):
        with monkeypatch.context() as patch:
            if held is not None:
                for name, value in (("_HOLD_CHECK_AT", -1.0), ("_ACCEPTABLE", 1e9), ("_IPM_MAX_ITERATIONS", 3)):
                    patch.setattr(banded_qp, name, value)
            solution = solve(qp, tolerance, duals, held)
        calls.append((held, solution))
        return solution

    monkeypatch.setattr(banded_qp, "interior_point", recording)
    solution = sqp._banded_lazy_solution(
        system, qp.starts, qp.values, qp.elastic, qp.row_lower, qp.row_upper, qp.u_lower, qp.u_upper,
        qp.sigma_curvature, held, np.zeros(qp.starts.size),
    )
    assert [held_rows is held for held_rows, _ in calls] == [True, False]
    first = calls[0][1]
    assert first is not None and not first.converged
    first_values = banded_qp.rows_product(qp.starts, qp.values, first.x) + qp.elastic * first.sigma
    assert np.any(first_values > qp.row_upper + 1e-6)
    assert solution is not None and solution.converged
    row_values = banded_qp.rows_product(qp.starts, qp.values, solution.x) + qp.elastic * solution.sigma
    assert np.all(row_values <= qp.row_upper + 1e-6) and np.all(row_values >= qp.row_lower - 1e-6)


def test_a_converged_solution_tests_every_row_left_out() -> None:
    """Whatever `_HOLD_CHECK_AT`, the converged iterate tests the rows left out: a converged solution keeps every
    row, so the caller need not test them again."""
    qp, _, _ = _random_qp(2)
    for check_at in (-1.0, 10.0):
        solution = banded_qp._interior_point(
            qp.band, qp.low_rank, qp.coupling, qp.cost, qp.price, qp.sigma_curvature, qp.u_lower, qp.u_upper,
            qp.starts.astype(np.int64), qp.values, qp.elastic, qp.row_lower, qp.row_upper, 1e-8, 1e-6, 60, 1,
            np.zeros(qp.starts.size), np.zeros(qp.starts.size, dtype=bool), check_at, 1e-6,
        )
        assert solution[0] == 0
        row_values = banded_qp.rows_product(qp.starts, qp.values, solution[1]) + qp.elastic * solution[2]
        assert np.all(row_values <= qp.row_upper + 1e-6) and np.all(row_values >= qp.row_lower - 1e-6)


def test_duals_of_another_shape_are_refused() -> None:
    qp = _random_qp(1)[0]
    with pytest.raises(ValueError, match="duals for"):
        banded_qp.interior_point(qp, duals=np.zeros(qp.starts.size + 1))


def test_held_flags_of_another_shape_are_refused() -> None:
    qp = _random_qp(1)[0]
    with pytest.raises(ValueError, match="held flags for"):
        banded_qp.interior_point(qp, held=np.ones(qp.starts.size - 1, dtype=bool))


def _qp_objective(qp: banded_qp.BandedQp, solution: banded_qp.BandedSolution) -> float:
    u, sigma = solution.x, solution.sigma
    hessian_u = banded_qp.band_product(qp.band, u) + qp.low_rank @ (qp.coupling @ (qp.low_rank.T @ u))
    return float(0.5 * u @ hessian_u + qp.cost @ u + qp.price * sigma + 0.5 * qp.sigma_curvature * sigma**2)


def _banded(dense: np.ndarray, w: int) -> np.ndarray:
    n = dense.shape[0]
    band = np.zeros((n, 2 * w + 1))
    for i in range(n):
        for j in range(max(0, i - w), min(n, i + w + 1)):
            band[i, j - i + w] = dense[i, j]
    return band


def test_the_convexified_b_scales_down_only_the_negative_local_curvature() -> None:
    """B = B₊ + B₋ (B₊ PSD): B itself where it is positive definite, else B₊ + θB₋ for the largest θ (to 2⁻¹⁰) at
    which the sum still is."""
    rng = np.random.default_rng(4)
    n, w = 120, banded_qp.HALF_WIDTH
    positive = 0.1 * np.eye(n)
    for i in range(0, n - 5, 3):  # overlapping local PSD blocks, as Σ Wᵀ H⁺ W makes them
        local = rng.normal(size=(6, 6))
        positive[i : i + 6, i : i + 6] += local @ local.T
    negative = np.zeros((n, n))
    for i in (10, 50, 90):
        local = rng.normal(size=(4, 1))
        negative[i : i + 4, i : i + 4] -= 3.0 * local @ local.T
    mild = positive + 0.01 * negative
    assert np.linalg.eigvalsh(mild).min() > 0
    band, theta = banded_qp.convexified(_banded(mild, w), _banded(0.01 * negative, w))
    assert theta == 1.0 and np.array_equal(band, _banded(mild, w))
    strong = positive + negative
    assert np.linalg.eigvalsh(strong).min() < 0
    band, theta = banded_qp.convexified(_banded(strong, w), _banded(negative, w))
    assert 0.0 < theta < 1.0
    assert np.allclose(_dense_band(band), positive + theta * negative, rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(positive + theta * negative).min() > 0
    assert np.linalg.eigvalsh(positive + (theta + 2.0**-9) * negative).min() < 0  # the largest θ, to 2⁻¹⁰


def test_the_convex_coupling_keeps_the_hessian_positive_and_changes_only_what_it_must() -> None:
    rng = np.random.default_rng(6)
    n, w = 60, banded_qp.HALF_WIDTH
    dense = np.diag(rng.uniform(1.0, 5.0, n))
    band = _banded(dense, w)
    gradients = rng.normal(size=(n, 3))
    safe = np.diag([0.5, -0.01, 0.2])
    assert np.array_equal(banded_qp.convex_coupling(band, gradients, safe, 1e-3), safe)
    unsafe = np.diag([0.5, -10.0, 0.2])
    assert np.linalg.eigvalsh(dense + gradients @ unsafe @ gradients.T).min() < 0
    convex = banded_qp.convex_coupling(band, gradients, unsafe, 1e-3)
    total = dense + gradients @ convex @ gradients.T
    relative = np.linalg.eigvals(np.linalg.solve(dense, total)).real
    assert relative.min() == pytest.approx(1e-3, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_banded_engine_plans_what_the_dense_one_plans(seed: int) -> None:
    """The same plans through `banded_from=2` as through the dense condensed QP: 30-waypoint tool paths."""
    from trajplan.core.planner import plan
    from trajplan.learn.dataset import tool_path

    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(100 + seed)
    problem = PlanProblem.create(profile, tool_path(profile, rng, 30)[0], float(rng.uniform(0.1, 0.9)))
    dense = plan(problem, sqp.SqpSolver(sqp.SolverSettings(banded_from=0)), knots_per_interval=1)
    banded = plan(problem, sqp.SqpSolver(sqp.SolverSettings(banded_from=2)), knots_per_interval=1)
    assert banded.status == dense.status == "optimal"
    assert banded.objective == pytest.approx(dense.objective, rel=2e-5)


@pytest.mark.parametrize("n_waypoints", [160, 240])
def test_a_long_path_is_planned_by_the_banded_qp_by_default(monkeypatch: pytest.MonkeyPatch, n_waypoints: int) -> None:
    """From `banded_from` (150) spans a one-span spline takes the banded QP (no dense or sparse one), and its plan
    converges and passes the planner's independent check."""
    from trajplan.core.planner import plan

    calls = {"banded": 0, "other": 0}
    banded, dense, sparse = sqp._banded_step, sqp._condensed_step, sqp._sparse_step

    def counted(kind, function):  # type: ignore[no-untyped-def]
        def wrapper(*args, **kwargs):  # type: ignore[no-untyped-def]
            calls[kind] += 1
            return function(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(sqp, "_banded_step", counted("banded", banded))
    monkeypatch.setattr(sqp, "_condensed_step", counted("other", dense))
    monkeypatch.setattr(sqp, "_sparse_step", counted("other", sparse))
    t = np.linspace(0.0, 1.0, n_waypoints)
    waypoints = np.stack([0.8 * np.sin(2 * np.pi * (t + 0.1 * k)) for k in range(6)], axis=1)
    problem = PlanProblem.create(load_profile("kinova_gen3_6dof"), waypoints, 0.5)
    result = plan(problem, sqp.SqpSolver(), knots_per_interval=1)
    assert result.status == "optimal"
    assert calls["banded"] >= result.iterations > 3 and calls["other"] == 0


def test_warm_up_compiles_the_banded_kernels() -> None:
    """A worker's warm-up reaches the banded QP's compiled kernels, so that the first long path it plans does not
    compile them (seconds, past a request's deadline: a 400-waypoint request timed out so). A fresh process: in this
    one other tests have compiled them already."""
    import subprocess
    import sys

    script = (
        "from trajplan.core import banded_qp, sqp\n"
        "sqp.SqpSolver().warm_up()\n"
        "names = ['truncated_sensitivity', 'knot_state_steps', 'reduced_objective', 'band_product',\n"
        "         'hull_rows', 'knot_rows', 'rows_product', '_interior_point', '_arrowhead_eigenpairs',\n"
        "         'largest_eigenvalue', 'positive_definite', '_positive_definite_solve']\n"
        "print(sorted(name for name in names if not getattr(banded_qp, name).signatures))\n"
    )
    output = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert output.strip().splitlines()[-1] == "[]"


def _eigh_negative_parts(blocks: np.ndarray) -> np.ndarray:
    values, vectors = np.linalg.eigh(blocks)
    return (vectors * np.minimum(values, 0.0)[..., None, :]) @ np.swapaxes(vectors, -1, -2)


def _negative_parts(blocks: np.ndarray, state_curvature: np.ndarray) -> np.ndarray:
    """λ u uᵀ (S, K, 7, 7) from `banded_qp.negative_eigenpairs`."""
    values, vectors = banded_qp.negative_eigenpairs(blocks, state_curvature)
    return values[..., None, None] * vectors[..., :, None] * vectors[..., None, :]


def _path_blocks(n_waypoints: int, seed: int):  # type: ignore[no-untyped-def]
    """A random-walk iterate, its banded system and span blocks (random row multipliers)."""
    scaling, layout, current, rng = _iterate(n_waypoints, seed)
    multipliers = rng.normal(scale=0.3, size=(layout.n_spans, layout.dof, kernel.N_ROWS))
    terms = current.terms
    energy_weight, _ = sqp._objective_weights(scaling, current)
    blocks, local_gradients, energy_gradients = condensed_qp.local_terms(
        sqp._row_weights(scaling, multipliers, current), terms.dd_h, terms.dd_h_state, terms.energy_dd_h,
        terms.energy_dd_h_state, terms.energy_dd_state, terms.energy_d_h, terms.energy_d_state, energy_weight,
    )
    system = sqp._BandedSystem.create(scaling, current, multipliers, sqp._CLIP_FLOOR)
    return current, system, blocks, local_gradients, energy_gradients


def test_the_negative_parts_are_numpys_on_a_paths_blocks() -> None:
    """`negative_eigenpairs` (the secular equation of each block's arrowhead form) against numpy's eigh of every
    block, on the span blocks of a random-walk iterate with random row multipliers: each block has a negative part,
    and both agree to 1e-13 of its largest entry."""
    current, _, blocks, _, _ = _path_blocks(60, 4)
    want = _eigh_negative_parts(blocks)
    have = _negative_parts(blocks, current.terms.energy_dd_state)
    largest = np.abs(blocks).max(axis=(2, 3))
    assert (np.abs(want).max(axis=(2, 3)) > 1e-12 * largest).all()
    assert (np.abs(have - want).max(axis=(2, 3)) <= 1e-13 * largest).all()


@pytest.mark.parametrize("n_waypoints", [12, 80])
def test_the_negative_band_is_the_reduced_objective_of_the_negative_parts(n_waypoints: int) -> None:
    """`negative_band` (rank one a block) against `reduced_objective` of the blocks' negative parts, within and
    beyond REACH: the same band to 1e-12 of its largest entry."""
    current, system, blocks, local_gradients, energy_gradients = _path_blocks(n_waypoints, 6)
    values, vectors = banded_qp.negative_eigenpairs(blocks, current.terms.energy_dd_state)
    parts = values[..., None, None] * vectors[..., :, None] * vectors[..., None, :]
    want = banded_qp.reduced_objective(
        current.spans, system.sensitivity, system.offset, parts, local_gradients, energy_gradients, 0.0
    )[0]
    have = banded_qp.negative_band(current.spans, system.sensitivity, system.offset, values, vectors)
    assert np.abs(want).max() > 0.0
    assert np.abs(have - want).max() <= 1e-12 * np.abs(want).max()


@pytest.mark.parametrize("seed", range(6))
def test_the_negative_parts_of_random_arrowhead_blocks(seed: int) -> None:
    """Random blocks [[a, bᵀ], [b, w·E]] with E positive semidefinite of rank 3 (as a span's jerk energy: zero on
    the quadratics), some with a large a (no negative eigenvalue: the part is 0), some with w = 0."""
    rng = np.random.default_rng(seed)
    n_spans, dof = 7, 3
    factor = rng.normal(size=(n_spans, 6, 3))
    curvature = factor @ np.swapaxes(factor, 1, 2) * np.exp(rng.normal(scale=2.0, size=(n_spans, 1, 1)))
    weights = np.where(rng.random(dof) < 0.2, 0.0, np.exp(rng.normal(size=dof)))
    blocks = np.zeros((n_spans, dof, 7, 7))
    blocks[:, :, 1:, 1:] = curvature[:, None] * weights[None, :, None, None]
    b = rng.normal(size=(n_spans, dof, 6)) * np.exp(rng.normal(scale=2.0, size=(n_spans, dof, 1)))
    blocks[:, :, 0, 1:] = blocks[:, :, 1:, 0] = b
    blocks[:, :, 0, 0] = rng.normal(scale=3.0, size=(n_spans, dof))
    blocks[0, :, 0, 1:] = blocks[0, :, 1:, 0] = 0.0  # a block that is diagonal in (h, states): negative iff a < 0
    blocks[1, :, 0, 0] = 1e9 * np.abs(blocks[1]).max()  # ... and positive definite where b is in E's range
    want = _eigh_negative_parts(blocks)
    have = _negative_parts(blocks, curvature)
    largest = np.abs(blocks).max(axis=(2, 3))
    assert (np.abs(have - want).max(axis=(2, 3)) <= 1e-12 * largest).all()


def test_a_long_paths_first_qp_converges_without_every_row_held(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first QP of a 1,000-waypoint tool path (core_solve's path 3: 8,408 rows, 238 held from the start, the
    rest joining in many rounds) converges in the lazy interior point, within `_IPM_MAX_ITERATIONS` (68 iterations;
    at 60 it stopped there and was solved a second time with every row held)."""
    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(1000)  # core_solve's seed for 1,000 waypoints
    for _ in range(4):
        waypoints = tool_path(profile, rng, 1000)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    problem = PlanProblem.create(profile, waypoints, jerk_weight)
    start = heuristic_time_law(problem)
    solved: list[tuple[int, int]] = []  # (status, rows held from the start)
    compiled = banded_qp._interior_point

    def recorded(*args):  # type: ignore[no-untyped-def]
        out = compiled(*args)
        solved.append((out[0], int(args[18].sum())))
        return out

    monkeypatch.setattr(banded_qp, "_interior_point", recorded)
    solver = sqp.SqpSolver(sqp.SolverSettings(max_iterations=1))
    ones = np.ones(problem.n_waypoints - 1, dtype=np.int64)
    solver.solve(problem, start.intervals, np.array(problem.waypoints, dtype=float), ones)
    assert len(solved) == 1
    status, held = solved[0]
    assert status == 0 and held < 1000
