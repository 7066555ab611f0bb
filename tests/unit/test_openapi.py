"""The OpenAPI document describes what the service answers: an example per error kind under its status (from the
one error table), Retry-After on every 503, /readyz's 200 and 503, minItems on waypoints, samples as full schemas."""

from __future__ import annotations

from typing import Any

import pytest
from trajplan.api.errors import ERROR_TABLE
from trajplan.api.rest import create_app
from trajplan.api.schemas import ErrorResponse
from trajplan.metrics import Metrics

NOT_FROM_PLAN = {"method_not_allowed", "client_disconnect"}  # another method than POST; no reply is sent


@pytest.fixture(scope="module")
def spec() -> dict[str, Any]:
    return create_app(None, Metrics(), max_body_bytes=1024).openapi()  # type: ignore[arg-type]  # not called


def plan_examples(spec: dict[str, Any]) -> dict[int, list[dict[str, Any]]]:
    responses = spec["paths"]["/plan"]["post"]["responses"]
    return {
        int(status): [example["value"] for example in entry["content"]["application/json"]["examples"].values()]
        for status, entry in responses.items()
        if status != "200"
    }


def test_every_error_kind_has_an_example_under_its_status(spec: dict[str, Any]) -> None:
    examples = plan_examples(spec)
    for kind, codes in ERROR_TABLE.items():
        if kind not in NOT_FROM_PLAN:
            kinds = [body["error"]["type"] for body in examples.get(codes.http_status, [])]
            assert kind in kinds, f"no {kind} example under {codes.http_status}: {kinds}"
    assert [body["error"]["field"] for body in examples[413]] == ["body"]
    for bodies in examples.values():
        for body in bodies:
            ErrorResponse.model_validate(body)
    responses = spec["paths"]["/plan"]["post"]["responses"]
    assert "Retry-After" in responses["503"]["headers"]
    assert responses["422"]["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/ErrorResponse"}


def test_readyz_documents_200_and_503(spec: dict[str, Any]) -> None:
    responses = spec["paths"]["/readyz"]["get"]["responses"]
    assert set(responses) == {"200", "503"}
    assert all(r["content"]["application/json"]["schema"]["$ref"].endswith("/Readiness") for r in responses.values())


def test_waypoints_need_two_and_samples_have_full_schemas(spec: dict[str, Any]) -> None:
    schemas = spec["components"]["schemas"]
    # waypoints may be left out for poses: the array alternative needs two, and so does poses
    for name in ("waypoints", "poses"):
        alternatives = schemas["PlanRequestModel"]["properties"][name]["anyOf"]
        assert [a.get("minItems") for a in alternatives if a.get("type") == "array"] == [2], name
    assert schemas["PlanRequestModel"]["properties"]["sample_format"]["enum"] == ["arrays", "joint_trajectory"]
    samples = schemas["PlanResponseModel"]["properties"]["samples"]["anyOf"]
    assert {s.get("$ref") for s in samples} == {
        "#/components/schemas/SampleArrays", "#/components/schemas/JointTrajectory", None
    }
    assert set(schemas["SampleArrays"]["required"]) == {"t", "position", "velocity", "acceleration", "jerk"}
    assert set(schemas["JointTrajectory"]["required"]) == {"joint_names", "points"}
    assert set(schemas["JointTrajectoryPoint"]["required"]) == {
        "time_from_start", "positions", "velocities", "accelerations"
    }
