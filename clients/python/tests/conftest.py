"""One real `trajplan serve` for the client tests (the integration harness's `serve_process`), and `client`: each
test that takes it runs once per client (REST and gRPC, blocking and asyncio) against that server.

The server has one SQP worker and room for one request at a time, so that a long plan in flight makes the next
request a real overload (503 / RESOURCE_EXHAUSTED with a retry delay of 1 s). A Pareto front is admitted as one
plan per jerk weight against the queue size, so a front of more than one weight needs `roomy_client`: the same
clients against a second server (started only when a test asks for it) with room for FRONT_QUEUE_SIZE plans."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from trajplan_client import AsyncGrpcClient, AsyncRestClient, GrpcClient, RestClient

from tests.integration.service_harness import ServedProcess, serve_process

SERVER_ENV = {
    "TRAJPLAN_WORKERS": "1",
    "TRAJPLAN_QUEUE_SIZE": "1",
    "TRAJPLAN_RETRY_AFTER_S": "1",
    "TRAJPLAN_WARM_START_MODEL": "false",
}
RETRY_AFTER_S = 1.0
FRONT_QUEUE_SIZE = 8  # plans admitted at once by the roomy server: a front of up to 8 jerk weights
ROOMY_SERVER_ENV = SERVER_ENV | {"TRAJPLAN_QUEUE_SIZE": str(FRONT_QUEUE_SIZE)}
CLIENT_KINDS = ("rest", "grpc", "rest-async", "grpc-async")
_CLASSES: dict[str, Any] = {
    "rest": RestClient, "grpc": GrpcClient, "rest-async": AsyncRestClient, "grpc-async": AsyncGrpcClient,
}


@pytest.fixture(scope="session")
def server() -> Iterator[ServedProcess]:
    with serve_process(SERVER_ENV) as served:
        yield served


@pytest.fixture(scope="session")
def roomy_server() -> Iterator[ServedProcess]:
    with serve_process(ROOMY_SERVER_ENV) as served:
        yield served


@dataclass
class ClientCall:
    """Calls one method of a fresh client of `kind` (blocking, or awaited in its own event loop)."""

    kind: str
    server: ServedProcess

    @property
    def protocol(self) -> str:
        return self.kind.split("-")[0]

    def target(self, port: int | None = None) -> str:
        """The server's address for this protocol, or that of `port` on the loopback."""
        if port is not None:
            return f"http://127.0.0.1:{port}" if self.protocol == "rest" else f"127.0.0.1:{port}"
        return self.server.rest_url if self.protocol == "rest" else self.server.grpc_target

    def __call__(self, method: str, *args: Any, port: int | None = None, **options: Any) -> Any:
        """`client.method(*args)` on a new client of this kind; `options` go to the client's constructor."""
        cls = _CLASSES[self.kind]
        if not self.kind.endswith("-async"):
            with cls(self.target(port), **options) as client:
                return getattr(client, method)(*args)

        async def run() -> Any:
            async with cls(self.target(port), **options) as client:
                return await getattr(client, method)(*args)

        return asyncio.run(run())


@pytest.fixture(params=CLIENT_KINDS)
def client(request: pytest.FixtureRequest, server: ServedProcess) -> ClientCall:
    return ClientCall(request.param, server)


@pytest.fixture(params=CLIENT_KINDS)
def roomy_client(request: pytest.FixtureRequest, roomy_server: ServedProcess) -> ClientCall:
    """`client`, against the server with room for FRONT_QUEUE_SIZE plans at once."""
    return ClientCall(request.param, roomy_server)


@pytest.fixture
def closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port
