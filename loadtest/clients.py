"""REST and gRPC senders for the open-loop runner: `await send(i)` → (ok, status, sent_at), sent_at the loop time
[s] the request left (None: when the call began).

Requests are serialised once, up front, so the client's own CPU use per request stays small (it shares
the machine with the server in a one-box measurement)."""

from __future__ import annotations

import importlib
import json
import pkgutil
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from loadtest.http1 import Http1Pool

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
    """POST /plan over keep-alive HTTP/1.1 connections (`loadtest.http1`, at most `connections` open).
    ok = HTTP 200; status = the code; the third value is when the request's bytes were written (loop time [s]).

    Every request is serialised whole (head and body) up front, so a send is one socket write."""

    def __init__(
        self, target: str, requests: list[dict[str, Any]], *, connections: int = 64, timeout_s: float = 10.0
    ) -> None:
        if not requests:
            raise ValueError("no requests")
        self.url = rest_url(target)
        parts = urlsplit(self.url)
        self.tls = parts.scheme == "https"
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or (443 if self.tls else 80)
        path = parts.path + (f"?{parts.query}" if parts.query else "")
        self.messages = [_post(path, parts.netloc, json.dumps(r, separators=(",", ":")).encode()) for r in requests]
        self.connections = connections
        self.timeout_s = timeout_s
        self._pool: Http1Pool | None = None

    async def __aenter__(self) -> RestSender:
        self._pool = Http1Pool(self.host, self.port, tls=self.tls, max_connections=self.connections)
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.close()

    async def __call__(self, index: int) -> tuple[bool, str, float | None]:
        assert self._pool is not None, "use RestSender inside `async with`"
        status, sent = await self._pool.request(self.messages[index % len(self.messages)])
        return status == 200, str(status), sent

    def stats(self) -> dict[str, int]:
        """Connection counts for the summary: the cap, connections made, requests that waited for one."""
        pool = self._pool
        return {
            "max_connections": self.connections,
            "connections_made": pool.connections_made if pool else 0,
            "connection_waits": pool.connection_waits if pool else 0,
        }


def _post(path: str, host: str, body: bytes) -> bytes:
    head = (
        f"POST {path} HTTP/1.1\r\nhost: {host}\r\ncontent-type: application/json\r\n"
        f"content-length: {len(body)}\r\n\r\n"
    )
    return head.encode("ascii") + body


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

    async def __call__(self, index: int) -> tuple[bool, str, float | None]:
        """One Plan call; the third value is None (grpc does not say when its bytes left: the call's start)."""
        import grpc

        call = self._calls[index % len(self._calls)]
        try:
            await call(self.payloads[index % len(self.payloads)], timeout=self.timeout_s)
        except grpc.aio.AioRpcError as exc:
            return False, exc.code().name, None
        return True, "OK", None

    def stats(self) -> dict[str, int]:
        """Channel count for the summary."""
        return {"channels": self.channel_count}
