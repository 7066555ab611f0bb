"""Controller-ready samples over REST, gRPC and the CLI, from a real server on port 0: `sample_format`
"joint_trajectory" gives the ROS JointTrajectory shape with the robot's joint names, on the exact rate grid with
the last point at T, the same over every protocol; each response is valid against the documented schema."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from scipy.interpolate import BSpline
from service_harness import RunningServer, settings
from trajplan.api.grpc import request_from_dict, response_to_dict
from trajplan.api.proto import planner_pb2_grpc
from trajplan.api.schemas import JointTrajectory, PlanResponseModel, SampleArrays
from trajplan.core.feasibility import sample_times
from trajplan.core.robot import load_profile

RATE_HZ = 1000.0
REQUEST: dict[str, Any] = {
    "waypoints": [[0.0] * 6, [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]],
    "sample_rate_hz": RATE_HZ,
    "warm_start": "heuristic",
}
JOINT_TRAJECTORY = REQUEST | {"sample_format": "joint_trajectory"}


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings()).start()
    yield running
    running.stop()


def by_cli(request: dict[str, Any]) -> dict[str, Any]:
    completed = subprocess.run(
        [sys.executable, "-m", "trajplan.cli", "plan", "-"], input=json.dumps(request), capture_output=True,
        text=True, timeout=240, check=False,
    )
    assert completed.returncode == 0, completed.stderr
    result: dict[str, Any] = json.loads(completed.stdout)
    return result


def check_joint_trajectory(response: dict[str, Any]) -> None:
    """The shape, the names, the grid and the values of a joint_trajectory response, against its own spline."""
    parsed = PlanResponseModel.model_validate(response)
    assert isinstance(parsed.samples, JointTrajectory)
    samples = response["samples"]
    assert samples["joint_names"] == list(load_profile("kinova_gen3_6dof").joint_names)
    times = np.array([point["time_from_start"] for point in samples["points"]])
    assert np.array_equal(times, sample_times(response["duration"], RATE_HZ))  # exact: JSON floats round-trip
    assert times[-1] == response["duration"] == response["knots"][-1]
    # the plan lasts a whole number of sample periods: the last step is a full period, like every other
    np.testing.assert_allclose(np.diff(times), 1 / RATE_HZ, rtol=0, atol=1e-9)
    spline = BSpline(np.asarray(response["knots"]), np.asarray(response["coefficients"]), 5)
    for key, order in (("positions", 0), ("velocities", 1), ("accelerations", 2)):
        values = np.array([point[key] for point in samples["points"]])
        np.testing.assert_allclose(values, spline(times, order), rtol=0, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(samples["points"][-1]["positions"], REQUEST["waypoints"][-1], atol=1e-6)


def test_joint_trajectory_over_rest_grpc_and_cli_agree(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub
) -> None:
    over_rest = rest.post("/plan", json=JOINT_TRAJECTORY)
    assert over_rest.status_code == 200, over_rest.text
    responses = {
        "rest": over_rest.json(),
        "grpc": response_to_dict(stub.Plan(request_from_dict(JOINT_TRAJECTORY), timeout=60)),
        "cli": by_cli(JOINT_TRAJECTORY),
    }
    for response in responses.values():
        check_joint_trajectory(response)
    points = {name: response["samples"]["points"] for name, response in responses.items()}
    assert len(points["rest"]) == len(points["grpc"]) == len(points["cli"])
    for key in ("time_from_start", "positions", "velocities", "accelerations"):
        for other in ("grpc", "cli"):
            np.testing.assert_allclose([p[key] for p in points[other]], [p[key] for p in points["rest"]],
                                       rtol=1e-9, atol=1e-9, err_msg=f"{other} {key}")


def test_arrays_stay_the_default_on_the_same_grid(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    for response in (rest.post("/plan", json=REQUEST).json(),
                     response_to_dict(stub.Plan(request_from_dict(REQUEST | {"sample_format": "arrays"}), timeout=60))):
        assert isinstance(PlanResponseModel.model_validate(response).samples, SampleArrays)
        assert np.array_equal(response["samples"]["t"], sample_times(response["duration"], RATE_HZ))
        assert response["samples"]["t"][-1] == response["duration"]
        assert set(response["samples"]) == {"t", "position", "velocity", "acceleration", "jerk"}


def test_the_api_documents_grpc_example_runs(server: RunningServer) -> None:
    text = (Path(__file__).resolve().parents[2] / "docs" / "api.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "PlannerStub" in b]
    code = block.replace('"localhost:50051"', repr(server.grpc_target))
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == "True"
