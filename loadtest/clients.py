"""REST and gRPC senders for the open-loop runner.

Request bodies are serialised once, up front, so the client's own CPU use per request stays small (it shares
the machine with the server in a one-box measurement)."""

from __future__ import annotations

import importlib
import json
import pkgutil
import socket
from typing import Any
from urllib.parse import urlsplit, urlunsplit

PLAN_METHOD = "/trajplan.v1.Planner/Plan"
PLANNER_SERVICE = "trajplan.v1.Planner"


def rest_url(target: str) -> str:
    """`http://host:port[/path]` or `host:port` → the POST /plan URL (path /plan unless one is given)."""
    if "://" not in target:
        target = f"http://{target}"
    parts = urlsplit(target)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ValueError(f"not an http(s) URL or host:port: {target!r}")
    path = parts.path if parts.path not in ("", "/") else "/plan"
    return urlunsplit((parts.scheme, parts.netloc, path, parts.query, ""))


def grpc_target(target: str) -> str:
    """`host:port`, `grpc://host:port` or `http://host:port` → `host:port` for a gRPC channel."""
    if "://" in target:
        parts = urlsplit(target)
        if not parts.netloc:
            raise ValueError(f"no host:port in {target!r}")
        return parts.netloc
    if ":" not in target:
        raise ValueError(f"gRPC target needs host:port, got {target!r}")
    return target


class RestSender:
    """POST /plan over keep-alive HTTP/1.1 connections (httpx async). ok = HTTP 200; status = the code."""

    def __init__(
        self, target: str, requests: list[dict[str, Any]], *, connections: int = 64, timeout_s: float = 10.0
    ) -> None:
        if not requests:
            raise ValueError("no requests")
        self.url = rest_url(target)
        self.bodies = [json.dumps(r, separators=(",", ":")).encode() for r in requests]
        self.connections = connections
        self.timeout_s = timeout_s
        self._client: Any = None

    async def __aenter__(self) -> RestSender:
        import httpx

        limits = httpx.Limits(max_connections=self.connections, max_keepalive_connections=self.connections)
        # TCP_NODELAY: httpx writes headers and body separately; with Nagle's algorithm against the server's
        # delayed ACK that adds ~40 ms to every other request on a keep-alive connection.
        transport = httpx.AsyncHTTPTransport(
            limits=limits, socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]
        )
        self._client = httpx.AsyncClient(
            timeout=httpx.Timeout(self.timeout_s),
            transport=transport,
            headers={"content-type": "application/json"},
        )
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._client.aclose()

    async def __call__(self, index: int) -> tuple[bool, str]:
        response = await self._client.post(self.url, content=self.bodies[index % len(self.bodies)])
        return response.status_code == 200, str(response.status_code)


def plan_messages() -> tuple[type, type]:
    """(request class, response class) of trajplan.v1.Planner/Plan from the stubs generated into
    trajplan.api.proto (found through the descriptor pool, whatever the generated module is called)."""
    from google.protobuf import descriptor_pool, message_factory

    package = importlib.import_module("trajplan.api.proto")
    for info in pkgutil.walk_packages(package.__path__, prefix="trajplan.api.proto."):
        if info.name.endswith("_pb2"):
            importlib.import_module(info.name)
    try:
        service = descriptor_pool.Default().FindServiceByName(PLANNER_SERVICE)
    except KeyError as exc:
        raise RuntimeError(f"no {PLANNER_SERVICE} among the stubs in trajplan.api.proto") from exc
    method = service.methods_by_name["Plan"]
    return (
        message_factory.GetMessageClass(method.input_type),
        message_factory.GetMessageClass(method.output_type),
    )


def to_grpc_dict(request: dict[str, Any]) -> dict[str, Any]:
    """REST request JSON → the gRPC mirror's JSON form: a waypoint is `{"positions": [...]}`, a per-joint limit
    override `{"values": [...]}`."""
    mirrored = dict(request)
    mirrored["waypoints"] = [{"positions": list(w)} for w in request["waypoints"]]
    if "limits" in request:
        mirrored["limits"] = {name: {"values": list(v)} for name, v in request["limits"].items()}
    return mirrored


class GrpcSender:
    """Unary Plan calls over `channels` grpc.aio channels, round robin. ok = OK; status = the code name.

    Requests are built with the generated message class and serialised once; the call passes those bytes and
    leaves responses undecoded (the client only needs the status).
    """

    def __init__(
        self, target: str, requests: list[dict[str, Any]], *, channels: int = 4, timeout_s: float = 10.0
    ) -> None:
        from google.protobuf import json_format

        if not requests:
            raise ValueError("no requests")
        request_cls, _ = plan_messages()
        self.target = grpc_target(target)
        self.payloads = [json_format.ParseDict(to_grpc_dict(r), request_cls()).SerializeToString() for r in requests]
        self.channel_count = max(1, channels)
        self.timeout_s = timeout_s
        self._channels: list[Any] = []
        self._calls: list[Any] = []

    async def __aenter__(self) -> GrpcSender:
        import grpc

        for _ in range(self.channel_count):
            # a distinct option per channel keeps grpc from sharing one subchannel (one TCP connection)
            channel = grpc.aio.insecure_channel(self.target, options=[("grpc.channel_id", len(self._channels))])
            self._channels.append(channel)
            self._calls.append(channel.unary_unary(PLAN_METHOD))
        return self

    async def __aexit__(self, *exc: object) -> None:
        for channel in self._channels:
            await channel.close()

    async def __call__(self, index: int) -> tuple[bool, str]:
        import grpc

        call = self._calls[index % len(self._calls)]
        try:
            await call(self.payloads[index % len(self.payloads)], timeout=self.timeout_s)
        except grpc.aio.AioRpcError as exc:
            return False, exc.code().name
        return True, "OK"
