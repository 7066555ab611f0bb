"""The dense (condensed) QP is well conditioned: DAQP solves it at the first try (no negative exit flag).

The elastic variable's curvature is scaled to the clipped Hessian (`sqp._ELASTIC_CURVATURE`); with an absolute 1e-8
beside diagonal entries of up to 1e8, a third of DAQP's calls on 24-waypoint tool paths cycled (exit flag −2) and
were solved again with proximal iterations."""

from __future__ import annotations

import types
from collections import Counter

import daqp
import numpy as np
import pytest
from trajplan.core import sqp
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SqpSolver
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


def test_every_dense_qp_of_seeded_tool_paths_solves_at_the_first_try(
    gen3: RobotProfile, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: Counter[tuple[int, bool]] = Counter()

    def counted(*arguments: object, **options: object) -> tuple:
        result = daqp.solve(*arguments, **options)
        calls[(int(result[2]), bool(options))] += 1
        return result

    monkeypatch.setattr(sqp, "daqp", types.SimpleNamespace(solve=counted))
    rng = np.random.default_rng(24)
    for _ in range(4):
        waypoints = tool_path(gen3, rng, 24)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
        result = plan(PlanProblem.create(gen3, waypoints, jerk_weight), SqpSolver(), include_samples=False)
        check_response(result.to_dict(), waypoints, gen3, jerk_weight)
    assert sum(calls.values()) >= 16
    assert all(flag > 0 and not proximal for flag, proximal in calls), calls
