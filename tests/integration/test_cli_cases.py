"""`trajplan plan` on the cases that must plan, and on bad input, through the real command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from trajplan.core.robot import RobotProfile

from tests.evaluator import check_response


def run_cli(payload: object, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "trajplan.cli", "plan", "-", *extra],
        input=json.dumps(payload),
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


def case_waypoints(gen3: RobotProfile) -> dict[str, dict]:
    upper = gen3.limits.position_upper
    near = np.zeros((4, 6))
    near[1, 1] = 0.98 * upper[1]  # within 2 % of joint 2's limit
    near[2, 2] = -0.985 * upper[2]
    near[3, 4] = 0.99 * upper[4]
    near[3, 1] = 0.9 * upper[1]
    one_joint = np.zeros((3, 6))
    one_joint[:, 3] = [0.0, 1.0, -0.5]
    rng = np.random.default_rng(3)
    long_path = np.cumsum(rng.normal(0, 0.25, (62, 6)), axis=0)
    long_path[:, [1, 2, 4]] = np.clip(long_path[:, [1, 2, 4]], -1.5, 1.5)
    base = [[0.0] * 6, [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]]
    return {
        "two waypoints": {"waypoints": [[0.0] * 6, [1.0, 0.5, -0.5, 2.0, 0.3, -1.0]]},
        "repeated waypoint": {"waypoints": [base[0], base[1], base[1], base[2]]},
        "one joint moving": {"waypoints": one_joint.tolist()},
        "near position limits": {"waypoints": near.tolist(), "jerk_weight": 0.2},
        "continuous joint over a revolution": {
            "waypoints": [[0.0] * 6, [4.0, 0.2, 0.1, -3.5, 0.0, 7.0], [9.0, 0.0, 0.0, -8.0, 0.0, 14.0]]
        },
        "62 waypoints": {"waypoints": long_path.tolist(), "jerk_weight": 0.3},
        "time only": {"waypoints": base, "jerk_weight": 0.0},
        "lambda 0.05": {"waypoints": base, "jerk_weight": 0.05},
        "lambda 0.5": {"waypoints": base, "jerk_weight": 0.5},
        "lambda 0.9": {"waypoints": base, "jerk_weight": 0.9},
        "slower velocity": {"waypoints": base, "jerk_weight": 0.05, "limits": {"velocity": [0.3] * 6}},
        "low jerk": {"waypoints": base, "jerk_weight": 0.0, "limits": {"jerk": [0.5] * 6}},
    }


def test_cases_that_must_plan(gen3: RobotProfile) -> None:
    cases = case_waypoints(gen3)
    completed = run_cli(list(cases.values()))
    assert completed.returncode == 0, completed.stderr
    responses = json.loads(completed.stdout)
    assert len(responses) == len(cases)
    ratios = {}
    for (name, body), response in zip(cases.items(), responses, strict=True):
        assert "error" not in response, (name, response)
        ratios[name] = check_response(
            response, np.array(body["waypoints"]), gen3, body.get("jerk_weight", 0.5), body.get("limits")
        )
    # time-optimal: some limit is active (the trajectory cannot be uniformly sped up)
    assert max(ratios["time only"].values()) > 0.97
    # overrides bind: time-optimal under a low jerk limit saturates jerk; a slow velocity limit saturates velocity
    assert ratios["low jerk"]["jerk"] > 0.97
    assert ratios["slower velocity"]["velocity"] > 0.97
    slow = responses[list(cases).index("slower velocity")]
    fast = responses[list(cases).index("lambda 0.05")]
    assert slow["duration"] > fast["duration"]


def test_time_weight_trades_duration_for_jerk(gen3: RobotProfile) -> None:
    base = case_waypoints(gen3)["lambda 0.5"]["waypoints"]
    completed = run_cli([{"waypoints": base, "jerk_weight": w} for w in (0.0, 0.5, 0.9)])
    durations = [r["duration"] for r in json.loads(completed.stdout)]
    jerks = [r["jerk"] for r in json.loads(completed.stdout)]
    assert durations[0] < durations[1] < durations[2]
    assert jerks[0] > jerks[1] > jerks[2]


def test_samples_at_the_requested_rate(gen3: RobotProfile) -> None:
    completed = run_cli({"waypoints": [[0.0] * 6, [0.5] * 6], "sample_rate_hz": 1000})
    response = json.loads(completed.stdout)
    samples = response["samples"]
    t = np.asarray(samples["t"])
    assert t[0] == 0.0 and np.isclose(t[-1], response["duration"])
    assert np.allclose(np.diff(t)[:-1], 1e-3)
    for key in ("position", "velocity", "acceleration", "jerk"):
        assert np.asarray(samples[key]).shape == (len(t), 6)
    assert np.allclose(samples["position"][0], 0.0) and np.allclose(samples["position"][-1], 0.5)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"waypoints": [[0.0] * 6, [0.0] * 5]}, "waypoints[1]"),
        ({"waypoints": [[0.0] * 6, [0.0, 3.0, 0, 0, 0, 0]]}, "waypoints[1][1]"),
        ({"waypoints": [[0.0] * 6, [0.1] * 6], "jerk_weight": 1}, "jerk_weight"),
        ({"waypoints": [[0.0] * 6, [0.1] * 6], "robot": "nope"}, "robot"),
    ],
)
def test_single_invalid_request_is_one_line_error(body: dict, field: str) -> None:
    completed = run_cli(body)
    assert completed.returncode != 0
    assert completed.stdout == ""
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in completed.stderr


def test_array_keeps_order_and_marks_invalid_elements() -> None:
    good = {"waypoints": [[0.0] * 6, [0.3] * 6]}
    bad = {"waypoints": [[0.0] * 6, [0.3] * 6], "jerk_weight": -1}
    completed = run_cli([good, bad, good])
    assert completed.returncode == 0
    out = json.loads(completed.stdout)
    assert "error" not in out[0] and "error" not in out[2]
    assert out[1]["error"]["field"] == "jerk_weight"


def test_not_json_is_a_clean_error() -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "trajplan.cli", "plan", "-"], input="{oops", capture_output=True, text=True,
        check=False,
    )
    assert completed.returncode != 0 and "not JSON" in completed.stderr and "Traceback" not in completed.stderr
