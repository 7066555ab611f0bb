"""The time-scaled start: its kernel figures against the spline it stands for, and the spline built only when used."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import evaluate, warm_start
from trajplan.core.evaluate import scaled
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

PROFILE = load_profile("kinova_gen3_6dof")


def _problems(count: int, n_waypoints: int, seed: int) -> list[PlanProblem]:
    rng = np.random.default_rng(seed)
    return [
        PlanProblem.create(PROFILE, tool_path(PROFILE, rng, n_waypoints)[0], float(rng.uniform(0.0, 0.95)))
        for _ in range(count)
    ]


@pytest.mark.parametrize("n_waypoints", [2, 6, 24])
def test_kernel_figures_match_the_spline(n_waypoints: int) -> None:
    """At rest the start's scale, ratios and objective come from the kernel; the spline built from its intervals
    (scipy's interpolation and Bézier hull) must agree, and so must the scale the spline itself would choose (to
    1e-6: the jerk energy that sets the best scale comes from two different solves of the same interpolation)."""
    for problem in _problems(8, n_waypoints, seed=n_waypoints):
        for shape in warm_start.candidate_shapes(problem):
            (start,) = warm_start.time_scaled_starts(problem, [shape])
            evaluation = start.evaluation
            for kind, ratio in start.ratios.items():
                assert ratio == pytest.approx(evaluation.hull_ratio[kind], rel=1e-9, abs=1e-12), kind
            assert start.objective == pytest.approx(evaluation.objective, rel=1e-6)
            np.testing.assert_allclose(start.intervals, scaled(problem, shape).intervals, rtol=1e-6)


def test_converged_plan_builds_no_start_spline(monkeypatch: pytest.MonkeyPatch) -> None:
    """A plan whose SQP converges interpolates one spline, its result's; refine false builds the start's."""
    built: list[int] = []
    original = evaluate.interpolate

    def counting(knot_times: np.ndarray, *args, **kwargs):  # type: ignore[no-untyped-def]
        built.append(len(knot_times))
        return original(knot_times, *args, **kwargs)

    monkeypatch.setattr(evaluate, "interpolate", counting)
    solver = SqpSolver()
    converged = 0
    for problem in _problems(6, 12, seed=3):
        built.clear()
        try:
            result = plan(problem, solver, split_pressed=False)  # a pressed split builds its own spline too
        except InfeasibleProblem:  # the path leaves a position range: its start was compared, so built
            assert len(built) >= 2
            continue
        if result.status == "optimal":
            converged += 1
            assert built == [12]
        built.clear()
        try:  # refine false answers the start: it must be built
            fast = plan(problem, solver, refine=False)
        except InfeasibleProblem:
            fast = None
        if fast is not None and len(fast.knots) == 12 + 10:  # the start itself: one spline
            assert built == [12]
        else:  # the start left a range: then its splits on more knots (`planner._split_start`)
            assert built[0] == 12 and len(built) > 1 and min(built[1:]) > 12
    assert converged >= 4
