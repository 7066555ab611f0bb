"""A sparse QP that PIQP stops at its iteration cap (`sqp._PIQP_MAX_ITERATIONS`): its primal-feasible point is the
step, judged by the line search, and a point that is not usable falls back to the dense QP; either way the plan is
one that passed the final check, no worse than its start and close to the plan without the cap."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import sqp
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_time_law
from trajplan.learn.dataset import tool_path

SPARSE = SolverSettings(condense_below=0, condense_free_below=0)  # every QP in PIQP


@pytest.mark.parametrize("seed", range(3))
def test_a_capped_sparse_qp_still_gives_a_checked_plan(
    gen3: RobotProfile, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = np.random.default_rng(seed)
    problem = PlanProblem.create(gen3, tool_path(gen3, rng, 24)[0], float(rng.uniform(0, 0.95)))
    uncapped = plan(problem, SqpSolver(SPARSE), split_pressed=False)
    # below the 13–21 iterations these QPs take: every one stops at the cap, most primal-feasible (the step), some
    # not (the dense QP instead)
    monkeypatch.setattr(sqp, "_PIQP_MAX_ITERATIONS", 10)
    capped = plan(problem, SqpSolver(SPARSE), split_pressed=False)  # raises if the final check fails
    assert capped.objective <= heuristic_time_law(problem).objective
    assert capped.objective <= uncapped.objective * (1 + 1e-3)
