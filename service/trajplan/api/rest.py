"""The REST adapter: a FastAPI app factory. It translates HTTP to `PlanningService` calls and maps errors through
the one table in `trajplan.api.errors`; it holds no planning logic."""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable
from contextlib import AbstractAsyncContextManager
from typing import Annotated, Any

from fastapi import Body, Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi_offline import FastAPIOffline
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from trajplan import __version__
from trajplan.api.errors import codes_for, codes_for_kind, kind_for_http_status, retry_after_s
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
    error_field,
)
from trajplan.errors import TrajplanError
from trajplan.metrics import CONTENT_TYPE, Metrics
from trajplan.runtime.service import PlanningService

PLAN_PATH = "/plan"
FRONT_PATH = "/front"
PLANNING_PATHS = (PLAN_PATH, FRONT_PATH)  # counted in trajplan_request_duration_seconds, bodies limited
INTERNAL_MESSAGE = "internal error; the server logged the details"
# One example body per error kind POST /plan can end in, filed under the kind's status in the error table (413:
# the body limit, an invalid_argument answered before the body is parsed). Not here: method_not_allowed (another
# method than POST) and client_disconnect (no reply is sent).
PLAN_ERROR_EXAMPLES: list[tuple[int | None, dict[str, str]]] = [
    (None, {"type": "invalid_argument", "field": "waypoints[1][0]",
            "message": "1e+300 rad on joint joint_1 is beyond the bound of ±1000 rad on every joint value"}),
    (None, {"type": "invalid_argument", "field": "sample_format",
            "message": "Input should be 'arrays' or 'joint_trajectory'"}),
    (413, {"type": "invalid_argument", "field": "body", "message": "request body over 4194304 bytes"}),
    (None, {"type": "infeasible", "message": "no trajectory through these waypoints inside the position limits "
            "was found (best start exceeds a position limit by 3.2 % of its range)"}),
    (None, {"type": "overloaded", "message": "256 requests in flight, the limit is 256"}),
    (None, {"type": "unavailable", "message": "the service is shutting down"}),
    (None, {"type": "deadline_exceeded", "message": "the plan did not finish within its timeout_ms of 300 ms"}),
    (None, {"type": "internal", "message": INTERNAL_MESSAGE}),
]
_RETRY_AFTER = {"Retry-After": {"description": "seconds to wait before retrying", "schema": {"type": "integer"}}}


def plan_error_responses() -> dict[int | str, dict[str, Any]]:
    """The OpenAPI `responses` of POST /plan's errors: per status, the ErrorResponse schema and one named example
    per entry of PLAN_ERROR_EXAMPLES (status from the error table unless given); every 503 has Retry-After."""
    responses: dict[int | str, dict[str, Any]] = {}
    for status, body in PLAN_ERROR_EXAMPLES:
        kind, codes = body["type"], codes_for_kind(body["type"])
        entry = responses.setdefault(
            status or codes.http_status,
            {"model": ErrorResponse, "description": "", "content": {"application/json": {"examples": {}}}},
        )
        name = f"{kind} ({body['field']})" if "field" in body else kind
        example = {"summary": f"{kind}: gRPC {codes.grpc_code.name}", "value": {"error": body}}
        entry["content"]["application/json"]["examples"][name] = example
        entry["description"] = " or ".join(sorted({*entry["description"].split(" or "), kind} - {""}))
    responses[503]["headers"] = _RETRY_AFTER
    return responses


def error_response(error: TrajplanError) -> JSONResponse:
    """The JSON error body `{"error": {"type", "field"?, "message"}}` with the table's status (and Retry-After)."""
    headers = {}
    retry = retry_after_s(error)
    if retry is not None:
        headers["Retry-After"] = str(max(1, math.ceil(retry)))
    return JSONResponse({"error": error.body()}, status_code=codes_for(error).http_status, headers=headers)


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


def get_service(request: Request) -> PlanningService:
    service: PlanningService = request.app.state.service
    return service


def create_app(
    service: PlanningService,
    metrics: Metrics,
    *,
    max_body_bytes: int,
    lifespan: Callable[[FastAPI], AbstractAsyncContextManager[None]] | None = None,
) -> FastAPI:
    """The REST app over `service`. `lifespan` starts and stops the shared resources (see trajplan.main)."""
    app = FastAPIOffline(  # /docs and /redoc from the package's own Swagger UI and ReDoc files, no CDN
        title="trajplan",
        version=__version__,
        description="Time-jerk optimal quintic B-spline trajectories through joint-space waypoints. "
        "Units: radians, seconds.",
        lifespan=lifespan,
    )
    app.state.service = service
    app.state.metrics = metrics

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first: dict[str, Any] = dict(errors[0]) if errors else {"loc": ("body",), "msg": "invalid request"}
        field, message = error_field(tuple(first["loc"])), str(first["msg"])
        if first.get("type") == "json_invalid":
            field, message = "body", f"not valid JSON: {dict(first.get('ctx') or {}).get('error', message)}"
        _set_outcome(request, "invalid_argument")
        body = {"type": "invalid_argument", "field": field, "message": message}
        return JSONResponse({"error": body}, status_code=codes_for_kind("invalid_argument").http_status)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
        kind = kind_for_http_status(exc.status_code)
        _set_outcome(request, kind)
        body = {"type": kind, "message": str(exc.detail) if exc.status_code < 500 else INTERNAL_MESSAGE}
        if exc.status_code == 413:
            body["field"] = "body"
        return JSONResponse({"error": body}, status_code=exc.status_code, headers=exc.headers)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        # A bug, not the input: uvicorn logs the traceback (Starlette re-raises after this response); the body
        # says nothing of the exception or the installation.
        _set_outcome(request, "internal")
        body = {"type": "internal", "message": INTERNAL_MESSAGE}
        return JSONResponse({"error": body}, status_code=codes_for_kind("internal").http_status)

    @app.exception_handler(TrajplanError)
    async def _trajplan_error(request: Request, exc: TrajplanError) -> JSONResponse:
        _set_outcome(request, exc.kind)
        return error_response(exc)

    @app.post(
        PLAN_PATH,
        summary="Plan a trajectory through the waypoints",
        response_model=None,
        responses={
            200: {"model": PlanResponseModel, "description": "the planned trajectory"},
            **plan_error_responses(),
        },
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
        service: Annotated[PlanningService, Depends(get_service)],
    ) -> Response:
        result = await service.plan(body)
        _set_outcome(request, "ok")
        if "samples" not in result:
            return Response(json.dumps(result), media_type="application/json")
        # Samples can be tens of MB of JSON (up to max_samples values): encoded in a thread, a slice at a time,
        # so that the event loop keeps serving (probes, other requests) meanwhile.
        return Response(await asyncio.to_thread(encode_in_slices, result), media_type="application/json")

    @app.post(
        FRONT_PATH,
        summary="Plan one path for several jerk weights: the time-jerk Pareto front",
        description="One plan per weight (same order) and the non-dominated (duration, jerk) points among them, "
        "shortest duration first. The model's starts come from one forward pass, the plans run across the worker "
        "pool; a plan that fails for any weight fails the whole call with its error.",
        response_model=None,
        responses={
            200: {"model": FrontResponseModel, "description": "the plans and their front"},
            **plan_error_responses(),
        },
    )
    async def front(
        request: Request,
        body: Annotated[
            FrontRequestModel,
            Body(openapi_examples={"five weights": {"summary": "a 5-weight front", "value": EXAMPLE_FRONT_REQUEST}}),
        ],
        service: Annotated[PlanningService, Depends(get_service)],
    ) -> Response:
        result = await service.plan_front(body)
        _set_outcome(request, "ok")
        if body.sample_rate_hz is None:
            return Response(json.dumps(result), media_type="application/json")
        return Response(await asyncio.to_thread(encode_front, result), media_type="application/json")
    @app.get("/robots", summary="The robot profiles a request may name", response_model=RobotListModel)
    async def robots(service: Annotated[PlanningService, Depends(get_service)]) -> dict[str, Any]:
        return service.robot_list()

    @app.get("/livez", summary="Liveness: the process serves HTTP")
    async def livez() -> dict[str, str]:
        return {"status": "alive"}

    @app.get(
        "/readyz",
        summary="Readiness: workers up, model loaded, not draining",
        response_model=None,
        responses={
            200: {"model": Readiness, "description": "ready: take traffic"},
            503: {"model": Readiness, "description": "not ready: starting, draining, or no SQP worker up"},
        },
    )
    async def readyz(service: Annotated[PlanningService, Depends(get_service)]) -> JSONResponse:
        body: dict[str, Any] = {
            "status": "ready" if service.ready else "not ready",
            "draining": service.draining,
            "workers_ready": service.pool.ready_workers,
            "model_version": service.model_version,
        }
        return JSONResponse(body, status_code=200 if service.ready else 503)

    @app.get(
        "/metrics",
        summary="Prometheus metrics",
        response_class=Response,
        responses={200: {"description": "Prometheus text exposition", "content": {CONTENT_TYPE: {}}}},
    )
    async def metrics_endpoint() -> Response:
        return Response(metrics.render(), media_type=CONTENT_TYPE)

    app.add_middleware(PlanMiddleware, metrics=metrics, max_body_bytes=max_body_bytes)
    return app


def _set_outcome(request: Request, outcome: str) -> None:
    request.scope.setdefault("state", {})["trajplan_outcome"] = outcome


class PlanMiddleware:
    """For `POST /plan` and `POST /front`: refuses a body over `max_body_bytes` with 413 before it is parsed (by
    Content-Length, or while it streams in), and records the request's duration by protocol and outcome (a client
    that went away before its response started is `client_disconnect`, never `internal`)."""

    def __init__(self, app: ASGIApp, *, metrics: Metrics, max_body_bytes: int) -> None:
        self.app = app
        self.metrics = metrics
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] not in PLANNING_PATHS:
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        state = scope.setdefault("state", {})
        try:
            length = int(dict(scope["headers"]).get(b"content-length", b"0"))
        except ValueError:
            length = 0
        if length > self.max_body_bytes:
            await self._too_large(send)
            self.metrics.observe_request("rest", "invalid_argument", time.perf_counter() - start)
            return

        received = 0
        too_large = disconnected = responded = False

        async def limited_receive() -> Message:
            nonlocal received, too_large, disconnected
            message = await receive()
            if message["type"] == "http.disconnect" and not responded:
                disconnected = True
            elif message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body_bytes:
                    too_large = True
                    raise StarletteHTTPException(413, f"request body over {self.max_body_bytes} bytes")
            return message

        async def watched_send(message: Message) -> None:
            nonlocal responded
            responded = responded or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, watched_send)
        finally:  # an unexpected exception (a 500) is still counted, as "internal"
            outcome = state.get("trajplan_outcome", "internal")
            if too_large:
                outcome = "invalid_argument"
            elif disconnected:
                outcome = "client_disconnect"
            self.metrics.observe_request("rest", outcome, time.perf_counter() - start)

    async def _too_large(self, send: Send) -> None:
        body = json.dumps(
            {"error": {"type": "invalid_argument", "field": "body",
                       "message": f"request body over {self.max_body_bytes} bytes"}}
        ).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
