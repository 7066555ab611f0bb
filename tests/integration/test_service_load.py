"""Batching, overload, deadlines and draining on real servers with a real warm-start predictor (the heuristic's
intervals, batched). Requests are held inside inference on a gate (an event), never by sleeping."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor

import grpc
import httpx
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from service_harness import (
    REQUEST,
    HeuristicPredictor,
    RunningServer,
    long_request,
    metric_value,
    settings,
    wait_until,
)
from trajplan.api.grpc import request_from_dict, response_to_dict
from trajplan.api.proto import planner_pb2_grpc


def plan_rest(url: str, request: dict = REQUEST) -> httpx.Response:
    return httpx.post(f"{url}/plan", json=request, timeout=60)


@pytest.fixture
def pool() -> Iterator[ThreadPoolExecutor]:
    with ThreadPoolExecutor(max_workers=4) as executor:
        yield executor


def test_concurrent_requests_share_forward_passes() -> None:
    predictor = HeuristicPredictor()
    server = RunningServer(settings(max_wait_ms=50.0, max_batch_size=32), predictor).start()
    try:
        async def burst() -> list[httpx.Response]:
            async with httpx.AsyncClient(base_url=server.rest_url, timeout=60) as client:
                return await asyncio.gather(*(client.post("/plan", json=REQUEST) for _ in range(32)))

        responses = asyncio.run(burst())
        assert [r.status_code for r in responses] == [200] * 32
        assert {r.json()["warm_start"] for r in responses} == {"model"}
        assert {r.json()["model_version"] for r in responses} == {HeuristicPredictor.version}
        assert all(r.json()["timings_ms"]["inference"] > 0 for r in responses)
        text = httpx.get(f"{server.rest_url}/metrics").text
        passes = metric_value(text, "trajplan_inference_batch_size_count")
        assert metric_value(text, "trajplan_inference_batch_size_sum") == 32
        assert 1 <= passes < 32, f"{passes:g} forward passes for 32 requests"
        assert len(predictor.calls) == passes
        # a heuristic start on request, or the default ("auto", measured faster), bypasses the model
        omitted = {key: value for key, value in REQUEST.items() if key != "warm_start"}
        for request in (REQUEST | {"warm_start": "heuristic"}, omitted, REQUEST | {"warm_start": "auto"}):
            body = plan_rest(server.rest_url, request).json()
            assert body["warm_start"] == "heuristic" and body["model_version"] is None
            assert body["warm_start_note"] is None
    finally:
        server.stop()


@pytest.fixture
def gated() -> Iterator[tuple[RunningServer, threading.Event, HeuristicPredictor]]:
    gate = threading.Event()
    predictor = HeuristicPredictor(gate)
    server = RunningServer(settings(queue_size=1, max_wait_ms=0.0, retry_after_s=2.0), predictor).start()
    try:
        yield server, gate, predictor
    finally:
        gate.set()
        server.stop()


def test_full_queue_gives_503_and_resource_exhausted(gated, pool: ThreadPoolExecutor) -> None:
    server, gate, predictor = gated
    held: Future[httpx.Response] = pool.submit(plan_rest, server.rest_url)
    assert predictor.entered.wait(30)  # the one admitted request is inside the model
    refused = plan_rest(server.rest_url)
    assert refused.status_code == 503
    assert refused.headers["retry-after"] == "2"
    assert refused.json()["error"]["type"] == "overloaded"
    with grpc.insecure_channel(server.grpc_target) as channel, pytest.raises(grpc.RpcError) as caught:
        planner_pb2_grpc.PlannerStub(channel).Plan(request_from_dict(REQUEST), timeout=30)
    assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    gate.set()
    assert held.result(60).status_code == 200
    text = httpx.get(f"{server.rest_url}/metrics").text
    assert metric_value(text, "trajplan_rejections_total", {"reason": "overloaded"}) == 2
    assert metric_value(text, "trajplan_request_duration_seconds_count",
                        {"protocol": "grpc", "status": "overloaded"}) == 1


def test_expired_deadline_gives_504_and_deadline_exceeded() -> None:
    gate = threading.Event()
    predictor = HeuristicPredictor(gate)
    server = RunningServer(settings(max_wait_ms=0.0), predictor).start()
    try:
        # Held in the model past its own timeout_ms.
        late = plan_rest(server.rest_url, REQUEST | {"timeout_ms": 200})
        assert late.status_code == 504, late.text
        assert late.json()["error"]["type"] == "deadline_exceeded"
        with grpc.insecure_channel(server.grpc_target) as channel:
            stub = planner_pb2_grpc.PlannerStub(channel)
            with pytest.raises(grpc.RpcError) as caught:  # the request's timeout_ms
                stub.Plan(request_from_dict(REQUEST | {"timeout_ms": 200}), timeout=30)
            assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
            with pytest.raises(grpc.RpcError) as caught:  # the client's deadline, passed down
                stub.Plan(request_from_dict(REQUEST), timeout=0.3)
            assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED

        def counted() -> bool:
            text = httpx.get(f"{server.rest_url}/metrics").text
            return metric_value(text, "trajplan_rejections_total", {"reason": "deadline_exceeded"}) == 3

        wait_until(counted, what="three deadline rejections counted by the server")
        gate.set()
        assert plan_rest(server.rest_url).status_code == 200  # the service keeps serving
    finally:
        gate.set()
        server.stop()


def test_drain_refuses_new_requests_and_finishes_in_flight_ones(gated, pool: ThreadPoolExecutor) -> None:
    server, gate, predictor = gated
    held: Future[httpx.Response] = pool.submit(plan_rest, server.rest_url)
    assert predictor.entered.wait(30)
    assert server.loop is not None
    server.loop.call_soon_threadsafe(server.application.request_shutdown)
    wait_until(lambda: server.service.draining, what="drain to begin")

    ready = httpx.get(f"{server.rest_url}/readyz")
    assert ready.status_code == 503 and ready.json()["draining"] is True
    refused = plan_rest(server.rest_url)
    assert refused.status_code == 503 and refused.json()["error"]["type"] == "unavailable"
    assert "retry-after" in refused.headers
    with grpc.insecure_channel(server.grpc_target) as channel:
        with pytest.raises(grpc.RpcError) as caught:
            planner_pb2_grpc.PlannerStub(channel).Plan(request_from_dict(REQUEST), timeout=30)
        assert caught.value.code() == grpc.StatusCode.UNAVAILABLE
        status = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(service=""), timeout=10)
        assert status.status == health_pb2.HealthCheckResponse.NOT_SERVING

    gate.set()
    response = held.result(60)
    assert response.status_code == 200 and response.json()["warm_start"] == "model"
    server.stop()  # already shutting down: returns once the thread ends


def test_a_model_start_it_cannot_give_is_the_heuristic_with_the_reason() -> None:
    """Asked for the model on a path longer than it covers, the service plans from the heuristic and says why,
    over REST and gRPC alike; without a model loaded it says that instead."""
    with_model = RunningServer(settings(), HeuristicPredictor()).start()
    without = RunningServer(settings()).start()
    long_path = long_request(HeuristicPredictor.max_waypoints + 2) | {"warm_start": "model"}
    try:
        body = plan_rest(with_model.rest_url, long_path).json()
        assert body["warm_start"] == "heuristic" and body["model_version"] is None
        assert f"at most {HeuristicPredictor.max_waypoints} waypoints" in body["warm_start_note"]
        with grpc.insecure_channel(with_model.grpc_target) as channel:
            stub = planner_pb2_grpc.PlannerStub(channel)
            reply = response_to_dict(stub.Plan(request_from_dict(long_path), timeout=60))
        assert reply["warm_start_note"] == body["warm_start_note"]
        assert plan_rest(with_model.rest_url).json()["warm_start_note"] is None  # the model gave this one
        assert "no model is loaded" in plan_rest(without.rest_url).json()["warm_start_note"]
    finally:
        with_model.stop()
        without.stop()
