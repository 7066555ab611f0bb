"""The gRPC adapter: a grpc.aio server factory with the `trajplan.v1.Planner` servicer, health, reflection and a
metrics interceptor. Messages are translated to the same request / response dicts the REST adapter uses, and
errors are mapped through the one table in `trajplan.api.errors`."""

from __future__ import annotations

import asyncio
import contextvars
import logging
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, NoReturn, TypeVar

import grpc
from google.protobuf.message import Message
from google.protobuf.unknown_fields import UnknownFieldSet
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from trajplan.api.errors import INTERNAL_MESSAGE, codes_for, retry_after_s
from trajplan.api.proto import planner_pb2, planner_pb2_grpc
from trajplan.api.schemas import parse_front_request, parse_request
from trajplan.core.end_states import STATE_FIELDS, STATE_PARTS
from trajplan.core.feasibility import SAMPLE_SERIES
from trajplan.core.problem import DEFAULT_MAX_SAMPLES, LIMIT_FIELDS
from trajplan.errors import InvalidRequest, TrajplanError
from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService

log = logging.getLogger(__name__)
SERVICE_NAME = planner_pb2.DESCRIPTOR.services_by_name["Planner"].full_name  # "trajplan.v1.Planner"
PLAN_METHOD = f"/{SERVICE_NAME}/Plan"
FRONT_METHOD = f"/{SERVICE_NAME}/PlanFront"
# The request message of each RPC the interceptor times (and decodes itself).
REQUEST_TYPES: dict[str, type[Message]] = {
    PLAN_METHOD: planner_pb2.PlanRequest, FRONT_METHOD: planner_pb2.PlanFrontRequest
}
ERROR_TYPE_KEY = "trajplan-error-type"
ERROR_FIELD_KEY = "trajplan-error-field"
ERROR_RETRY_AFTER_KEY = "trajplan-retry-after-s"  # seconds, as REST's Retry-After (not rounded up)
# The service's deadline is this much before the client's, so the client gets the server's DEADLINE_EXCEEDED
# (and the server counts it) rather than racing its own timer.
DEADLINE_MARGIN_S = 0.02
_OPTIONAL_SCALARS = (
    "robot", "jerk_weight", "warm_start", "refine", "sample_rate_hz", "timeout_ms", "knots_per_interval",
    "sample_format",
)

# Outcome of the current RPC ("ok" or an error kind), set by the servicer and read by the interceptor.
_outcome: contextvars.ContextVar[str] = contextvars.ContextVar("trajplan_grpc_outcome", default="internal")


# ---------------------------------------------------------------------------------------------- translation


def _scalars(message_type: type[Message]) -> tuple[str, ...]:
    """The optional scalars of PlanRequest that `message_type` (PlanRequest or its mirror PlanFrontRequest) has."""
    return tuple(name for name in _OPTIONAL_SCALARS if name in message_type.DESCRIPTOR.fields_by_name)


def request_to_dict(message: planner_pb2.PlanRequest | planner_pb2.PlanFrontRequest) -> dict[str, Any]:
    """A PlanRequest (or the PlanRequest fields of a PlanFrontRequest) → the REST JSON request object (absent
    optional fields are left out)."""
    data: dict[str, Any] = {}
    if message.waypoints:  # proto3 cannot tell an empty list from none: empty is absent
        data["waypoints"] = [list(w.positions) for w in message.waypoints]
    if message.poses:
        data["poses"] = [{"position": list(p.position), "orientation": list(p.orientation)} for p in message.poses]
    if message.HasField("seed"):
        data["seed"] = list(message.seed.values)
    for name in _scalars(type(message)):
        if message.HasField(name):
            data[name] = getattr(message, name)
    if message.HasField("limits"):
        data["limits"] = _joint_values_to_dict(message.limits, LIMIT_FIELDS)
    for name in STATE_FIELDS:
        if message.HasField(name):
            data[name] = _joint_values_to_dict(getattr(message, name), STATE_PARTS)
    return data


def _joint_values_to_dict(message: Any, names: tuple[str, ...]) -> dict[str, list[float]]:
    """The JointValues fields of `message` that are set → {name: values}."""
    return {name: list(getattr(message, name).values) for name in names if message.HasField(name)}


def _joint_values_from_dict(data: dict[str, Any]) -> dict[str, planner_pb2.JointValues]:
    return {name: planner_pb2.JointValues(values=values) for name, values in data.items() if values is not None}


def front_request_to_dict(message: planner_pb2.PlanFrontRequest) -> dict[str, Any]:
    """A PlanFrontRequest → the REST JSON front request. PlanRequest's `jerk_weight` (field 3, reserved here)
    sent anyway is kept, so that it is refused by name as over REST."""
    data = request_to_dict(message) | {"jerk_weights": list(message.jerk_weights)}
    jerk_weight = planner_pb2.PlanRequest.DESCRIPTOR.fields_by_name["jerk_weight"].number
    unknown = UnknownFieldSet(message)
    if any(unknown[i].field_number == jerk_weight for i in range(len(unknown))):
        data["jerk_weight"] = None
    return data


def request_from_dict(data: dict[str, Any]) -> planner_pb2.PlanRequest:
    """A REST JSON request object → a PlanRequest message (for clients and tests)."""
    return planner_pb2.PlanRequest(**_request_fields(planner_pb2.PlanRequest, data))


def front_request_from_dict(data: dict[str, Any]) -> planner_pb2.PlanFrontRequest:
    """A REST JSON front request → a PlanFrontRequest message (for clients and tests; `jerk_weight` has no
    field there and is left out)."""
    fields = _request_fields(planner_pb2.PlanFrontRequest, data)
    return planner_pb2.PlanFrontRequest(**fields, jerk_weights=data.get("jerk_weights", []))


def _request_fields(message_type: type[Message], data: dict[str, Any]) -> dict[str, Any]:
    fields: dict[str, Any] = {k: data[k] for k in _scalars(message_type) if data.get(k) is not None}
    fields["waypoints"] = [planner_pb2.Waypoint(positions=row) for row in data.get("waypoints") or []]
    fields["poses"] = [
        planner_pb2.Pose(position=pose["position"], orientation=pose["orientation"]) for pose in data.get("poses") or []
    ]
    if data.get("seed") is not None:
        fields["seed"] = planner_pb2.JointValues(values=data["seed"])
    if data.get("limits") is not None:
        fields["limits"] = planner_pb2.Limits(**_joint_values_from_dict(data["limits"]))
    for name in STATE_FIELDS:
        if data.get(name) is not None:
            fields[name] = planner_pb2.JointState(**_joint_values_from_dict(data[name]))
    return fields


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
        fill_samples(message.samples, samples)
    return message


def fill_samples(target: planner_pb2.Samples, samples: dict[str, Any]) -> None:
    """Write either samples shape of the response dict (arrays, or a joint trajectory) into `target`, in place
    (a reply's samples can be millions of values: no copy)."""
    if "points" in samples:
        target.joint_trajectory.joint_names.extend(samples["joint_names"])
        target.joint_trajectory.points.extend(planner_pb2.JointTrajectoryPoint(**p) for p in samples["points"])
        return
    target.t.extend(samples["t"])
    for name in SAMPLE_SERIES:
        getattr(target, name).extend(planner_pb2.JointValues(values=row) for row in samples[name])


def samples_to_dict(message: planner_pb2.Samples) -> dict[str, Any]:
    """A Samples message → the response dict's samples, in whichever shape the message holds."""
    if message.HasField("joint_trajectory"):
        trajectory = message.joint_trajectory
        points = [
            {"time_from_start": p.time_from_start, "positions": list(p.positions), "velocities": list(p.velocities),
             "accelerations": list(p.accelerations)}
            for p in trajectory.points
        ]
        return {"joint_names": list(trajectory.joint_names), "points": points}
    series = {name: [list(row.values) for row in getattr(message, name)] for name in SAMPLE_SERIES}
    return {"t": list(message.t)} | series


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
        data["samples"] = samples_to_dict(message.samples)
    return data


def front_response_from_dict(data: dict[str, Any]) -> planner_pb2.PlanFrontResponse:
    """The response dict of `PlanningService.plan_front` → a PlanFrontResponse message."""
    return planner_pb2.PlanFrontResponse(
        plans=[response_from_dict(plan) for plan in data["plans"]],
        front=[planner_pb2.FrontPoint(**point) for point in data["front"]],
    )


def front_response_to_dict(message: planner_pb2.PlanFrontResponse) -> dict[str, Any]:
    """A PlanFrontResponse → the REST JSON front response (for clients and tests)."""
    return {
        "plans": [response_to_dict(plan) for plan in message.plans],
        "front": [{"jerk_weight": p.jerk_weight, "duration": p.duration, "jerk": p.jerk} for p in message.front],
    }


_ROBOT_LIMITS = ("position_lower", "position_upper", "velocity", "acceleration", "jerk")
_UNBOUNDED = {"position_lower": -math.inf, "position_upper": math.inf}  # REST's null bound (the proto's comment)


def robots_from_dict(data: dict[str, Any]) -> planner_pb2.ListRobotsResponse:
    """The GET /robots body (`PlanningService.robot_list`) → a ListRobotsResponse; a null position bound → ±inf."""
    robots = []
    for entry in data["robots"]:
        limits = {
            name: [_UNBOUNDED[name] if value is None else value for value in entry["limits"][name]]
            for name in _ROBOT_LIMITS
        }
        robots.append(planner_pb2.RobotInfo(
            name=entry["name"], dof=entry["dof"], joint_names=entry["joint_names"],
            limits=planner_pb2.RobotLimits(**limits), model_version=entry["model_version"],
        ))
    return planner_pb2.ListRobotsResponse(robots=robots)


def robots_to_dict(message: planner_pb2.ListRobotsResponse) -> dict[str, Any]:
    """A ListRobotsResponse → the GET /robots JSON body (an infinite position bound → null)."""
    return {"robots": [
        {
            "name": info.name,
            "dof": info.dof,
            "joint_names": list(info.joint_names),
            "limits": {
                name: [None if name in _UNBOUNDED and math.isinf(v) else v for v in getattr(info.limits, name)]
                for name in _ROBOT_LIMITS
            },
            "model_version": info.model_version if info.HasField("model_version") else None,
        }
        for info in message.robots
    ]}


# ---------------------------------------------------------------------------------------------- servicer


class PlannerServicer(planner_pb2_grpc.PlannerServicer):
    """`trajplan.v1.Planner`: the call's deadline is passed down to the service."""

    def __init__(self, service: PlanningService) -> None:
        self.service = service

    async def Plan(  # noqa: N802 - the RPC's name
        self, request: planner_pb2.PlanRequest, context: grpc.aio.ServicerContext
    ) -> planner_pb2.PlanResponse:
        async def answer(deadline: float | None) -> planner_pb2.PlanResponse:
            call = parse_request(request_to_dict(request)).plan_call()
            return response_from_dict(await self.service.plan(call, deadline=deadline, margin_s=DEADLINE_MARGIN_S))

        return await _served("Plan", context, answer)

    async def PlanFront(  # noqa: N802 - the RPC's name
        self, request: planner_pb2.PlanFrontRequest, context: grpc.aio.ServicerContext
    ) -> planner_pb2.PlanFrontResponse:
        async def answer(deadline: float | None) -> planner_pb2.PlanFrontResponse:
            call = parse_front_request(front_request_to_dict(request)).front_call()
            result = await self.service.plan_front(call, deadline=deadline, margin_s=DEADLINE_MARGIN_S)
            return front_response_from_dict(result)

        return await _served("PlanFront", context, answer)

    async def ListRobots(  # noqa: N802 - the RPC's name
        self, request: planner_pb2.ListRobotsRequest, context: grpc.aio.ServicerContext
    ) -> planner_pb2.ListRobotsResponse:
        async def answer(deadline: float | None) -> planner_pb2.ListRobotsResponse:
            return robots_from_dict(self.service.robot_list())

        return await _served("ListRobots", context, answer)


ReplyT = TypeVar("ReplyT")


async def _served(
    name: str, context: grpc.aio.ServicerContext, answer: Callable[[float | None], Awaitable[ReplyT]]
) -> ReplyT:
    """`answer(deadline)` with the call's deadline (time.monotonic() [s], None without one); its TrajplanError
    ends the call with the table's code, anything else as an internal error whose details are only logged."""
    remaining = context.time_remaining()
    deadline = time.monotonic() + remaining if remaining is not None else None
    try:
        reply = await answer(deadline)
    except TrajplanError as exc:
        await abort(context, exc)
    except Exception:  # a bug, not the input: logged, and the client learns nothing of the internals
        log.exception("%s failed", name)
        await abort(context, TrajplanError(INTERNAL_MESSAGE))
    _outcome.set("ok")
    return reply


async def abort(context: grpc.aio.ServicerContext, error: TrajplanError) -> NoReturn:
    """End the RPC with the table's code for `error`; its type (and field, or the seconds to wait before a retry)
    go in the trailing metadata."""
    _outcome.set(error.kind)
    metadata = [(ERROR_TYPE_KEY, error.kind)]
    if error.field is not None:
        metadata.append((ERROR_FIELD_KEY, error.field))
    retry = retry_after_s(error)
    if retry is not None:
        metadata.append((ERROR_RETRY_AFTER_KEY, f"{retry:g}"))
    context.set_trailing_metadata(tuple(metadata))
    await context.abort(codes_for(error).grpc_code, error.message)
    raise AssertionError("grpc's abort returned")  # it raises; this tells the type checker


class MetricsInterceptor(grpc.aio.ServerInterceptor):
    """Records `trajplan_request_duration_seconds{protocol="grpc", status}` for every Plan and PlanFront call, and
    decodes its request itself so that bytes that are no such request end as INVALID_ARGUMENT (grpc's own
    decoding would answer UNKNOWN). A call the client cancels is counted as `client_disconnect`."""

    def __init__(self, metrics: Metrics) -> None:
        self.metrics = metrics

    async def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], Awaitable[grpc.RpcMethodHandler]],
        handler_call_details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler:
        handler = await continuation(handler_call_details)
        request_type = REQUEST_TYPES.get(handler_call_details.method)
        if handler is None or request_type is None or handler.unary_unary is None:
            return handler
        inner = handler.unary_unary
        decode = handler.request_deserializer or request_type.FromString
        expected = request_type.DESCRIPTOR.full_name
        metrics = self.metrics

        async def timed(raw: bytes, context: grpc.aio.ServicerContext) -> Any:
            start = time.perf_counter()
            token = _outcome.set("internal")
            try:
                request = _decoded(decode, raw)
                if request is None:
                    await abort(context, InvalidRequest("body", f"the bytes are not a {expected}"))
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
    in each of the 4 sample series plus the times, with 64 MiB for the rest (a joint trajectory, 3 series and the
    times per point, is smaller)."""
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
