"""The Pareto front (`POST /front`, gRPC `PlanFront`) against a real server on port 0 with two SQP workers: the
plans in the weights' order, each passing the independent evaluator, a non-dominated front that matches them, one
forward pass for all weights, the plans spread over the workers, and the whole call's errors (a plan that fails,
the deadline, overload) through the error table on both protocols. The bad inputs are rows of
test_hostile_input.py."""

from __future__ import annotations

import concurrent.futures
import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from typing import Any

import grpc
import httpx
import numpy as np
import pytest
from service_harness import HeuristicPredictor, RunningServer, long_request, metric_value, settings, wait_until
from trajplan.api.grpc import front_request_from_dict, front_response_to_dict
from trajplan.api.proto import planner_pb2_grpc
from trajplan.core.front import dominates
from trajplan.core.robot import RobotProfile
from trajplan.errors import InfeasibleProblem

from tests.evaluator import check_response

QUEUE_SIZE = 8
WEIGHTS = [0.9, 0.1, 0.5, 0.3, 0.7]  # not sorted: the plans must come back in this order
PATH = long_request(6)["waypoints"]
FRONT: dict[str, Any] = {"waypoints": PATH, "jerk_weights": WEIGHTS, "warm_start": "model"}


@pytest.fixture(scope="module")
def predictor(gate: threading.Event) -> HeuristicPredictor:
    return HeuristicPredictor(gate)


@pytest.fixture(scope="module")
def server(predictor: HeuristicPredictor) -> Iterator[RunningServer]:
    running = RunningServer(settings(workers=2, queue_size=QUEUE_SIZE), predictor=predictor).start()
    yield running
    running.stop()


def metrics_text(rest: httpx.Client) -> str:
    return rest.get("/metrics").text


def assert_front_of(response: dict[str, Any], gen3: RobotProfile, weights: list[float]) -> None:
    """Plans in the weights' order, each within the contract; the front non-dominated and made of the plans."""
    plans = response["plans"]
    assert len(plans) == len(weights)
    for plan, weight in zip(plans, weights, strict=True):  # the objective is checked with this plan's own weight
        check_response(plan, np.asarray(PATH), gen3, weight)
    points = [(p["duration"], p["jerk"]) for p in plans]
    front = response["front"]
    assert front, "a front has at least one point"
    for point in front:
        plan = plans[weights.index(point["jerk_weight"])]
        assert (point["duration"], point["jerk"]) == (plan["duration"], plan["jerk"])
        assert not any(dominates(q, (point["duration"], point["jerk"])) for q in points)
    on_front = {point["jerk_weight"] for point in front}
    for weight, point in zip(weights, points, strict=True):  # every plan left out is dominated by a front point
        assert weight in on_front or any(dominates((f["duration"], f["jerk"]), point) for f in front)
    durations = [point["duration"] for point in front]
    assert durations == sorted(durations)


def test_the_plans_of_one_front_run_on_both_workers(predictor: HeuristicPredictor) -> None:
    """On a server of its own: neither worker has replied to anything before the front, both have after it."""
    fresh = RunningServer(settings(workers=2, queue_size=QUEUE_SIZE), predictor=predictor).start()
    try:
        assert all(rss is None for rss in fresh.service.pool.worker_rss_bytes().values())
        response = httpx.post(f"{fresh.rest_url}/front", json=FRONT, timeout=60)
        assert response.status_code == 200, response.text
        reported = fresh.service.pool.worker_rss_bytes()
        assert len(reported) == 2 and all(rss is not None for rss in reported.values()), reported
    finally:
        fresh.stop()


def test_a_five_weight_front_over_both_protocols(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, gen3: RobotProfile
) -> None:
    ok_before = {p: metric_value(metrics_text(rest), "trajplan_request_duration_seconds_count",
                                 {"protocol": p, "status": "ok"}) for p in ("rest", "grpc")}
    over_rest = rest.post("/front", json=FRONT)
    assert over_rest.status_code == 200, over_rest.text
    assert_front_of(over_rest.json(), gen3, WEIGHTS)
    over_grpc = front_response_to_dict(stub.PlanFront(front_request_from_dict(FRONT), timeout=30))
    assert_front_of(over_grpc, gen3, WEIGHTS)
    for plan in over_rest.json()["plans"] + over_grpc["plans"]:
        assert plan["warm_start"] == "model" and plan["model_version"] == HeuristicPredictor.version
    assert [p["jerk_weight"] for p in over_grpc["front"]] == [p["jerk_weight"] for p in over_rest.json()["front"]]
    text = metrics_text(rest)
    for protocol in ("rest", "grpc"):
        counted = metric_value(text, "trajplan_request_duration_seconds_count", {"protocol": protocol, "status": "ok"})
        assert counted == ok_before[protocol] + 1, protocol


def test_all_weights_go_through_one_forward_pass(rest: httpx.Client, predictor: HeuristicPredictor) -> None:
    passes, text = len(predictor.calls), metrics_text(rest)
    count = metric_value(text, "trajplan_inference_batch_size_count")
    total = metric_value(text, "trajplan_inference_batch_size_sum")
    assert rest.post("/front", json=FRONT).status_code == 200
    assert predictor.calls[passes:] == [len(WEIGHTS)]
    text = metrics_text(rest)
    assert metric_value(text, "trajplan_inference_batch_size_count") == count + 1
    assert metric_value(text, "trajplan_inference_batch_size_sum") == total + len(WEIGHTS)


def test_the_heuristic_start_needs_no_forward_pass(
    rest: httpx.Client, predictor: HeuristicPredictor, gen3: RobotProfile
) -> None:
    passes = len(predictor.calls)
    response = rest.post("/front", json=FRONT | {"warm_start": "auto"})
    assert response.status_code == 200, response.text
    assert_front_of(response.json(), gen3, WEIGHTS)
    assert len(predictor.calls) == passes
    assert {p["warm_start"] for p in response.json()["plans"]} == {"heuristic"}


def test_a_plan_that_fails_for_one_weight_fails_the_whole_call(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_submit = server.service.pool.submit

    async def infeasible_at_07(problem: Any, options: dict[str, Any], deadline: float | None = None) -> Any:
        if problem.jerk_weight == 0.7:  # a fault in one weight's plan; the others plan for real
            raise InfeasibleProblem("no trajectory for this weight (injected)")
        return await real_submit(problem, options, deadline)

    monkeypatch.setattr(server.service.pool, "submit", infeasible_at_07)
    response = rest.post("/front", json=FRONT)
    assert response.status_code == 422, response.text
    assert response.json()["error"] == {"type": "infeasible", "message": "no trajectory for this weight (injected)"}
    with pytest.raises(grpc.RpcError) as caught:
        stub.PlanFront(front_request_from_dict(FRONT), timeout=30)
    assert caught.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    monkeypatch.undo()
    assert rest.post("/front", json=FRONT).status_code == 200
    wait_until(lambda: server.service.inflight == 0, 10, "every plan released")


def test_the_deadline_holds_for_the_whole_front(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, gate: threading.Event
) -> None:
    gate.clear()  # the forward pass is held: no plan of the front can finish
    try:
        response = rest.post("/front", json=FRONT | {"timeout_ms": 300})
        assert response.status_code == 504, response.text
        assert "timeout_ms of 300 ms" in response.json()["error"]["message"]
        with pytest.raises(grpc.RpcError) as caught:
            stub.PlanFront(front_request_from_dict(FRONT), timeout=0.5)
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    finally:
        gate.set()
    assert rest.post("/front", json=FRONT).status_code == 200


def test_a_front_is_admitted_as_one_plan_per_weight(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, gate: threading.Event,
    gen3: RobotProfile,
) -> None:
    """With 5 of the queue's 8 plans held, another 5-weight front is refused (503 + Retry-After / RESOURCE_EXHAUSTED)
    while a single plan is still admitted."""
    gate.clear()
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        try:
            held = pool.submit(rest.post, "/front", json=FRONT)
            wait_until(lambda: server.service.inflight == len(WEIGHTS), 10, "the first front admitted")
            refused = rest.post("/front", json=FRONT)
            assert refused.status_code == 503 and "Retry-After" in refused.headers, refused.text
            assert refused.json()["error"]["type"] == "overloaded"
            with pytest.raises(grpc.RpcError) as caught:
                stub.PlanFront(front_request_from_dict(FRONT), timeout=30)
            assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
            single = rest.post("/plan", json={"waypoints": PATH, "warm_start": "heuristic"})  # 1 of the 3 left
            assert single.status_code == 200, single.text
        finally:
            gate.set()
        assert held.result(30).status_code == 200
    assert_front_of(held.result().json(), gen3, WEIGHTS)


def test_samples_share_the_cap_and_come_with_every_plan(rest: httpx.Client) -> None:
    response = rest.post("/front", json={"waypoints": PATH, "jerk_weights": [0.2, 0.8], "sample_rate_hz": 50.0})
    assert response.status_code == 200, response.text
    for plan in response.json()["plans"]:
        samples = plan["samples"]
        assert len(samples["t"]) == len(samples["position"]) >= 2
        assert samples["t"][-1] == pytest.approx(plan["duration"])


def test_the_cli_prints_the_same_front(gen3: RobotProfile, rest: httpx.Client) -> None:
    body = {"waypoints": PATH, "jerk_weights": WEIGHTS}
    done = subprocess.run([sys.executable, "-m", "trajplan.cli", "front", "-"], input=json.dumps(body),
                          capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout)
    assert_front_of(printed, gen3, WEIGHTS)
    served = rest.post("/front", json=body).json()
    assert [p["jerk_weight"] for p in printed["front"]] == [p["jerk_weight"] for p in served["front"]]
    refused = subprocess.run([sys.executable, "-m", "trajplan.cli", "front", "-"],
                             input=json.dumps(body | {"jerk_weights": [0.5]}), capture_output=True, text=True,
                             timeout=240, check=False)
    assert refused.returncode == 1 and refused.stdout == ""
    assert refused.stderr.strip() == "trajplan: invalid request: jerk_weights: needs 2 to 32 weights, got 1"
