"""The gRPC adapter: a grpc.aio server factory with the `trajplan.v1.Planner` servicer, health, reflection and a
metrics interceptor. Messages are translated to the same request / response dicts the REST adapter uses, and
errors are mapped through the one table in `trajplan.api.errors`."""

from __future__ import annotations

import asyncio
import contextvars
import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, NoReturn

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from trajplan.api.errors import codes_for
from trajplan.api.proto import planner_pb2, planner_pb2_grpc
from trajplan.api.schemas import parse_request
from trajplan.core.problem import DEFAULT_MAX_SAMPLES, LIMIT_FIELDS
from trajplan.errors import InvalidRequest, TrajplanError
from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService

log = logging.getLogger(__name__)
SERVICE_NAME = planner_pb2.DESCRIPTOR.services_by_name["Planner"].full_name  # "trajplan.v1.Planner"
PLAN_METHOD = f"/{SERVICE_NAME}/Plan"
ERROR_TYPE_KEY = "trajplan-error-type"
ERROR_FIELD_KEY = "trajplan-error-field"
# The service's deadline is this much before the client's, so the client gets the server's DEADLINE_EXCEEDED
# (and the server counts it) rather than racing its own timer.
DEADLINE_MARGIN_S = 0.02
_OPTIONAL_SCALARS = (
    "robot", "jerk_weight", "warm_start", "refine", "sample_rate_hz", "timeout_ms", "knots_per_interval"
)
_SAMPLE_SERIES = ("position", "velocity", "acceleration", "jerk")

# Outcome of the current RPC ("ok" or an error kind), set by the servicer and read by the interceptor.
_outcome: contextvars.ContextVar[str] = contextvars.ContextVar("trajplan_grpc_outcome", default="internal")


# ---------------------------------------------------------------------------------------------- translation


def request_to_dict(message: planner_pb2.PlanRequest) -> dict[str, Any]:
    """A PlanRequest message → the REST JSON request object (absent optional fields are left out)."""
    data: dict[str, Any] = {}
    if message.waypoints:  # proto3 cannot tell an empty list from none: empty is absent
        data["waypoints"] = [list(w.positions) for w in message.waypoints]
    if message.poses:
        data["poses"] = [{"position": list(p.position), "orientation": list(p.orientation)} for p in message.poses]
    if message.HasField("seed"):
        data["seed"] = list(message.seed.values)
    for name in _OPTIONAL_SCALARS:
        if message.HasField(name):
            data[name] = getattr(message, name)
    if message.HasField("limits"):
        data["limits"] = {
            name: list(getattr(message.limits, name).values)
            for name in LIMIT_FIELDS
            if message.limits.HasField(name)
        }
    return data


def request_from_dict(data: dict[str, Any]) -> planner_pb2.PlanRequest:
    """A REST JSON request object → a PlanRequest message (for clients and tests)."""
    fields: dict[str, Any] = {k: data[k] for k in _OPTIONAL_SCALARS if data.get(k) is not None}
    fields["waypoints"] = [planner_pb2.Waypoint(positions=row) for row in data.get("waypoints") or []]
    fields["poses"] = [
        planner_pb2.Pose(position=pose["position"], orientation=pose["orientation"]) for pose in data.get("poses") or []
    ]
    if data.get("seed") is not None:
        fields["seed"] = planner_pb2.JointValues(values=data["seed"])
    if data.get("limits") is not None:
        fields["limits"] = planner_pb2.Limits(
            **{k: planner_pb2.JointValues(values=v) for k, v in data["limits"].items() if v is not None}
        )
    return planner_pb2.PlanRequest(**fields)


def response_from_dict(data: dict[str, Any]) -> planner_pb2.PlanResponse:
    """The response dict of `PlanningService.plan` → a PlanResponse message."""
    message = planner_pb2.PlanResponse(
        status=data["status"],
        degree=data["degree"],
        knots=data["knots"],
        coefficients=[planner_pb2.ControlPoint(values=row) for row in data["coefficients"]],
        waypoint_times=data["waypoint_times"],
        duration=data["duration"],
        jerk=data["jerk"],
        objective=data["objective"],
        iterations=data["iterations"],
        warm_start=data["warm_start"],
        max_limit_ratio=data["max_limit_ratio"],
        timings_ms=data["timings_ms"],
        solver_status=data.get("solver_status", ""),
        waypoints=[planner_pb2.Waypoint(positions=row) for row in data.get("waypoints") or []],
    )
    if data.get("model_version") is not None:
        message.model_version = data["model_version"]
    if data.get("warm_start_note") is not None:
        message.warm_start_note = data["warm_start_note"]
    samples = data.get("samples")
    if samples is not None:
        message.samples.t.extend(samples["t"])
        for name in _SAMPLE_SERIES:
            getattr(message.samples, name).extend(planner_pb2.JointValues(values=row) for row in samples[name])
    return message


def response_to_dict(message: planner_pb2.PlanResponse) -> dict[str, Any]:
    """A PlanResponse message → the REST JSON response object (for clients and tests)."""
    data: dict[str, Any] = {
        "status": message.status,
        "degree": message.degree,
        "knots": list(message.knots),
        "coefficients": [list(c.values) for c in message.coefficients],
        "waypoint_times": list(message.waypoint_times),
        "duration": message.duration,
        "jerk": message.jerk,
        "objective": message.objective,
        "iterations": message.iterations,
        "warm_start": message.warm_start,
        "warm_start_note": message.warm_start_note if message.HasField("warm_start_note") else None,
        "model_version": message.model_version if message.HasField("model_version") else None,
        "max_limit_ratio": dict(message.max_limit_ratio),
        "timings_ms": dict(message.timings_ms),
        "solver_status": message.solver_status,
    }
    if message.waypoints:
        data["waypoints"] = [list(w.positions) for w in message.waypoints]
    if message.HasField("samples"):
        data["samples"] = {"t": list(message.samples.t)} | {
            name: [list(row.values) for row in getattr(message.samples, name)] for name in _SAMPLE_SERIES
        }
    return data


# ---------------------------------------------------------------------------------------------- servicer


class PlannerServicer(planner_pb2_grpc.PlannerServicer):
    """`trajplan.v1.Planner`: the call's deadline is passed down to the service."""

    def __init__(self, service: PlanningService) -> None:
        self.service = service

    async def Plan(  # noqa: N802 - the RPC's name
        self, request: planner_pb2.PlanRequest, context: grpc.aio.ServicerContext
    ) -> planner_pb2.PlanResponse:
        remaining = context.time_remaining()
        deadline = time.monotonic() + remaining if remaining is not None else None
        try:
            parsed = parse_request(request_to_dict(request))
            result = await self.service.plan(parsed, deadline=deadline, margin_s=DEADLINE_MARGIN_S)
            reply = response_from_dict(result)
        except TrajplanError as exc:
            await abort(context, exc)
        except Exception:  # a bug, not the input: logged, and the client learns nothing of the internals
            log.exception("Plan failed")
            await abort(context, TrajplanError("internal error; the server logged the details"))
        _outcome.set("ok")
        return reply


async def abort(context: grpc.aio.ServicerContext, error: TrajplanError) -> NoReturn:
    """End the RPC with the table's code for `error`; its type (and field) go in the trailing metadata."""
    _outcome.set(error.kind)
    metadata = [(ERROR_TYPE_KEY, error.kind)]
    if isinstance(error, InvalidRequest):
        metadata.append((ERROR_FIELD_KEY, error.field))
    context.set_trailing_metadata(tuple(metadata))
    await context.abort(codes_for(error).grpc_code, error.message)
    raise AssertionError("grpc's abort returned")  # it raises; this tells the type checker


class MetricsInterceptor(grpc.aio.ServerInterceptor):
    """Records `trajplan_request_duration_seconds{protocol="grpc", status}` for every Plan call, and decodes its
    request itself so that bytes that are no PlanRequest end as INVALID_ARGUMENT (grpc's own decoding would
    answer UNKNOWN). A call the client cancels is counted as `client_disconnect`."""

    def __init__(self, metrics: Metrics) -> None:
        self.metrics = metrics

    async def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], Awaitable[grpc.RpcMethodHandler]],
        handler_call_details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler:
        handler = await continuation(handler_call_details)
        if handler is None or handler_call_details.method != PLAN_METHOD or handler.unary_unary is None:
            return handler
        inner = handler.unary_unary
        decode = handler.request_deserializer or planner_pb2.PlanRequest.FromString
        metrics = self.metrics

        async def timed(raw: bytes, context: grpc.aio.ServicerContext) -> Any:
            start = time.perf_counter()
            token = _outcome.set("internal")
            try:
                request = _decoded(decode, raw)
                if request is None:
                    await abort(context, InvalidRequest("body", "the bytes are not a trajplan.v1.PlanRequest"))
                return await inner(request, context)
            except asyncio.CancelledError:
                _outcome.set("client_disconnect")
                raise
            finally:
                metrics.observe_request("grpc", _outcome.get(), time.perf_counter() - start)
                _outcome.reset(token)

        return grpc.unary_unary_rpc_method_handler(
            timed, request_deserializer=None, response_serializer=handler.response_serializer
        )


def _decoded(decode: Callable[[bytes], Any], raw: bytes) -> Any:
    """The message `raw` decodes to, or None when it is not a valid encoding (any parse error)."""
    try:
        return decode(raw)
    except Exception:
        return None


# ---------------------------------------------------------------------------------------------- server


@dataclass
class GrpcServer:
    """A started-or-not grpc.aio server with its bound port and health servicer."""

    server: grpc.aio.Server
    port: int
    health: health.aio.HealthServicer

    async def start(self) -> None:
        await self.server.start()

    async def set_serving(self, serving: bool) -> None:
        status = (
            health_pb2.HealthCheckResponse.SERVING if serving else health_pb2.HealthCheckResponse.NOT_SERVING
        )
        for name in ("", SERVICE_NAME):
            await self.health.set(name, status)

    async def stop(self, grace_s: float | None) -> None:
        await self.server.stop(grace_s)


def max_reply_bytes(max_samples: int) -> int:
    """The largest PlanResponse [bytes] a plan within `max_samples` sample values can give: ≤ 12 bytes per value
    in each of the 4 sample series plus the times, with 64 MiB for the rest."""
    return 64 * 1024 * 1024 + 5 * 12 * max_samples


def create_server(
    service: PlanningService, metrics: Metrics, *, host: str, port: int, max_message_bytes: int,
    max_samples: int = DEFAULT_MAX_SAMPLES,
) -> GrpcServer:
    """A grpc.aio server (not started) bound to host:port (0 picks a free port) serving Planner, health and
    reflection. Health reports NOT_SERVING until `set_serving(True)`. Requests are at most `max_message_bytes`;
    replies may be as large as `max_samples` sample values need."""
    server = grpc.aio.server(
        interceptors=[MetricsInterceptor(metrics)],
        options=[
            ("grpc.max_receive_message_length", max_message_bytes),
            ("grpc.max_send_message_length", max(max_message_bytes, max_reply_bytes(max_samples))),
            ("grpc.so_reuseport", 0),
        ],
    )
    planner_pb2_grpc.add_PlannerServicer_to_server(PlannerServicer(service), server)
    health_servicer = health.aio.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable_server_reflection((SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    bound = server.add_insecure_port(f"{_host_for_grpc(host)}:{port}")
    if bound == 0:
        raise OSError(f"cannot bind gRPC to {host}:{port}")
    return GrpcServer(server, bound, health_servicer)


def _host_for_grpc(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host
