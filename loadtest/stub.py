"""Trivial stub planners for measuring the load generator itself (never the service): they answer every Plan with
one fixed response and do no work, so whatever limits a run against them is the client.

`python -m loadtest.stub --protocol rest --port 18100` (or `--protocol grpc`) serves until interrupted and prints
`listening on 127.0.0.1:PORT` once bound (port 0 picks a free one).

REST: a bare asyncio HTTP/1.1 server (keep-alive, pipelining, Content-Length bodies only) that answers any request
with 200 and a fixed plan JSON. gRPC: a grpc.aio server whose `trajplan.v1.Planner/Plan` handler returns fixed
bytes without decoding the request.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
from typing import Any

PLAN_JSON = json.dumps(
    {"status": "optimal", "duration": 1.0, "degree": 5, "knots": [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]},
    separators=(",", ":"),
).encode()
_HEAD_END = b"\r\n\r\n"
_MAX_HEAD_BYTES = 64 * 1024


def http_response(body: bytes = PLAN_JSON) -> bytes:
    """The whole fixed HTTP/1.1 200 response (headers and `body`)."""
    head = f"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {len(body)}\r\n\r\n"
    return head.encode() + body


class _HttpProtocol(asyncio.Protocol):
    """One connection: answers each complete request (head plus Content-Length body) with the fixed response."""

    def __init__(self, response: bytes, counter: list[int]) -> None:
        self.response = response
        self.counter = counter
        self.buffer = bytearray()
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport

    def data_received(self, data: bytes) -> None:
        assert self.transport is not None
        self.buffer += data
        replies = 0
        while True:
            end = self.buffer.find(_HEAD_END)
            if end < 0:
                if len(self.buffer) > _MAX_HEAD_BYTES:
                    self.transport.close()
                return self._reply(replies)
            length = _content_length(bytes(self.buffer[:end]))
            total = end + len(_HEAD_END) + length
            if len(self.buffer) < total:
                return self._reply(replies)
            del self.buffer[:total]
            replies += 1

    def _reply(self, replies: int) -> None:
        if replies and self.transport is not None:
            self.counter[0] += replies
            self.transport.write(self.response * replies)


def _content_length(head: bytes) -> int:
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            return int(value.strip())
    return 0


async def start_rest(host: str = "127.0.0.1", port: int = 0) -> tuple[asyncio.Server, int, list[int]]:
    """Start the REST stub on the running loop: (server, bound port, [requests answered])."""
    loop = asyncio.get_running_loop()
    counter = [0]
    response = http_response()
    server = await loop.create_server(lambda: _HttpProtocol(response, counter), host, port, backlog=4096)
    return server, server.sockets[0].getsockname()[1], counter


async def start_grpc(host: str = "127.0.0.1", port: int = 0) -> tuple[Any, int, list[int]]:
    """Start the gRPC stub (grpc.aio) on the running loop: (server, bound port, [calls answered])."""
    import grpc

    from loadtest.clients import plan_messages

    _, response_cls = plan_messages()
    payload = response_cls(status="optimal", degree=5, duration=1.0).SerializeToString()
    counter = [0]

    async def plan(request: bytes, context: Any) -> bytes:
        counter[0] += 1
        return payload

    handler = grpc.method_handlers_generic_handler(
        "trajplan.v1.Planner", {"Plan": grpc.unary_unary_rpc_method_handler(plan)}
    )
    server = grpc.aio.server()
    server.add_generic_rpc_handlers((handler,))
    bound = server.add_insecure_port(f"{host}:{port}")
    await server.start()
    return server, bound, counter


async def _serve(protocol: str, host: str, port: int) -> None:
    if protocol == "rest":
        server, bound, _ = await start_rest(host, port)
        print(f"listening on {host}:{bound}", flush=True)
        async with server:
            await server.serve_forever()
    else:
        grpc_server, bound, _ = await start_grpc(host, port)
        print(f"listening on {host}:{bound}", flush=True)
        await grpc_server.wait_for_termination()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m loadtest.stub", description=__doc__)
    parser.add_argument("--protocol", choices=("rest", "grpc"), default="rest")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0)
    args = parser.parse_args(argv)
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(_serve(args.protocol, args.host, args.port))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
