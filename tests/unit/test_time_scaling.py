"""The moving-ends time scaling (`core/time_scaling.py`): the limit ratios and the objective it derives for a scale s
from one interpolation equal those of the trajectory interpolated again on the knots × s."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core.evaluate import evaluate_knots
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.spline import times_from_intervals
from trajplan.core.time_scaling import MovingEndsScaling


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
