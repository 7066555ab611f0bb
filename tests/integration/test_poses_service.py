"""Planning through tool poses over real REST and gRPC connections to a server on port 0, and through the CLI: the
joint waypoints that inverse kinematics found come back, put the tool on every pose, and the trajectory passes
through exactly them."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import grpc
import httpx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from service_harness import RunningServer, metric_value, settings
from trajplan.api.grpc import ERROR_FIELD_KEY, request_from_dict, response_to_dict
from trajplan.api.proto import planner_pb2_grpc
from trajplan.core.poses import ORIENTATION_TOLERANCE_RAD, POSITION_TOLERANCE_M
from trajplan.core.robot import RobotProfile

from tests.evaluator import check_response

CENTRE = [0.3, 1.0, -1.5, 0.2, 1.0, 0.1]  # the Gen3 with its tool 0.7 m out, away from singularities


def circle_request(gen3: RobotProfile, count: int = 48) -> dict[str, Any]:
    """`count` tool poses on a 10 cm circle at a fixed orientation, seeded at the configuration of the first."""
    start = gen3.forward_kinematics(np.array(CENTRE))
    quaternion = Rotation.from_matrix(start.rotation).as_quat().tolist()
    poses = [
        {"position": (start.translation + 0.1 * np.array([np.cos(a) - 1, np.sin(a), 0.0])).tolist(),
         "orientation": quaternion}
        for a in np.linspace(0.0, 2 * np.pi, count)
    ]
    return {"poses": poses, "seed": CENTRE, "jerk_weight": 0.5}


def assert_on_poses(gen3: RobotProfile, waypoints: np.ndarray, poses: list[dict[str, Any]]) -> None:
    """Forward kinematics of every waypoint (K,) puts the tool on its pose within the contract's tolerances."""
    assert waypoints.shape == (len(poses), gen3.dof)
    for angles, pose in zip(waypoints, poses, strict=True):
        placement = gen3.forward_kinematics(angles)
        assert np.linalg.norm(placement.translation - pose["position"]) <= POSITION_TOLERANCE_M
        turn = Rotation.from_matrix(placement.rotation).inv() * Rotation.from_quat(pose["orientation"])
        assert turn.magnitude() <= ORIENTATION_TOLERANCE_RAD


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings()).start()
    yield running
    running.stop()


def test_a_plan_through_poses_over_both_protocols(
    gen3: RobotProfile, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub
) -> None:
    request = circle_request(gen3)
    response = rest.post("/plan", json=request)
    assert response.status_code == 200, response.text
    by_rest = response.json()
    waypoints = np.asarray(by_rest["waypoints"])
    assert_on_poses(gen3, waypoints, request["poses"])
    check_response(by_rest, waypoints, gen3, request["jerk_weight"])  # passes exactly these, keeps every limit
    assert np.max(np.abs(np.diff(waypoints, axis=0))) < 0.1  # one branch all the way round
    assert by_rest["timings_ms"]["ik"] > 0

    by_grpc = response_to_dict(stub.Plan(request_from_dict(request), timeout=30))
    np.testing.assert_allclose(by_grpc["waypoints"], by_rest["waypoints"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(by_grpc["coefficients"], by_rest["coefficients"], rtol=1e-12, atol=1e-12)
    metrics = rest.get("/metrics").text
    assert metric_value(metrics, "trajplan_stage_duration_seconds_count", {"stage": "ik"}) >= 2


def test_the_documented_example_plans(rest: httpx.Client) -> None:
    openapi = rest.get("/openapi.json").json()
    examples = openapi["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]["examples"]
    response = rest.post("/plan", json=examples["three tool poses"]["value"])
    assert response.status_code == 200 and len(response.json()["waypoints"]) == 3, response.text


def test_joint_waypoints_get_no_waypoints_back(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    request = {"waypoints": [[0.0] * 6, [0.3] * 6]}
    assert "waypoints" not in rest.post("/plan", json=request).json()
    assert "waypoints" not in response_to_dict(stub.Plan(request_from_dict(request), timeout=30))


def test_the_seed_sets_the_turn_of_the_continuous_joints(gen3: RobotProfile, rest: httpx.Client) -> None:
    request = circle_request(gen3, count=4)
    request["seed"] = [CENTRE[0] + 4 * np.pi, *CENTRE[1:]]  # the same pose, joint 1 two turns on
    response = rest.post("/plan", json=request)
    assert response.status_code == 200, response.text
    waypoints = np.asarray(response.json()["waypoints"])
    assert np.allclose(waypoints[0], request["seed"], atol=1e-3)
    assert np.all(np.abs(waypoints[:, 0] - request["seed"][0]) < 0.5)


def test_an_unreachable_pose_is_named_over_both_protocols(
    gen3: RobotProfile, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub
) -> None:
    request = circle_request(gen3, count=6)
    request["poses"][4]["position"] = [0.0, 0.0, -0.9]  # below the base
    response = rest.post("/plan", json=request)
    assert response.status_code == 422 and response.json()["error"]["field"] == "poses[4]", response.text
    with pytest.raises(grpc.RpcError) as caught:
        stub.Plan(request_from_dict(request), timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == "poses[4]"


def test_the_deadline_covers_the_inverse_kinematics(gen3: RobotProfile, rest: httpx.Client) -> None:
    response = rest.post("/plan", json=circle_request(gen3) | {"timeout_ms": 0.001})
    assert response.status_code == 504, response.text
    assert "timeout_ms of 0.001 ms" in response.json()["error"]["message"]


def test_a_front_through_poses_keeps_its_deadline_and_plans_in_time(gen3: RobotProfile, rest: httpx.Client) -> None:
    """A front solves its poses once, inside its deadline, like one plan."""
    front = {k: v for k, v in circle_request(gen3, count=200).items() if k != "jerk_weight"} | {
        "jerk_weights": [0.2, 0.6], "timeout_ms": 1.0,
    }
    late = rest.post("/front", json=front)
    assert late.status_code == 504, late.text
    assert "timeout_ms of 1 ms" in late.json()["error"]["message"]
    in_time = rest.post("/front", json=front | {"timeout_ms": 30_000.0}).json()
    assert len(in_time["plans"]) == 2 and all(len(plan["waypoints"]) == 200 for plan in in_time["plans"])
    assert in_time["plans"][0]["waypoints"] == in_time["plans"][1]["waypoints"]  # solved once for every weight
    assert rest.post("/plan", json=circle_request(gen3, count=4)).status_code == 200


def run_cli(payload: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "trajplan.cli", "plan", "-"], input=json.dumps(payload), capture_output=True,
        text=True, timeout=240, check=False,
    )


def test_the_cli_plans_through_poses(gen3: RobotProfile) -> None:
    request = circle_request(gen3, count=12)
    completed = run_cli(request)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    waypoints = np.asarray(response["waypoints"])
    assert_on_poses(gen3, waypoints, request["poses"])
    check_response(response, waypoints, gen3, request["jerk_weight"])

    request["poses"][7]["orientation"] = [0.0, 0.0, 0.0, 0.0]
    completed = run_cli(request)
    assert completed.returncode != 0 and completed.stdout == ""
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "poses[7].orientation" in lines[0] and "Traceback" not in completed.stderr
