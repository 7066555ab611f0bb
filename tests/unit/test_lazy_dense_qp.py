"""The condensed QP's lazy rows (`sqp._dense_qp`) give DAQP's answer on every row at once: the same solution and
multipliers, on seeded QPs whose active rows start far from their bounds, near them, or both; and a re-solve that
starts from the last QP's active set gives the fresh QP's step; rows left out that the step's linearisation keeps
inside (`sqp._linearly_kept`, computed as the derivative along the step) leave that step as it is."""

from __future__ import annotations

import dataclasses

import daqp
import numpy as np
import pytest
from trajplan.core import span_kernel as kernel
from trajplan.core import sqp
from trajplan.core.paths import random_walk
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile


def _random_qp(seed: int, n: int, m: int, near: float) -> tuple[np.ndarray, ...]:
    """A strictly convex QP (n variables, m rows) whose unconstrained minimum violates many rows; a fraction `near`
    of the rows have their bound within the lazy slack of x = 0, the others up to 3× further."""
    rng = np.random.default_rng(seed)
    factor = rng.standard_normal((n, n))
    hessian = factor @ factor.T + 0.1 * np.eye(n)
    cost = -3.0 * rng.standard_normal(n)
    rows = rng.standard_normal((m, n))
    close = rng.random(m) < near
    row_upper = np.where(close, rng.uniform(0.0, sqp._LAZY_SLACK, m), rng.uniform(sqp._LAZY_SLACK, 3.0, m))
    row_lower = np.where(rng.random(m) < 0.5, -np.inf, -row_upper - rng.uniform(0.0, 1.0, m))
    upper = np.concatenate([np.full(n, 2.0), row_upper])
    lower = np.concatenate([np.full(n, -2.0), row_lower])
    return hessian, cost, rows, upper, lower


def _full(hessian, cost, rows, upper, lower) -> tuple[np.ndarray, np.ndarray]:
    x, _, exitflag, info = daqp.solve(hessian, cost, rows, upper, lower, np.zeros(upper.size, np.int32))
    assert exitflag > 0
    return np.asarray(x), np.asarray(info["lam"])


@pytest.mark.parametrize("near", [0.0, 0.1, 1.0])
@pytest.mark.parametrize("seed", range(8))
def test_lazy_rows_give_the_full_qps_solution(seed: int, near: float) -> None:
    qp = _random_qp(seed, n=12, m=80, near=near)
    solved = sqp._dense_qp(*qp)
    assert solved is not None
    x, multipliers = solved
    want_x, want_multipliers = _full(*qp)
    hessian, cost, rows, upper, lower = qp
    values = np.concatenate([x, rows @ x])
    assert np.all(values <= upper + 1e-6) and np.all(values >= lower - 1e-6)
    np.testing.assert_allclose(x, want_x, atol=1e-7)
    np.testing.assert_allclose(multipliers, want_multipliers, atol=1e-6)
    assert np.count_nonzero(multipliers[12:]) > 0  # some row is active: the rounds had something to find


def test_a_row_far_from_its_bound_at_the_start_is_found_when_the_step_reaches_it() -> None:
    """Every row starts outside the first working set (slack ≥ the lazy slack), and the unconstrained step
    crosses one of them: the answer must hold it."""
    hessian = np.eye(2)
    cost = np.array([-5.0, 0.0])  # unconstrained minimum at x = (5, 0)
    rows = np.array([[1.0, 0.0], [0.0, 1.0]])
    upper = np.array([10.0, 10.0, 1.0, 1.0])
    lower = np.array([-10.0, -10.0, -np.inf, -np.inf])
    solved = sqp._dense_qp(hessian, cost, rows, upper, lower)
    assert solved is not None
    x, multipliers = solved
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-9)
    assert multipliers[2] == pytest.approx(4.0)  # ∂(objective)/∂(bound) of the row that holds x₀ at 1
    assert multipliers[3] == 0.0


def _seeded_iterate(n_waypoints: int, knots_per_interval: int, seed: int):  # type: ignore[no-untyped-def]
    """A seeded random-walk problem (λ = 0.3), its scaling and layout, and an iterate on random spans (0.2–0.6 s)
    through the waypoints (the in-between knots at the next waypoint's position)."""
    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(seed)
    problem = PlanProblem.create(profile, random_walk(profile, n_waypoints, rng), 0.3)
    n_spans = knots_per_interval * (n_waypoints - 1)
    positions = np.repeat(problem.waypoints, knots_per_interval, axis=0)[: n_spans + 1].copy()
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.full(n_waypoints - 1, knots_per_interval))
    return rng, scaling, layout, sqp._project(scaling, rng.uniform(0.2, 0.6, n_spans), positions)


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval", "seed"), [(12, 1, 0), (24, 1, 1), (40, 1, 2), (8, 2, 3)])
def test_a_re_solve_with_rows_added_gives_the_fresh_qps_step(
    n_waypoints: int, knots_per_interval: int, seed: int
) -> None:
    """A screened step's re-solve (`sqp._screened_step`: the same iterate, rows added) reuses the condensed
    objective and starts DAQP from the last QP's active set: its step is the one a QP built afresh takes."""
    rng, scaling, layout, current = _seeded_iterate(n_waypoints, knots_per_interval, seed)
    settings = sqp.SolverSettings()
    reuse = sqp._CondensedReuse()
    first = sqp._solve_qp(scaling, layout, current, None, settings, None, reuse)
    assert first is not None and reuse.system is not None and reuse.dual is not None
    assert np.count_nonzero(reuse.dual) > 0  # something was active, so the restart had an active set to take
    system = reuse.system
    left_out = np.argwhere(~first.screened & scaling.row_exists[None])
    added = np.zeros_like(first.screened)
    for s, k, r in left_out[rng.choice(len(left_out), size=min(20, len(left_out)), replace=False)]:
        added[s, k, r] = True
    extra = (added, np.zeros_like(first.knots_screened))
    again = sqp._solve_qp(scaling, layout, current, None, settings, extra, reuse)
    fresh = sqp._solve_qp(scaling, layout, current, None, settings, extra)
    assert again is not None and fresh is not None
    assert reuse.system is system  # the objective was not built again
    np.testing.assert_allclose(again.x, fresh.x, atol=1e-8)
    assert again.model_change == pytest.approx(fresh.model_change, rel=1e-9, abs=1e-12)
    assert np.array_equal(again.screened, fresh.screened)


def _first_step(n_waypoints: int, knots_per_interval: int, seed: int):  # type: ignore[no-untyped-def]
    """`_seeded_iterate` and the first screened QP's step around it."""
    rng, scaling, layout, current = _seeded_iterate(n_waypoints, knots_per_interval, seed)
    step = sqp._solve_qp(scaling, layout, current, None, sqp.SolverSettings())
    assert step is not None
    return rng, scaling, layout, current, step


@pytest.mark.parametrize(("n_waypoints", "seed"), [(12, 0), (24, 1), (40, 2)])
def test_the_rows_linearisation_is_the_derivative_along_the_step(n_waypoints: int, seed: int) -> None:
    """`sqp._linearised_rows` at a small fraction of the step (linear in it) agrees with the rows of the iterate
    projected there (finite differences), for every hull row and inner knot state."""
    _, scaling, layout, current, step = _first_step(n_waypoints, 1, seed)
    every_row = scaling.row_exists[None].repeat(layout.n_spans, axis=0)
    every_row[1:, :, kernel._FIRST_JERK_HULL_ROW] = False  # the left span's last jerk row (the iterate holds 0 there)
    every_knot = np.ones((layout.n_spans + 1, layout.dof, 2), dtype=bool)
    hull, knots = sqp._linearised_rows(scaling, layout, current, step, every_row, every_knot)
    alpha = 1e-6
    moved = sqp._project(scaling, *sqp._stepped(layout, current, step, alpha))
    s_idx, k_idx, r_idx = np.nonzero(every_row)
    want_hull = (moved.hull - current.hull)[s_idx, k_idx, r_idx] / alpha
    have_hull = (hull - current.hull[s_idx, k_idx, r_idx])
    np.testing.assert_allclose(have_hull, want_hull, atol=1e-4 * np.abs(want_hull).max())
    inner = current.knot_ratios[1:-1].transpose(2, 0, 1).ravel()
    want_knots = (moved.knot_ratios[1:-1].transpose(2, 0, 1).ravel() - inner) / alpha
    np.testing.assert_allclose(knots - inner, want_knots, atol=1e-4 * np.abs(want_knots).max())


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval", "seed"), [(12, 1, 0), (24, 1, 1), (40, 1, 2), (8, 2, 3)])
def test_rows_kept_by_the_linearisation_leave_the_step_as_it_is(
    n_waypoints: int, knots_per_interval: int, seed: int
) -> None:
    """Rows the QP left out whose linearisation holds at its step (`sqp._linearly_kept`): the QP holding them
    takes the same step, so `_screened_step` need not solve it again. Rows it breaks are not kept."""
    rng, scaling, layout, current, step = _first_step(n_waypoints, knots_per_interval, seed)
    left_out = ~step.screened & scaling.row_exists[None]
    no_knots = np.zeros_like(step.knots_screened)
    hull, _ = sqp._linearised_rows(scaling, layout, current, step, left_out, no_knots)
    inside = np.zeros_like(left_out)
    inside[tuple(np.argwhere(left_out)[np.abs(hull) <= sqp._BOUND].T)] = True
    chosen = np.zeros_like(left_out)
    picks = np.argwhere(inside)
    for s, k, r in picks[rng.choice(len(picks), size=min(20, len(picks)), replace=False)]:
        chosen[s, k, r] = True
    assert chosen.any()
    assert sqp._linearly_kept(scaling, layout, current, step, chosen, no_knots)
    again = sqp._solve_qp(scaling, layout, current, None, sqp.SolverSettings(), (chosen, no_knots))
    assert again is not None
    np.testing.assert_allclose(again.x, step.x, atol=1e-7)
    # the same rows against a step that moves them further: the longest multiple the linearisation cannot keep
    values = hull[chosen[left_out]]
    slopes = values - current.hull[chosen]
    longer = dataclasses.replace(step, x=step.x * 4.0 / np.abs(slopes).max())
    assert not sqp._linearly_kept(scaling, layout, current, longer, chosen, no_knots)
