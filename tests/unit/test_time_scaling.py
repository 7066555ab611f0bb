"""The moving-ends time scaling (`core/time_scaling.py`): the limit ratios and the objective it derives for a scale s
from one interpolation equal those of the trajectory interpolated again on the knots × s."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import sqp, time_scaling
from trajplan.core.evaluate import evaluate_knots, rescaled
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.spline import times_from_intervals
from trajplan.core.time_scaling import MovingEndsScaling
from trajplan.core.warm_start import candidate_shapes, time_scaled_starts


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("scale", [0.7, 1.3, 2.0])
def test_three_parts_match_a_fresh_interpolation(seed: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    profile = load_profile("kinova_gen3_6dof")
    waypoints = np.cumsum(rng.uniform(-0.3, 0.3, (6, 6)), axis=0)
    limits = profile.limits
    state = {"velocity": (0.2 * limits.velocity * rng.uniform(-1, 1, 6)).tolist(),
             "acceleration": (0.2 * limits.acceleration * rng.uniform(-1, 1, 6)).tolist()}
    problem = PlanProblem.create(profile, waypoints, 0.4, start_state=state, end_state=state)
    knot_times = times_from_intervals(rng.uniform(0.3, 1.0, 5))
    derived = MovingEndsScaling(problem, knot_times, waypoints)
    fresh = evaluate_knots(problem, knot_times * scale, waypoints, np.ones(len(waypoints) - 1, dtype=int))
    for kind, ratio in derived.ratios(scale).items():
        assert ratio == pytest.approx(fresh.hull_ratio[kind], rel=1e-9), kind
    assert derived.objective(scale) == pytest.approx(fresh.objective, rel=1e-9)


def test_the_best_scale_keeps_every_limit_and_beats_its_neighbours() -> None:
    profile = load_profile("kinova_gen3_6dof")
    waypoints = np.array([[0.0] * 6, [0.6, 0.3, -0.2, 0.4, 0.1, 0.5], [1.0, 0.1, 0.2, 0.8, -0.2, 1.0]])
    state = {"velocity": [0.3, 0.1, 0.0, 0.2, 0.0, 0.1]}
    problem = PlanProblem.create(profile, waypoints, 0.5, start_state=state)
    scaling = MovingEndsScaling(problem, np.array([0.0, 1.0, 2.0]), waypoints)
    best = scaling.best_scale()
    assert max(scaling.ratios(best).values()) <= 1.0
    for other in (best * 0.99, best * 1.01):
        inside = max(scaling.ratios(other).values()) <= 1.0
        assert not inside or scaling.objective(other) >= scaling.objective(best) - 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_the_kernel_built_scaling_matches_the_interpolated_one(seed: int) -> None:
    """`MovingEndsScaling.from_knot_states` on the three parts' knot states from the engine's banded solve (the
    SQP's line search and the moving-ends starts use it) gives the ratios and objective of the parts scipy
    interpolates, and the same best scale."""
    rng = np.random.default_rng(100 + seed)
    profile = load_profile("kinova_gen3_6dof")
    waypoints = np.cumsum(rng.uniform(-0.3, 0.3, (8, 6)), axis=0)
    limits = profile.limits
    share = 0.8 if seed % 2 else 0.3  # near the limits, at some scales the end states themselves hold the largest ratio
    problem = PlanProblem.create(
        profile, waypoints, 0.4,
        start_state={"velocity": (share * limits.velocity * rng.uniform(-1, 1, 6)).tolist(),
                     "acceleration": (0.1 * limits.acceleration * rng.uniform(-1, 1, 6)).tolist()},
        end_state={"velocity": (0.2 * limits.velocity * rng.uniform(-1, 1, 6)).tolist()},
    )
    intervals = rng.uniform(0.3, 1.0, 7)
    kernel_built = sqp._moving_ends_scaling(sqp._Scaling(problem), intervals, waypoints, bound=1.0)
    interpolated = MovingEndsScaling(problem, times_from_intervals(intervals), waypoints)
    for scale in (0.2, 0.5, 1.0, 1.7, 3.0, 8.0):
        for kind, ratio in interpolated.ratios(scale).items():
            assert kernel_built.ratios(scale)[kind] == pytest.approx(ratio, rel=1e-9, abs=1e-12), kind
        assert kernel_built.objective(scale) == pytest.approx(interpolated.objective(scale), rel=1e-9)
    assert kernel_built.best_scale() == pytest.approx(interpolated.best_scale(), rel=1e-6)


def test_moving_ends_starts_match_their_spline() -> None:
    """With moving ends the starts' scale, ratios and objective come from the kernel (`moving_ends_figures`);
    the spline built from the scaled intervals (scipy's interpolation and Bézier hull) agrees, and the scale
    matches the one searched on the parts scipy interpolates (`MovingEndsScaling`)."""
    rng = np.random.default_rng(7)
    profile = load_profile("kinova_gen3_6dof")
    limits = profile.limits
    for _ in range(4):
        waypoints = np.cumsum(rng.uniform(-0.3, 0.3, (10, 6)), axis=0)
        state = {"velocity": (0.3 * limits.velocity * rng.uniform(-1, 1, 6)).tolist()}
        problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)), start_state=state)
        for shape in candidate_shapes(problem):
            (start,) = time_scaled_starts(problem, [shape])
            evaluation = start.evaluation
            for kind, ratio in start.ratios.items():
                assert ratio == pytest.approx(evaluation.hull_ratio[kind], rel=1e-9, abs=1e-12), kind
            assert start.objective == pytest.approx(evaluation.objective, rel=1e-9)
            searched = MovingEndsScaling(problem, times_from_intervals(shape), waypoints).best_scale()
            np.testing.assert_allclose(start.intervals, shape * searched, rtol=1e-6)


def test_rescaling_a_moving_trajectory_takes_the_scale_searched_on_its_interpolated_parts() -> None:
    """`evaluate.rescaled` (fast mode's split starts, from the kernel: `sqp.moving_ends_scaling`) scales a moving
    trajectory written on more knots to the scale searched on the parts scipy interpolates; the result keeps
    every limit."""
    rng = np.random.default_rng(11)
    profile = load_profile("kinova_gen3_6dof")
    limits = profile.limits
    waypoints = np.cumsum(rng.uniform(-0.3, 0.3, (7, 6)), axis=0)
    problem = PlanProblem.create(profile, waypoints, 0.3, start_state={
        "velocity": (0.3 * limits.velocity * rng.uniform(-1, 1, 6)).tolist(),
        "acceleration": (0.2 * limits.acceleration * rng.uniform(-1, 1, 6)).tolist()})
    counts = np.full(6, 2)
    knot_times = times_from_intervals(np.repeat(rng.uniform(0.2, 0.6, 6), 2))
    positions = np.repeat(waypoints, 2, axis=0)[:13]
    positions[1::2] = (waypoints[:-1] + waypoints[1:]) / 2 + rng.uniform(-0.02, 0.02, (6, 6))
    evaluation = evaluate_knots(problem, knot_times, positions, counts)
    searched = MovingEndsScaling(problem, knot_times, positions).best_scale()
    result = rescaled(problem, evaluation)
    np.testing.assert_allclose(result.knot_times, knot_times * searched, rtol=1e-6)
    assert result.within_limits


def test_the_compiled_search_scores_scales_as_the_formulas_say() -> None:
    """The compiled search's objective is λ·Σ_k sqrt(s^−5 Σ_ij s^(i+j) M_ij,k / (T·s)) + (1 − λ)·T·s and its excess
    the summed ratios over the bound, written here with numpy; the scale it returns keeps every limit and no scale
    of a fine grid around it that keeps them is lower."""
    rng = np.random.default_rng(5)
    profile = load_profile("kinova_gen3_6dof")
    limits = profile.limits
    waypoints = np.cumsum(rng.uniform(-0.3, 0.3, (9, 6)), axis=0)
    problem = PlanProblem.create(profile, waypoints, 0.6, start_state={
        "velocity": (0.4 * limits.velocity * rng.uniform(-1, 1, 6)).tolist()})
    scaling = MovingEndsScaling(problem, times_from_intervals(rng.uniform(0.2, 0.8, 8)), waypoints)
    scales = np.geomspace(0.3, 4.0, 50)
    energy = scaling._energy
    powers = scales[:, None, None] ** np.add.outer(np.arange(3), np.arange(3))[None]
    joint_energy = np.maximum(np.einsum("gij,ijk->gk", powers, energy) * scales[:, None] ** -5.0, 0.0)
    duration = scaling._duration * scales
    expected = 0.6 * np.sqrt(joint_energy / duration[:, None]).sum(axis=1) + 0.4 * duration
    np.testing.assert_allclose(scaling._objectives(scales), expected, rtol=1e-12)
    table = np.stack([np.array(list(scaling.ratios(s).values())) for s in scales], axis=1)
    excess = np.maximum(table - 1.0, 0.0).sum(axis=0)
    np.testing.assert_allclose(time_scaling._scaled_excess(scaling._rows, scaling._ends, 1.0, scales), excess,
                               atol=1e-12)
    best = scaling.best_scale()
    assert max(scaling.ratios(best).values()) <= 1.0
    fine = np.geomspace(best / 1.5, best * 1.5, 301)
    inside = [s for s in fine if max(scaling.ratios(s).values()) <= 1.0]
    assert min(scaling.objective(s) for s in inside) >= scaling.objective(best) - 1e-9
    assert (excess == 0).any() and (excess > 0).any()  # the grid crosses the feasibility edge


@pytest.mark.parametrize("seed", range(5))
def test_the_feasible_time_scale_brings_the_tightest_limit_to_its_bound(seed: int) -> None:
    """`feasible_time_scale` of velocity, acceleration and jerk ratios: at it (v / s, a / s², j / s³) every ratio is at
    most 1 and the largest is 1, to rounding."""
    ratios = np.exp(np.random.default_rng(seed).normal(scale=2.0, size=3))
    scale = time_scaling.feasible_time_scale(*ratios)
    scaled = ratios / scale ** np.arange(1, 4)
    assert scaled.max() == pytest.approx(1.0, rel=1e-12) and (scaled <= 1.0 + 1e-12).all()
