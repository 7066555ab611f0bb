"""The condensed QP's lazy rows (`sqp._dense_qp`) give DAQP's answer on every row at once: the same solution and
multipliers, on seeded QPs whose active rows start far from their bounds, near them, or both; and a re-solve that
starts from the last QP's active set gives the fresh QP's step."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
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


@pytest.mark.parametrize(("n_waypoints", "knots_per_interval", "seed"), [(12, 1, 0), (24, 1, 1), (40, 1, 2), (8, 2, 3)])
def test_a_re_solve_with_rows_added_gives_the_fresh_qps_step(
    n_waypoints: int, knots_per_interval: int, seed: int
) -> None:
    """A screened step's re-solve (`sqp._screened_step`: the same iterate, rows added) reuses the condensed
    objective and starts DAQP from the last QP's active set: its step is the one a QP built afresh takes."""
    profile = load_profile("kinova_gen3_6dof")
    rng = np.random.default_rng(seed)
    problem = PlanProblem.create(profile, random_walk(profile, n_waypoints, rng), 0.3)
    n_spans = knots_per_interval * (n_waypoints - 1)
    positions = np.repeat(problem.waypoints, knots_per_interval, axis=0)[: n_spans + 1].copy()
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.full(n_waypoints - 1, knots_per_interval))
    current = sqp._project(scaling, rng.uniform(0.2, 0.6, n_spans), positions)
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
