"""Every robot profile over a real server on port 0 with the shipped model: GET /robots, gRPC ListRobots and
`trajplan robots` agree with each other and with the profiles; every robot plans over both protocols; a robot
without a trained model plans from the heuristic and says so; waypoints of another robot's DOF are refused."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import httpx
import numpy as np
import pytest
from service_harness import RunningServer, settings
from trajplan.api.grpc import ERROR_FIELD_KEY, request_from_dict, response_to_dict, robots_to_dict
from trajplan.api.proto import planner_pb2, planner_pb2_grpc
from trajplan.core.paths import random_walk
from trajplan.core.robot import DEFAULT_ROBOT, available_robots, load_profile
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response

SHIPPED_MODEL = (Path(__file__).resolve().parents[2] / "model_store" / DEFAULT_ROBOT / "DEFAULT").read_text().strip()


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings(warm_start_model=True)).start()  # the shipped store's model, as `serve`
    yield running
    running.stop()


def _request(robot: str, n_waypoints: int = 4, **fields: Any) -> dict[str, Any]:
    waypoints = random_walk(load_profile(robot), n_waypoints, np.random.default_rng(len(robot)))
    return {"robot": robot, "waypoints": waypoints.tolist(), "jerk_weight": 0.4} | fields


def test_rest_grpc_and_the_profiles_agree(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    over_rest = rest.get("/robots")
    assert over_rest.status_code == 200, over_rest.text
    listing = over_rest.json()
    assert listing == robots_to_dict(stub.ListRobots(planner_pb2.ListRobotsRequest(), timeout=30))
    assert [entry["name"] for entry in listing["robots"]] == available_robots()
    assert {"franka_fr3", "kinova_gen3_6dof", "kinova_gen3_7dof", "ur5e"} <= set(available_robots())
    for entry in listing["robots"]:
        profile = load_profile(entry["name"])
        assert entry["dof"] == profile.dof and entry["joint_names"] == list(profile.joint_names)
        limits = entry["limits"]
        for name in ("velocity", "acceleration", "jerk"):
            assert limits[name] == getattr(profile.limits, name).tolist()
        for name in ("position_lower", "position_upper"):
            bounds = getattr(profile.limits, name)
            assert limits[name] == [float(b) if np.isfinite(b) else None for b in bounds]
            assert [b is not None for b in limits[name]] == profile.limits.bounded.tolist()
        assert entry["model_version"] == (SHIPPED_MODEL if entry["name"] == DEFAULT_ROBOT else None)
    continuous = {entry["name"]: entry["limits"]["position_lower"].count(None) for entry in listing["robots"]}
    assert continuous["kinova_gen3_7dof"] == 4 and continuous["ur5e"] == 0  # null bounds where joints turn freely


def test_openapi_declares_the_listing(rest: httpx.Client) -> None:
    spec = rest.get("/openapi.json").json()
    schema = spec["paths"]["/robots"]["get"]["responses"]["200"]["content"]["application/json"]["schema"]
    assert schema == {"$ref": "#/components/schemas/RobotListModel"}
    assert set(spec["components"]["schemas"]["RobotInfoModel"]["required"]) == {
        "name", "dof", "joint_names", "limits", "model_version"
    }


def test_the_cli_prints_what_get_robots_serves(rest: httpx.Client) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("TRAJPLAN_")}
    completed = subprocess.run([sys.executable, "-m", "trajplan.cli", "robots"], capture_output=True, text=True,
                               timeout=120, check=False, env=env)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout) == rest.get("/robots").json()


@pytest.mark.parametrize("robot", available_robots())
def test_every_robot_plans_over_both_protocols(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, robot: str
) -> None:
    request = _request(robot)
    by_rest = rest.post("/plan", json=request)
    assert by_rest.status_code == 200, by_rest.text
    by_grpc = response_to_dict(stub.Plan(request_from_dict(request), timeout=60))
    for body in (by_rest.json(), by_grpc):
        check_response(body, np.asarray(request["waypoints"]), load_profile(robot), 0.4)
        assert body["warm_start"] == "heuristic" and body["warm_start_note"] is None  # "auto" is the heuristic


@pytest.mark.parametrize("robot", [r for r in available_robots() if r != DEFAULT_ROBOT])
def test_a_robot_without_a_model_plans_from_the_heuristic_and_says_so(rest: httpx.Client, robot: str) -> None:
    request = _request(robot, warm_start="model")
    response = rest.post("/plan", json=request)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["warm_start"] == "heuristic" and body["model_version"] is None
    assert body["warm_start_note"] == (
        f"no model is trained for robot {robot} (the model {SHIPPED_MODEL} is for {DEFAULT_ROBOT}): planned from "
        "the heuristic start"
    )
    check_response(body, np.asarray(request["waypoints"]), load_profile(robot), 0.4)


def test_the_model_still_serves_its_own_robot(rest: httpx.Client) -> None:
    """On a tool path as the model was trained on (`learn.dataset.tool_path`); a random walk that starts next to a
    position limit may get a prediction the planner cannot use (then it says so in `warm_start_note`)."""
    waypoints, _ = tool_path(load_profile(DEFAULT_ROBOT), np.random.default_rng(16), 6)
    request = {"robot": DEFAULT_ROBOT, "waypoints": waypoints.tolist(), "jerk_weight": 0.4, "warm_start": "model"}
    body = rest.post("/plan", json=request).json()
    assert body["warm_start_note"] is None and body["model_version"] == SHIPPED_MODEL


@pytest.mark.parametrize(("robot", "other"), [("franka_fr3", "ur5e"), ("ur5e", "kinova_gen3_7dof")])
def test_waypoints_of_another_dof_are_refused(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, robot: str, other: str
) -> None:
    request = copy.deepcopy(_request(other)) | {"robot": robot}
    dof, given = load_profile(robot).dof, load_profile(other).dof
    response = rest.post("/plan", json=request)
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["field"] == "waypoints[0]" and error["message"] == (
        f"has {given} joint values, the robot has {dof} joints"
    )
    with pytest.raises(grpc.RpcError) as caught:
        stub.Plan(request_from_dict(request), timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == "waypoints[0]"


def test_a_server_with_another_default_robot_plans_an_unnamed_robot_for_it() -> None:
    """`default_robot` (TRAJPLAN_DEFAULT_ROBOT) is the robot of a request without `robot`, over REST, gRPC, a
    front and `trajplan plan` alike: 7-DOF waypoints plan for the Franka, whose joints name the samples."""
    franka = load_profile("franka_fr3")
    request = {k: v for k, v in _request(franka.name).items() if k != "robot"}
    request |= {"sample_rate_hz": 50.0, "sample_format": "joint_trajectory"}
    front_request = {k: v for k, v in request.items() if k != "jerk_weight"} | {"jerk_weights": [0.2, 0.6]}
    running = RunningServer(settings(default_robot=franka.name)).start()
    try:
        with httpx.Client(base_url=running.rest_url, timeout=60) as rest, grpc.insecure_channel(
            running.grpc_target
        ) as channel:
            by_rest = rest.post("/plan", json=request)
            by_grpc = planner_pb2_grpc.PlannerStub(channel).Plan(request_from_dict(request), timeout=60)
            front = rest.post("/front", json=front_request)
    finally:
        running.stop()
    assert by_rest.status_code == 200, by_rest.text
    assert front.status_code == 200, front.text
    env = os.environ | {"TRAJPLAN_DEFAULT_ROBOT": franka.name}
    by_cli = subprocess.run([sys.executable, "-m", "trajplan.cli", "plan", "-"], input=json.dumps(request),
                            capture_output=True, text=True, timeout=120, check=False, env=env)
    assert by_cli.returncode == 0, by_cli.stderr
    plans = [(by_rest.json(), 0.4), (response_to_dict(by_grpc), 0.4), (json.loads(by_cli.stdout), 0.4)]
    plans += list(zip(front.json()["plans"], front_request["jerk_weights"], strict=True))
    for body, weight in plans:
        check_response(body, np.asarray(request["waypoints"]), franka, weight)
        assert body["samples"]["joint_names"] == list(franka.joint_names)
