"""The SQP worker pool inside a real server: a worker killed with kill -9 is replaced and the request it held is
retried; a plan past its deadline is abandoned (its worker killed and replaced) and the caller gets 504; gRPC
health reports NOT_SERVING while the only worker is being replaced, as /readyz does."""

from __future__ import annotations

import contextlib
import gc
import os
import signal
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import grpc
import httpx
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from service_harness import REQUEST, RunningServer, long_request, metric_value, settings, wait_until


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings(abandon_grace_ms=0.0)).start()
    yield running
    running.stop()


def plan(server: RunningServer, request: dict = REQUEST) -> httpx.Response:
    return httpx.post(f"{server.rest_url}/plan", json=request, timeout=60)


def restarts(server: RunningServer, reason: str) -> float:
    text = httpx.get(f"{server.rest_url}/metrics").text
    return metric_value(text, "trajplan_worker_restarts_total", {"reason": reason})


def test_the_servers_startup_objects_are_frozen(server: RunningServer) -> None:
    # the server runs in this process: its start froze what was alive (no full collection scans it again)
    assert gc.get_freeze_count() > 10_000
    assert plan(server).status_code == 200


def test_killed_idle_worker_is_replaced_and_later_requests_succeed(server: RunningServer) -> None:
    pool = server.service.pool
    (old_pid,) = pool.pids()
    before = restarts(server, "crash")
    os.kill(old_pid, signal.SIGKILL)
    wait_until(lambda: restarts(server, "crash") == before + 1, what="the dead worker to be noticed")
    response = plan(server)  # waits for the replacement if it is still starting
    assert response.status_code == 200, response.text
    (new_pid,) = pool.pids()
    assert new_pid != old_pid
    for _ in range(3):
        assert plan(server).status_code == 200


def test_grpc_health_is_not_serving_while_the_only_worker_is_replaced(server: RunningServer) -> None:
    serving, not_serving = health_pb2.HealthCheckResponse.SERVING, health_pb2.HealthCheckResponse.NOT_SERVING
    (old_pid,) = server.service.pool.pids()
    seen: list[int] = []
    with grpc.insecure_channel(server.grpc_target) as channel:
        stream = health_pb2_grpc.HealthStub(channel).Watch(
            health_pb2.HealthCheckRequest(service="trajplan.v1.Planner"), timeout=60
        )
        for reply in stream:  # the first reply is the current status, then one per change
            seen.append(reply.status)
            if len(seen) == 1:
                os.kill(old_pid, signal.SIGKILL)
            if seen[-1] == serving and not_serving in seen:
                stream.cancel()
                break
    assert seen[0] == serving and not_serving in seen and seen[-1] == serving, seen
    assert old_pid not in server.service.pool.pids()
    assert httpx.get(f"{server.rest_url}/readyz").status_code == 200


def test_request_held_by_a_killed_worker_is_retried_once(server: RunningServer) -> None:
    pool = server.service.pool
    before = restarts(server, "crash")
    with ThreadPoolExecutor(max_workers=1) as executor:
        held = executor.submit(plan, server, long_request())
        wait_until(lambda: pool.busy_workers == 1, what="the worker to take the request")
        (pid,) = pool.pids()
        os.kill(pid, signal.SIGKILL)
        response = held.result(60)
    assert response.status_code == 200, response.text  # retried on the replacement
    assert restarts(server, "crash") == before + 1
    assert plan(server).status_code == 200


def test_a_long_plan_stops_at_its_deadline_with_a_feasible_answer(server: RunningServer) -> None:
    """timeout_ms is honoured by the SQP itself: its best feasible iterate comes back in time, no worker dies."""
    before = restarts(server, "deadline")
    request = long_request(200) | {"timeout_ms": 400}
    response = plan(server, request)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["status"] in ("feasible", "optimal")
    assert restarts(server, "deadline") == before


def test_plan_past_its_deadline_is_abandoned_and_its_worker_replaced(server: RunningServer) -> None:
    pool = server.service.pool
    before = restarts(server, "deadline")
    (pid,) = pool.pids()
    # The SQP stops at its own deadline; a worker that cannot answer (here: stopped) is what gets abandoned.
    os.kill(pid, signal.SIGSTOP)
    try:
        response = plan(server, long_request() | {"timeout_ms": 200})
    finally:
        with contextlib.suppress(ProcessLookupError):  # already killed for holding its plan past the deadline
            os.kill(pid, signal.SIGCONT)
    assert response.status_code == 504, response.text
    assert response.json()["error"]["type"] == "deadline_exceeded"
    wait_until(lambda: restarts(server, "deadline") == before + 1, what="the busy worker to be killed")
    assert pid not in pool.pids()
    assert plan(server).status_code == 200
    ready = httpx.get(f"{server.rest_url}/readyz")
    assert ready.status_code == 200
