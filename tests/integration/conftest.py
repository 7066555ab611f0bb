"""Clients of the module's `server` fixture (each service test module starts its own server, on port 0)."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import grpc
import httpx
import pytest
from service_harness import RunningServer
from trajplan.api.proto import planner_pb2_grpc


@pytest.fixture(scope="module")
def rest(server: RunningServer) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.rest_url, timeout=30) as client:
        yield client


@pytest.fixture(scope="module")
def stub(server: RunningServer) -> Iterator[planner_pb2_grpc.PlannerStub]:
    with grpc.insecure_channel(server.grpc_target) as channel:
        yield planner_pb2_grpc.PlannerStub(channel)


@pytest.fixture(scope="module")
def gate() -> threading.Event:
    """Open: the modules' HeuristicPredictor answers at once; a test clears it to hold requests in the model's
    forward pass, and sets it again."""
    opened = threading.Event()
    opened.set()
    return opened

