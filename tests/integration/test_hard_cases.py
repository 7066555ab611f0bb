"""The regression file of hard cases (`tests/data/hard_cases.yaml`, like toppra's robustness problem suite): each
case plans through the CLI's request parser and the core planner and passes the independent evaluator with an
objective no worse than recorded, or is refused naming the recorded field; a known failure is a strict xfail."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from trajplan.api.schemas import parse_request
from trajplan.core.planner import plan
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InvalidRequest

from tests.evaluator import check_response

CASES: list[dict[str, Any]] = yaml.safe_load(
    (Path(__file__).resolve().parents[1] / "data" / "hard_cases.yaml").read_text()
)["cases"]


def _marks(case: dict[str, Any]) -> list[pytest.MarkDecorator]:
    if "known_failure" in case:
        return [pytest.mark.xfail(reason=case["known_failure"], strict=True)]
    return []


@pytest.mark.parametrize("case", [pytest.param(c, id=c["name"], marks=_marks(c)) for c in CASES])
def test_hard_case(case: dict[str, Any]) -> None:
    data = case["request"]
    request = parse_request(data)
    if "refused" in case:
        with pytest.raises(InvalidRequest) as caught:
            request.to_problem()
        assert caught.value.field == case["refused"]
        return
    problem = request.to_problem()
    response = plan(problem, SqpSolver(), knots_per_interval=request.knots_per_interval).to_dict()
    check_response(
        response, problem.waypoints, load_profile(problem.robot), request.jerk_weight, data.get("limits"),
        data.get("start_state"), data.get("end_state"),
    )
    assert response["objective"] <= case["objective_at_most"], case["why"]


def test_the_file_covers_each_kind_of_case() -> None:
    assert all(set(case) >= {"name", "why", "request"} for case in CASES)
    assert len({case["name"] for case in CASES}) == len(CASES)
    assert any("refused" in c for c in CASES), "no case the service refuses"
    assert any("known_failure" in c for c in CASES), "no known failure"
    assert any("refused" not in c and "known_failure" not in c for c in CASES), "no case that plans"
    assert any(np.size(c["request"]["waypoints"]) >= 24 * 6 for c in CASES)
