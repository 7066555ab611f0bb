"""The service over real REST and gRPC connections to a server on port 0: agreement of the two protocols, the
error code of every bad input on both, body limits, docs, health, reflection and metrics."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterator
from typing import Any

import grpc
import httpx
import numpy as np
import pytest
from fastapi.routing import APIRoute, iter_route_contexts
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc
from pydantic import BaseModel
from service_harness import REQUEST, RunningServer, metric_value, settings
from trajplan.api.grpc import ERROR_FIELD_KEY, request_from_dict, response_to_dict
from trajplan.api.proto import planner_pb2_grpc
from trajplan.api.schemas import EXAMPLE_POSES_REQUEST, FrontResponseModel, PlanResponseModel
from trajplan.core.robot import load_profile

from tests.evaluator import check_response

MAX_BODY = 64 * 1024


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings(max_body_bytes=MAX_BODY)).start()
    yield running
    running.stop()


def post_json(rest: httpx.Client, data: Any) -> httpx.Response:
    """POST with Python's JSON (NaN and Infinity tokens allowed, as a sloppy client would send them)."""
    return rest.post("/plan", content=json.dumps(data), headers={"content-type": "application/json"})


def with_waypoint(value: float, i: int = 1, k: int = 2) -> dict[str, Any]:
    request = copy.deepcopy(REQUEST)
    request["waypoints"][i][k] = value
    return request


def changed(**fields: Any) -> dict[str, Any]:
    return copy.deepcopy(REQUEST) | fields


SIX = [1.0] * 6
# (case, request, field the error must name); every one must be INVALID_ARGUMENT / 422 on both protocols.
BAD_INPUTS: list[tuple[str, dict[str, Any], str]] = [
    ("nan waypoint", with_waypoint(math.nan), "waypoints[1][2]"),
    ("inf waypoint", with_waypoint(math.inf), "waypoints[1][2]"),
    ("-inf waypoint", with_waypoint(-math.inf, 2, 0), "waypoints[2][0]"),
    ("wrong joint count", changed(waypoints=[[0.0] * 6, [0.1] * 5]), "waypoints[1]"),
    ("ragged rows", changed(waypoints=[[0.0] * 6, [0.1] * 6, [0.2] * 7]), "waypoints[2]"),
    ("one waypoint", changed(waypoints=[[0.0] * 6]), "waypoints"),
    ("no waypoints", changed(waypoints=[]), "waypoints"),
    ("outside revolute limits", with_waypoint(3.0, 1, 1), "waypoints[1][1]"),
    ("zero velocity limit", changed(limits={"velocity": [1.0, 1.0, 0.0, 1.0, 1.0, 1.0]}), "limits.velocity[2]"),
    ("negative jerk limit", changed(limits={"jerk": [-1.0, *SIX[1:]]}), "limits.jerk[0]"),
    ("nan acceleration limit", changed(limits={"acceleration": [*SIX[:5], math.nan]}), "limits.acceleration[5]"),
    ("limit of wrong length", changed(limits={"velocity": SIX[:5]}), "limits.velocity"),
    ("jerk_weight exactly 1", changed(jerk_weight=1.0), "jerk_weight"),
    ("jerk_weight above 1", changed(jerk_weight=1.5), "jerk_weight"),
    ("jerk_weight negative", changed(jerk_weight=-0.1), "jerk_weight"),
    ("jerk_weight nan", changed(jerk_weight=math.nan), "jerk_weight"),
    ("unknown robot", changed(robot="ur5_of_my_dreams"), "robot"),
    ("unknown warm start", changed(warm_start="oracle"), "warm_start"),
    ("non-positive sample rate", changed(sample_rate_hz=0.0), "sample_rate_hz"),
    ("start velocity over its limit", changed(start_state={"velocity": [0, 0, 3.0, 0, 0, 0]}),
     "start_state.velocity[2]"),
    ("nan end acceleration", changed(end_state={"acceleration": [0, 0, 0, math.nan, 0, 0]}),
     "end_state.acceleration[3]"),
    ("start state of wrong length", changed(start_state={"velocity": SIX[:4]}), "start_state.velocity"),
    ("too fast to stop before a limit", changed(end_state={"velocity": [0, 0, 0, 0, 1.2, 0]},
                                                waypoints=[[0.0] * 6, [0.1, 0, 0, 0, -2.0, 0]]),
     "end_state.velocity[4]"),
]
# Non-numbers cannot be written into a gRPC double: the schema refuses them, so they are REST-only cases.
REST_ONLY: list[tuple[str, Any, str]] = [
    ("string joint value", with_waypoint("0.5"), "waypoints[1][2]"),  # type: ignore[arg-type]
    ("null joint value", with_waypoint(None), "waypoints[1][2]"),  # type: ignore[arg-type]
    ("bool joint value", with_waypoint(True), "waypoints[1][2]"),  # type: ignore[arg-type]
    ("string jerk_weight", changed(jerk_weight="0.5"), "jerk_weight"),
    ("waypoints not a list", changed(waypoints="[[0,0,0,0,0,0]]"), "waypoints"),
    ("unknown field", changed(speed="fast"), "speed"),
    ("request not an object", [REQUEST], "body"),
]


def test_rest_and_grpc_plans_agree(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    request = changed(sample_rate_hz=50.0, limits={"velocity": [1.0] * 6})
    over_rest = rest.post("/plan", json=request)
    assert over_rest.status_code == 200, over_rest.text
    by_rest = over_rest.json()
    by_grpc = response_to_dict(stub.Plan(request_from_dict(request), timeout=30))
    assert set(by_rest) == set(by_grpc)
    for key in ("status", "degree", "iterations", "warm_start", "model_version", "solver_status"):
        assert by_rest[key] == by_grpc[key], key
    for key in ("knots", "coefficients", "waypoint_times", "duration", "jerk", "objective"):
        np.testing.assert_allclose(by_rest[key], by_grpc[key], rtol=1e-12, atol=1e-12, err_msg=key)
    for key in ("t", "position", "velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(by_rest["samples"][key], by_grpc["samples"][key], rtol=1e-12, atol=1e-12)
    assert by_rest["max_limit_ratio"].keys() == by_grpc["max_limit_ratio"].keys()
    # No model ships: the heuristic start is used and said so.
    assert by_rest["warm_start"] == "heuristic" and by_rest["model_version"] is None
    assert {"inference", "queue", "sqp", "total"} <= by_rest["timings_ms"].keys()
    assert "solver_build" not in by_rest["timings_ms"]  # the engine builds nothing per request
    assert by_rest["status"] in ("optimal", "feasible")
    assert by_rest["waypoint_times"][0] == 0 and math.isclose(by_rest["waypoint_times"][-1], by_rest["duration"])
    assert max(by_rest["max_limit_ratio"].values()) <= 1 + 1e-9


def test_moving_ends_over_both_protocols(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    start = {"velocity": [0.3, -0.2, 0.1, 0.0, 0.2, -0.1], "acceleration": [1.0, 0.0, -0.5, 0.0, 0.0, 0.3]}
    end = {"velocity": [0.0, 0.1, 0.0, -0.2, 0.0, 0.0]}
    request = changed(start_state=start, end_state=end)
    over_rest = rest.post("/plan", json=request)
    assert over_rest.status_code == 200, over_rest.text
    by_rest = over_rest.json()
    by_grpc = response_to_dict(stub.Plan(request_from_dict(request), timeout=30))
    np.testing.assert_allclose(by_rest["coefficients"], by_grpc["coefficients"], rtol=1e-12, atol=1e-12)
    check_response(by_rest, np.asarray(REQUEST["waypoints"]), load_profile("kinova_gen3_6dof"),
                   REQUEST["jerk_weight"], start_state=start, end_state=end)
    asked_model = rest.post("/plan", json=request | {"warm_start": "model"}).json()
    assert asked_model["warm_start"] == "heuristic" and asked_model["warm_start_note"]


def test_refine_false_returns_the_warm_start(rest: httpx.Client) -> None:
    body = rest.post("/plan", json=changed(refine=False)).json()
    assert body["iterations"] == 0 and body["warm_start"] == "heuristic"


@pytest.mark.parametrize(("case", "request_data", "field"), BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_is_invalid_argument_over_both_protocols(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, case: str, request_data: dict[str, Any], field: str
) -> None:
    response = post_json(rest, request_data)
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["type"] == "invalid_argument" and error["field"] == field, error
    assert error["message"]

    with pytest.raises(grpc.RpcError) as caught:
        stub.Plan(request_from_dict(request_data), timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, case
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == field
    assert field in caught.value.details()


@pytest.mark.parametrize(("case", "request_data", "field"), REST_ONLY, ids=[c[0] for c in REST_ONLY])
def test_non_numbers_are_invalid_argument_over_rest(
    rest: httpx.Client, case: str, request_data: Any, field: str
) -> None:
    response = post_json(rest, request_data)
    assert response.status_code == 422, response.text
    assert response.json()["error"]["field"] == field


def test_malformed_json_names_the_body(rest: httpx.Client) -> None:
    response = rest.post("/plan", content=b'{"waypoints": [[0, 0', headers={"content-type": "application/json"})
    assert response.status_code == 422
    assert response.json()["error"]["field"] == "body"


def test_body_over_the_limit_is_refused_before_parsing(rest: httpx.Client) -> None:
    huge = b'{"waypoints": [' + b"[0,0,0,0,0,0]," * (MAX_BODY // 10) + b"[0,0,0,0,0,0]]}"
    response = rest.post("/plan", content=huge, headers={"content-type": "application/json"})
    assert response.status_code == 413
    assert response.json()["error"] == {"type": "body_too_large", "field": "body",
                                        "message": f"request body over {MAX_BODY} bytes"}

    def chunks() -> Iterator[bytes]:  # no Content-Length: the limit is enforced while the body streams in
        yield huge[: MAX_BODY // 2]
        yield huge[MAX_BODY // 2 :]

    response = rest.post("/plan", content=chunks(), headers={"content-type": "application/json"})
    assert response.status_code == 413 and response.json()["error"]["type"] == "body_too_large"


def test_probes_docs_and_openapi(rest: httpx.Client) -> None:
    assert rest.get("/livez").status_code == 200
    ready = rest.get("/readyz")
    assert ready.status_code == 200 and ready.json()["workers_ready"] == 1
    spec = rest.get("/openapi.json").json()
    plan = spec["paths"]["/plan"]["post"]
    examples = plan["requestBody"]["content"]["application/json"]["examples"]
    assert any(e["value"]["waypoints"] for e in examples.values())
    assert {"200", "413", "422", "503", "504"} <= set(plan["responses"])
    docs = rest.get("/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()


def test_grpc_health_and_reflection(server: RunningServer) -> None:
    with grpc.insecure_channel(server.grpc_target) as channel:
        health = health_pb2_grpc.HealthStub(channel)
        for name in ("", "trajplan.v1.Planner"):
            reply = health.Check(health_pb2.HealthCheckRequest(service=name), timeout=10)
            assert reply.status == health_pb2.HealthCheckResponse.SERVING
        reflection = reflection_pb2_grpc.ServerReflectionStub(channel)
        replies = reflection.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(list_services="")]))
        names = {s.name for reply in replies for s in reply.list_services_response.service}
    assert {"trajplan.v1.Planner", "grpc.health.v1.Health"} <= names


def test_metrics_carry_the_histograms(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    assert rest.post("/plan", json=REQUEST).status_code == 200
    stub.Plan(request_from_dict(REQUEST), timeout=30)
    response = rest.get("/metrics")
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/plain")
    text = response.text
    for protocol in ("rest", "grpc"):
        labels = {"protocol": protocol, "status": "ok"}
        assert metric_value(text, "trajplan_request_duration_seconds_count", labels) >= 1
        assert 'trajplan_request_duration_seconds_bucket{le="0.01",protocol="' + protocol in text
    for stage in ("queue", "inference", "sqp", "total"):
        assert metric_value(text, "trajplan_stage_duration_seconds_count", {"stage": stage}) >= 2
    for name in (
        "trajplan_inference_batch_size_count",
        "trajplan_sqp_iterations_count",
        "trajplan_queue_depth",
        "trajplan_worker_restarts_total",
        "trajplan_rejections_total",
        "trajplan_inflight_requests",
        "trajplan_workers_ready",
    ):
        assert name in text, name
    assert metric_value(text, "trajplan_sqp_iterations_count") >= 2
    assert metric_value(text, "trajplan_ready") == 1


def _declared(server: RunningServer, path: str) -> type[BaseModel]:
    """The response_model the REST route of `path` declares (what the OpenAPI document describes)."""
    contexts = iter_route_contexts(server.application.app.routes)  # app.routes holds the router unexpanded
    (route,) = [c.original_route for c in contexts if c.path == path and isinstance(c.original_route, APIRoute)]
    assert isinstance(route.response_model, type) and issubclass(route.response_model, BaseModel), route
    return route.response_model


@pytest.mark.parametrize(
    ("case", "body", "present"),
    [
        ("waypoints", REQUEST, set()),
        ("arrays", REQUEST | {"sample_rate_hz": 50.0}, {"samples"}),
        ("joint trajectory", REQUEST | {"sample_rate_hz": 50.0, "sample_format": "joint_trajectory"}, {"samples"}),
        ("poses", EXAMPLE_POSES_REQUEST, {"waypoints"}),
    ],
)
def test_a_served_plan_validates_against_the_declared_model(
    server: RunningServer, rest: httpx.Client, case: str, body: dict[str, Any], present: set[str]
) -> None:
    """Every field of the served body is one of the declared model's, and validates as it; `samples` and
    `waypoints` are left out (not null) unless asked for, `warm_start_note` and `model_version` are null."""
    model = _declared(server, "/plan")
    assert model is PlanResponseModel
    response = rest.post("/plan", json=body)
    assert response.status_code == 200, response.text
    served = response.json()
    assert set(served) <= set(model.model_fields), set(served) - set(model.model_fields)
    assert set(served) & {"samples", "waypoints"} == present
    assert {"warm_start_note", "model_version"} <= set(served)
    parsed = model.model_validate(served)
    assert parsed.model_dump(include=set(served)) == served


def test_a_served_front_validates_against_the_declared_model(server: RunningServer, rest: httpx.Client) -> None:
    model = _declared(server, "/front")
    assert model is FrontResponseModel
    body = {k: v for k, v in REQUEST.items() if k != "jerk_weight"} | {"jerk_weights": [0.2, 0.7]}
    response = rest.post("/front", json=body)
    assert response.status_code == 200, response.text
    served = response.json()
    parsed = model.model_validate(served)
    assert set(served) == set(model.model_fields)
    for plan in served["plans"]:
        assert set(plan) <= set(PlanResponseModel.model_fields) and "samples" not in plan
    assert [p.model_dump(include=set(served["plans"][0])) for p in parsed.plans] == served["plans"]
