"""The REST routes, one APIRouter (the FastAPI template's `api/routes/*.py`): they translate HTTP to
`PlanningService` calls and back; errors are raised and answered by the handlers of `trajplan.api.rest_errors`."""

from __future__ import annotations

import asyncio
import json
from typing import Annotated, Any

from fastapi import APIRouter, Body, Request
from fastapi.responses import JSONResponse, Response

from trajplan.api.deps import MetricsDep, ServiceDep, set_outcome
from trajplan.api.errors import INTERNAL_MESSAGE, codes_for
from trajplan.api.schemas import (
    EXAMPLE_FRONT_REQUEST,
    EXAMPLE_POSES_REQUEST,
    EXAMPLE_REQUEST,
    ErrorResponse,
    FrontRequestModel,
    FrontResponseModel,
    PlanRequestModel,
    PlanResponseModel,
    Readiness,
    RobotListModel,
)
from trajplan.config import Settings
from trajplan.errors import (
    BodyTooLarge,
    DeadlineExceeded,
    InfeasibleProblem,
    InvalidRequest,
    Overloaded,
    TrajplanError,
    Unavailable,
)
from trajplan.metrics import CONTENT_TYPE

PLAN_PATH = "/plan"
FRONT_PATH = "/front"
PLANNING_PATHS = (PLAN_PATH, FRONT_PATH)  # counted in trajplan_request_duration_seconds, bodies limited
# One example per error kind POST /plan can end in, filed under the kind's status in the error table. Not here:
# method_not_allowed (another method than POST) and client_disconnect (no reply is sent).
PLAN_ERROR_EXAMPLES: list[TrajplanError] = [
    InvalidRequest("waypoints[1][0]",
                   "1e+300 rad on joint joint_1 is beyond the bound of ±1000 rad on every joint value"),
    InvalidRequest("sample_format", "Input should be 'arrays' or 'joint_trajectory'"),
    BodyTooLarge(Settings.model_fields["max_body_bytes"].default),
    InfeasibleProblem("no trajectory through these waypoints inside the position limits was found (best start "
                      "exceeds a position limit by 3.2 % of its range)"),
    Overloaded("256 requests in flight, the limit is 256"),
    Unavailable("the service is shutting down"),
    DeadlineExceeded("the plan did not finish within its timeout_ms of 300 ms"),
    TrajplanError(INTERNAL_MESSAGE),
]
_RETRY_AFTER = {"Retry-After": {"description": "seconds to wait before retrying", "schema": {"type": "integer"}}}


def plan_error_responses() -> dict[int | str, dict[str, Any]]:
    """The OpenAPI `responses` of POST /plan's errors: per status of the error table, the ErrorResponse schema and
    one named example per error of PLAN_ERROR_EXAMPLES with that status; every 503 has Retry-After."""
    responses: dict[int | str, dict[str, Any]] = {}
    for error in PLAN_ERROR_EXAMPLES:
        body, codes = error.body(), codes_for(error)
        entry = responses.setdefault(
            codes.http_status,
            {"model": ErrorResponse, "description": "", "content": {"application/json": {"examples": {}}}},
        )
        name = f"{error.kind} ({body['field']})" if "field" in body else error.kind
        example = {"summary": f"{error.kind}: gRPC {codes.grpc_code.name}", "value": {"error": body}}
        entry["content"]["application/json"]["examples"][name] = example
        entry["description"] = " or ".join(sorted({*entry["description"].split(" or "), error.kind} - {""}))
    responses[503]["headers"] = _RETRY_AFTER
    return responses


def encode_in_slices(result: dict[str, Any], rows_per_slice: int = 4096) -> bytes:
    """`json.dumps(result)` as bytes, its `samples` series encoded `rows_per_slice` rows per call: one json.dumps
    call holds the GIL throughout (over a second for 2 M values), a slice only for a few milliseconds."""
    samples: dict[str, list[Any]] = result["samples"]
    head = json.dumps({k: v for k, v in result.items() if k != "samples"})
    parts = [head[:-1], ', "samples": {'] if head != "{}" else ['{"samples": {']
    for index, (name, series) in enumerate(samples.items()):
        parts.append(f'{", " if index else ""}{json.dumps(name)}: [')
        slices = (json.dumps(series[i : i + rows_per_slice])[1:-1] for i in range(0, len(series), rows_per_slice))
        parts.append(", ".join(slices))
        parts.append("]")
    parts.append("}}")
    return "".join(parts).encode()


def encode_front(result: dict[str, Any]) -> bytes:
    """`json.dumps(result)` of a front response as bytes, each plan's samples a slice at a time (encode_in_slices)."""
    plans = [encode_in_slices(plan) if "samples" in plan else json.dumps(plan).encode() for plan in result["plans"]]
    return b'{"plans": [' + b", ".join(plans) + b'], "front": ' + json.dumps(result["front"]).encode() + b"}"


router = APIRouter()


@router.post(
    PLAN_PATH,
    summary="Plan a trajectory through the waypoints",
    response_model=PlanResponseModel,  # the document's; the route encodes the body itself (plan_response)
    response_description="the planned trajectory",
    responses=plan_error_responses(),
)
async def plan(
    request: Request,
    body: Annotated[
        PlanRequestModel,
        Body(openapi_examples={
            "three waypoints": {"summary": "a 3-waypoint plan", "value": EXAMPLE_REQUEST},
            "joint trajectory": {
                "summary": "samples at 100 Hz as a ROS JointTrajectory",
                "value": EXAMPLE_REQUEST | {"sample_rate_hz": 100, "sample_format": "joint_trajectory"},
            },
            "three tool poses": {"summary": "a plan through 3 tool poses", "value": EXAMPLE_POSES_REQUEST},
        }),
    ],
    service: ServiceDep,
) -> Response:
    result = await service.plan(body.plan_call())
    set_outcome(request, "ok")
    if "samples" not in result:
        return Response(json.dumps(result), media_type="application/json")
    # Samples can be tens of MB of JSON (up to max_samples values): encoded in a thread, a slice at a time,
    # so that the event loop keeps serving (probes, other requests) meanwhile.
    return Response(await asyncio.to_thread(encode_in_slices, result), media_type="application/json")


@router.post(
    FRONT_PATH,
    summary="Plan one path for several jerk weights: the time-jerk Pareto front",
    description="One plan per weight (same order) and the non-dominated (duration, jerk) points among them, "
    "shortest duration first. The model's starts come from one forward pass, the plans run across the worker "
    "pool; a plan that fails for any weight fails the whole call with its error.",
    response_model=FrontResponseModel,  # the document's; the route encodes the body itself (encode_front)
    response_description="the plans and their front",
    responses=plan_error_responses(),
)
async def front(
    request: Request,
    body: Annotated[
        FrontRequestModel,
        Body(openapi_examples={"five weights": {"summary": "a 5-weight front", "value": EXAMPLE_FRONT_REQUEST}}),
    ],
    service: ServiceDep,
) -> Response:
    result = await service.plan_front(body.front_call())
    set_outcome(request, "ok")
    # Up to 32 plans of up to 8,000 spans each (and their samples): encoded in a thread, off the event loop.
    return Response(await asyncio.to_thread(encode_front, result), media_type="application/json")


@router.get("/robots", summary="The robot profiles a request may name", response_model=RobotListModel)
async def robots(service: ServiceDep) -> dict[str, Any]:
    return service.robot_list()


@router.get("/livez", summary="Liveness: the process serves HTTP")
async def livez() -> dict[str, str]:
    return {"status": "alive"}


@router.get(
    "/readyz",
    summary="Readiness: workers up, model loaded, not draining",
    response_model=None,
    responses={
        200: {"model": Readiness, "description": "ready: take traffic"},
        503: {"model": Readiness, "description": "not ready: starting, draining, or no SQP worker up"},
    },
)
async def readyz(service: ServiceDep) -> JSONResponse:
    body: dict[str, Any] = {
        "status": "ready" if service.ready else "not ready",
        "draining": service.draining,
        "workers_ready": service.pool.ready_workers,
        "model_version": service.model_version,
    }
    return JSONResponse(body, status_code=200 if service.ready else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"description": "Prometheus text exposition", "content": {CONTENT_TYPE: {}}}},
)
async def metrics_endpoint(metrics: MetricsDep) -> Response:
    return Response(metrics.render(), media_type=CONTENT_TYPE)
