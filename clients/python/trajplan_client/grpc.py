"""gRPC clients of trajplan: `GrpcClient` (a grpc channel) and `AsyncGrpcClient` (grpc.aio).

Each RPC is looked up in the committed `trajplan.v1` stubs' service descriptor and its messages are built from
the contract's JSON (`trajplan_client.wire`), so the gRPC clients return the same objects as the REST ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import grpc
from google.protobuf import json_format
from google.protobuf.message import Message
from google.protobuf.message_factory import GetMessageClass

from trajplan_client import wire
from trajplan_client.errors import TrajplanClientError, error_from_rpc
from trajplan_client.models import (
    PlanFrontRequest,
    PlanFrontResponse,
    PlanRequest,
    PlanResponse,
    Robot,
    robots_from_json,
)
from trajplan_client.proto import planner_pb2
from trajplan_client.retry import RetryPolicy, call_with_retries, call_with_retries_async

SERVICE = planner_pb2.DESCRIPTOR.services_by_name["Planner"]
DEFAULT_TIMEOUT_S = 30.0
# Replies with many samples pass grpc's 4 MB default (the server allows up to max_samples values).
DEFAULT_OPTIONS: tuple[tuple[str, Any], ...] = (("grpc.max_receive_message_length", -1),)
ChannelOptions = Sequence[tuple[str, Any]]


class _Rpc:
    """One unary RPC of `trajplan.v1.Planner`: its path and message classes."""

    def __init__(self, name: str) -> None:
        method = SERVICE.methods_by_name.get(name)
        if method is None:
            raise TrajplanClientError(f"the client's trajplan.v1 stubs have no rpc {name}; this client predates it")
        self.path = f"/{SERVICE.full_name}/{name}"
        self.request_class: type[Message] = GetMessageClass(method.input_type)
        self.response_class: type[Message] = GetMessageClass(method.output_type)

    def message(self, body: dict[str, Any]) -> Message:
        try:
            return wire.to_message(body, self.request_class)
        except json_format.ParseError as exc:
            raise TrajplanClientError(f"cannot send over gRPC (the client's stubs predate this field?): {exc}") from exc

    def bind(self, channel: grpc.Channel | grpc.aio.Channel) -> Any:
        return channel.unary_unary(
            self.path,
            request_serializer=self.request_class.SerializeToString,
            response_deserializer=self.response_class.FromString,
        )


def _channel_options(options: ChannelOptions) -> list[tuple[str, Any]]:
    return [*DEFAULT_OPTIONS, *options]


class GrpcClient:
    """Blocking client of a trajplan server's gRPC API at `target` (e.g. "localhost:50051").

    `timeout_s` [s] is each call's deadline; `retry` says how RESOURCE_EXHAUSTED and UNAVAILABLE are retried;
    `credentials` makes the channel secure; `options` are added to grpc's channel options. Raises the exceptions
    of `trajplan_client.errors`. Use as a context manager, or call `close()`.
    """

    def __init__(
        self, target: str, *, timeout_s: float = DEFAULT_TIMEOUT_S, retry: RetryPolicy | None = None,
        credentials: grpc.ChannelCredentials | None = None, options: ChannelOptions = (),
    ) -> None:
        self.timeout_s = timeout_s
        self.retry = retry or RetryPolicy()
        opts = _channel_options(options)
        self._channel = (grpc.secure_channel(target, credentials, options=opts) if credentials is not None
                         else grpc.insecure_channel(target, options=opts))

    def plan(self, request: PlanRequest) -> PlanResponse:
        """`Plan`: the trajectory through the request's waypoints (or poses)."""
        return PlanResponse.from_json(self._call("Plan", request.to_json()))

    def plan_front(self, request: PlanFrontRequest) -> PlanFrontResponse:
        """`PlanFront`: one plan per jerk weight, and their time-jerk front."""
        return PlanFrontResponse.from_json(self._call("PlanFront", request.to_json()))

    def robots(self) -> list[Robot]:
        """`ListRobots`: the robot profiles the server plans for."""
        return robots_from_json(self._call("ListRobots", {}))

    def _call(self, name: str, body: dict[str, Any]) -> dict[str, Any]:
        rpc = _Rpc(name)
        message, call = rpc.message(body), rpc.bind(self._channel)

        def attempt() -> dict[str, Any]:
            try:
                return wire.to_json(call(message, timeout=self.timeout_s))
            except grpc.RpcError as exc:
                raise error_from_rpc(exc) from None

        return call_with_retries(self.retry, attempt)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> GrpcClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncGrpcClient:
    """The grpc.aio twin of `GrpcClient`: the same methods, awaited. Create it inside the event loop it is
    used in."""

    def __init__(
        self, target: str, *, timeout_s: float = DEFAULT_TIMEOUT_S, retry: RetryPolicy | None = None,
        credentials: grpc.ChannelCredentials | None = None, options: ChannelOptions = (),
    ) -> None:
        self.timeout_s = timeout_s
        self.retry = retry or RetryPolicy()
        opts = _channel_options(options)
        self._channel = (grpc.aio.secure_channel(target, credentials, options=opts) if credentials is not None
                         else grpc.aio.insecure_channel(target, options=opts))

    async def plan(self, request: PlanRequest) -> PlanResponse:
        """`Plan`: the trajectory through the request's waypoints (or poses)."""
        return PlanResponse.from_json(await self._call("Plan", request.to_json()))

    async def plan_front(self, request: PlanFrontRequest) -> PlanFrontResponse:
        """`PlanFront`: one plan per jerk weight, and their time-jerk front."""
        return PlanFrontResponse.from_json(await self._call("PlanFront", request.to_json()))

    async def robots(self) -> list[Robot]:
        """`ListRobots`: the robot profiles the server plans for."""
        return robots_from_json(await self._call("ListRobots", {}))

    async def _call(self, name: str, body: dict[str, Any]) -> dict[str, Any]:
        rpc = _Rpc(name)
        message, call = rpc.message(body), rpc.bind(self._channel)

        async def attempt() -> dict[str, Any]:
            try:
                return wire.to_json(await call(message, timeout=self.timeout_s))
            except grpc.RpcError as exc:
                raise error_from_rpc(exc) from None

        return await call_with_retries_async(self.retry, attempt)

    async def close(self) -> None:
        await self._channel.close()

    async def __aenter__(self) -> AsyncGrpcClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
