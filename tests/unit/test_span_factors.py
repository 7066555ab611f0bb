"""The banded QP's span curve (`sqp._span_factors`): a shrinking span moves along 1 / (1 − αu) instead of 1 + αu.
Both agree with the QP's linearisation to first order; along the reciprocal the term of a hull row that goes as 1/h
is exactly linear in u, so the rows the QP holds at their bounds are not carried far past them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from trajplan.core import span_kernel as kernel
from trajplan.core import sqp
from trajplan.core.paths import random_walk
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.warm_start import heuristic_start


@given(st.lists(st.floats(-0.5, 1.0), min_size=1, max_size=30), st.floats(1e-3, 2.0))
def test_a_shrinking_spans_reciprocal_is_linear_in_its_step(steps: list[float], span: float) -> None:
    u = np.array(steps)
    factors = sqp._span_factors(u)
    assert np.all(factors > 0.0)
    shrinking = u < 0.0
    np.testing.assert_allclose(1.0 / (span * factors[shrinking]), (1.0 - u[shrinking]) / span, rtol=1e-12)
    np.testing.assert_array_equal(factors[~shrinking], 1.0 + u[~shrinking])


def test_the_curve_agrees_with_the_linearisation_to_first_order() -> None:
    u = np.array([-0.5, -0.1, 0.0, 0.3, 1.0])
    alpha = 1e-7
    np.testing.assert_allclose((sqp._span_factors(alpha * u) - 1.0) / alpha, u, rtol=1e-6, atol=1e-12)


def test_the_shrink_curvature_is_the_objectives_second_derivative_along_the_curve() -> None:
    """For an objective linear in the spans, g·(factors(αu) − 1), the second derivative at α = 0 (a one-sided
    difference: the curve is followed forward only) is what `_shrink_curvature` adds to the QP's xᵀHx."""
    rng = np.random.default_rng(0)
    gradient, u = rng.normal(size=40), rng.uniform(-0.5, 0.5, 40)

    def along(alpha: float) -> float:
        return float(gradient @ (sqp._span_factors(alpha * u) - 1.0))

    h = 1e-4
    second = (along(2 * h) - 2 * along(h) + along(0.0)) / h**2
    assert second == pytest.approx(sqp._shrink_curvature(gradient, u), rel=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_banded_steps_full_step_breaks_the_velocity_rows_far_less(seed: int) -> None:
    """The first banded QP's step on a 200-waypoint random walk from the heuristic start halves some spans' lengths
    (its trust region): along 1 + u that took its held velocity rows 33–56 % past their limits (seeds 0–2), along
    the reciprocal 4–19 %."""
    profile = load_profile("kinova_gen3_6dof")
    problem = PlanProblem.create(profile, random_walk(profile, 200, np.random.default_rng(seed)), 0.3)
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.ones(problem.n_waypoints - 1, dtype=np.int64))
    spans = np.asarray(heuristic_start(problem).intervals, dtype=float)
    current = sqp._project(scaling, spans, np.array(problem.waypoints, dtype=float))
    step = sqp._solve_qp(scaling, layout, current, None, sqp.SolverSettings())
    assert step is not None and step.reciprocal_shrink  # the banded engine's step
    velocity_rows = kernel.ROW_LIMIT[kernel.HULL_ROWS] == 1

    def worst_velocity(candidate: sqp._Step) -> float:
        reached = sqp._project(scaling, *sqp._stepped(layout, current, candidate, 1.0))
        return float(np.abs(reached.hull[:, :, velocity_rows]).max())

    reciprocal = worst_velocity(step)
    linear = worst_velocity(dataclasses.replace(step, reciprocal_shrink=False))
    assert linear > 1.3
    assert reciprocal - 1.0 < 0.6 * (linear - 1.0)
    # above `shrink_curve_up_to` spans the banded step keeps 1 + αu
    capped = sqp._solve_qp(scaling, layout, current, None, sqp.SolverSettings(shrink_curve_up_to=layout.n_spans - 1))
    assert capped is not None and not capped.reciprocal_shrink
    np.testing.assert_allclose(capped.x, step.x, rtol=0, atol=1e-9 * np.abs(step.x).max())


def test_a_dense_qps_step_moves_its_spans_along_one_plus_u() -> None:
    profile = load_profile("kinova_gen3_6dof")
    problem = PlanProblem.create(profile, random_walk(profile, 12, np.random.default_rng(0)), 0.3)
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.ones(problem.n_waypoints - 1, dtype=np.int64))
    spans = np.asarray(heuristic_start(problem).intervals, dtype=float)
    current = sqp._project(scaling, spans, np.array(problem.waypoints, dtype=float))
    step = sqp._solve_qp(scaling, layout, current, None, sqp.SolverSettings())
    assert step is not None and not step.reciprocal_shrink
    moved, _ = sqp._stepped(layout, current, step, 1.0)
    np.testing.assert_allclose(moved, np.maximum(spans * (1.0 + step.x[: layout.n_spans]), sqp.MIN_SPAN_S))
