"""The condensed QP's lazy rows (`sqp._dense_qp`) give DAQP's answer on every row at once: the same solution and
multipliers, on seeded QPs whose active rows start far from their bounds, near them, or both."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from trajplan.core import sqp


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
