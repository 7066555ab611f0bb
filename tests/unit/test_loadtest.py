"""The load generator: case generation, open-loop scheduling, summary maths, the HTTP/1.1 client, schedule-lag
detection, and whole runs against a tiny real HTTP server started here on a loopback port and against the stub
servers (`python -m loadtest.stub`). Every run is bounded (at most a few hundred requests, about a second)."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route

from loadtest import http1, workload
from loadtest.cli import main
from loadtest.clients import RestSender, grpc_target, rest_url, to_grpc_dict
from loadtest.runner import OVERFLOW, TIMEOUT, Outcome, passes, percentile, run_open_loop, summarize

# ---------------------------------------------------------------------------------------------- cases


def test_length_weights_peak_at_12_over_6_to_24() -> None:
    weights = workload.length_weights()
    lengths = np.arange(6, 25)
    assert weights.shape == lengths.shape
    assert weights.sum() == pytest.approx(1.0)
    assert lengths[np.argmax(weights)] == 12
    assert np.all(weights > 0)
    drawn = workload.draw_lengths(np.random.default_rng(1), 4000)
    assert drawn.min() >= 6 and drawn.max() <= 24
    values, counts = np.unique(drawn, return_counts=True)
    assert values[np.argmax(counts)] == 12


def test_requests_are_random_walks_inside_the_kinova_limits() -> None:
    from trajplan.core.robot import load_profile

    limits = load_profile("kinova_gen3_6dof").limits
    requests = workload.make_requests(60, seed=3)
    assert requests == workload.make_requests(60, seed=3)  # seeded
    for request in requests:
        assert request["robot"] == "kinova_gen3_6dof"
        path = np.array(request["waypoints"])
        assert 6 <= path.shape[0] <= 24 and path.shape[1] == 6
        assert np.all(np.isfinite(path))
        assert np.all(path >= np.where(np.isfinite(limits.position_lower), limits.position_lower, -np.pi))
        assert np.all(path <= np.where(np.isfinite(limits.position_upper), limits.position_upper, np.pi))
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert np.all(steps > 0.05)  # consecutive waypoints distinct
    assert {len(r["waypoints"]) for r in workload.make_requests(5, waypoints=12)} == {12}


def test_request_mirrors() -> None:
    assert rest_url("127.0.0.1:8000") == "http://127.0.0.1:8000/plan"
    assert rest_url("http://lb:8000/") == "http://lb:8000/plan"
    assert rest_url("https://h/v1/plan") == "https://h/v1/plan"
    assert grpc_target("127.0.0.1:50051") == "127.0.0.1:50051"
    assert grpc_target("grpc://lb:50051") == "lb:50051"
    with pytest.raises(ValueError):
        grpc_target("lb")
    assert to_grpc_dict({"waypoints": [[1.0, 2.0]], "refine": False, "limits": {"jerk": [9.0, 9.0]}}) == {
        "waypoints": [{"positions": [1.0, 2.0]}],
        "refine": False,
        "limits": {"jerk": {"values": [9.0, 9.0]}},
    }


# ---------------------------------------------------------------------------------------------- maths


def test_nearest_rank_percentiles() -> None:
    values = np.arange(1, 101)[::-1]  # 100..1, order must not matter
    assert [percentile(values, q) for q in (50, 90, 99, 100)] == [50, 90, 99, 100]
    assert percentile([7.0], 99) == 7.0
    assert percentile([1, 2, 3, 4], 50) == 2


def test_summary_counts_latency_from_intended_send_and_errors_apart() -> None:
    # 100 ok requests intended every 10 ms, latency (i + 1) ms; plus one 503 and one timeout
    outcomes = [Outcome(i, i * 0.01, i * 0.01, i * 0.01 + (i + 1) / 1e3, True, "200") for i in range(100)]
    outcomes += [Outcome(100, 1.0, 1.0, 1.002, False, "503"), Outcome(101, 1.01, 1.02, 1.5, False, TIMEOUT)]
    summary = summarize(outcomes, rate=100.0)
    assert (summary["sent"], summary["ok"], summary["errors"]) == (102, 100, 2)
    assert summary["error_kinds"] == {"503": 1, TIMEOUT: 1}
    assert summary["latency_ms"]["p50"] == pytest.approx(50.0)
    assert summary["latency_ms"]["p90"] == pytest.approx(90.0)
    assert summary["latency_ms"]["p99"] == pytest.approx(99.0)
    assert summary["latency_ms"]["max"] == pytest.approx(100.0)
    assert summary["throughput_rps"] == pytest.approx(100 / 1.5)
    assert summary["schedule_lag_ms"]["max"] == pytest.approx(10.0)
    one_late = summarize(outcomes, rate=100.0, late_ms=5.0)
    assert one_late["sent_late"] == 1 and not one_late["behind_schedule"]  # 1 of 102 late: the lag p99 is 0
    drifting = [Outcome(i, i * 0.01, i * 0.012, i * 0.012 + 0.001, True, "200") for i in range(100)]
    behind = summarize(drifting, rate=100.0, late_ms=5.0)  # request i leaves 2·i ms late
    assert behind["behind_schedule"] and behind["sent_late"] == 97  # i = 3..99 are more than 5 ms late
    assert behind["schedule_lag_ms"]["max"] == pytest.approx(198.0)
    assert not passes(behind, 1e9)  # a rate the client could not offer is not held
    assert not passes(summary, 1000.0)  # errors fail a step whatever the latency
    clean = summarize(outcomes[:100], rate=100.0)
    assert passes(clean, 99.0) and not passes(clean, 98.9)
    empty = summarize([Outcome(0, 0.0, 0.0, 0.1, False, "503")], rate=1.0)
    assert empty["latency_ms"]["p99"] is None and not passes(empty, 1e9)


# ---------------------------------------------------------------------------------------------- scheduling


def test_open_loop_sends_on_schedule_while_responses_are_held() -> None:
    """No response comes back until the last request has been sent: a closed loop would deadlock here. Every
    request still goes out at its own intended time, and request 0's latency includes the whole hold."""
    count, rate = 20, 200.0

    async def scenario() -> list[Outcome]:
        release = asyncio.Event()

        async def send(index: int) -> tuple[bool, str, float | None]:
            if index == count - 1:
                release.set()
            await release.wait()
            return True, "held", None

        return await run_open_loop(send, count, rate, timeout_s=5.0)

    outcomes = asyncio.run(scenario())
    assert [o.index for o in outcomes] == list(range(count))
    intended = np.array([o.intended_s for o in outcomes])
    np.testing.assert_allclose(intended, np.arange(count) / rate)
    lags = np.array([o.sent_s - o.intended_s for o in outcomes])
    assert np.all(lags >= 0) and np.median(lags) < 0.02
    assert outcomes[0].latency_s >= (count - 1) / rate
    assert all(o.ok for o in outcomes)


def test_timeouts_overflow_and_exceptions_are_errors_and_the_run_ends() -> None:
    async def scenario() -> list[Outcome]:
        never = asyncio.Event()

        async def send(index: int) -> tuple[bool, str, float | None]:
            if index == 4:
                raise ConnectionResetError("boom")
            await never.wait()
            return True, "unreachable", None

        return await run_open_loop(send, 5, 100.0, timeout_s=0.3, max_in_flight=2)

    started = time.monotonic()
    outcomes = asyncio.run(scenario())
    assert time.monotonic() - started < 3.0
    assert [o.status for o in outcomes] == [TIMEOUT, TIMEOUT, OVERFLOW, OVERFLOW, OVERFLOW]
    assert not any(o.ok for o in outcomes)

    async def failing() -> list[Outcome]:
        async def send(index: int) -> tuple[bool, str, float | None]:
            raise ConnectionResetError("boom")

        return await run_open_loop(send, 3, 100.0, timeout_s=1.0)

    assert [o.status for o in asyncio.run(failing())] == ["ConnectionResetError"] * 3


def test_run_arguments_are_bounded() -> None:
    async def send(index: int) -> tuple[bool, str, float | None]:
        return True, "ok", None

    with pytest.raises(ValueError):
        asyncio.run(run_open_loop(send, 0, 10.0))
    with pytest.raises(ValueError):
        asyncio.run(run_open_loop(send, 10**7, 10.0))
    assert main(["--target", "127.0.0.1:1", "--rate", "1e6", "--duration", "1", "--out", "/nonexistent"]) == 2
    from loadtest.cli import build_parser

    base = ["--target", "h:1", "--rate", "5", "--duration", "1", "--out", "o"]
    assert build_parser().parse_args([*base, "--step"]).find_max
    assert not build_parser().parse_args(base).find_max


# ---------------------------------------------------------------------------------------------- a real server


@dataclass
class Behaviour:
    service_s: float = 0.0  # time per request, one request at a time (a single-worker server)
    fail_every: int = 0  # every n-th request answers 503
    seen: int = 0


class LocalServer:
    """A tiny Starlette app under uvicorn on 127.0.0.1, port 0, in a background thread."""

    def __init__(self) -> None:
        self.behaviour = Behaviour()
        self.bodies: list[dict] = []
        lock = asyncio.Lock()

        async def plan(request: Request) -> JSONResponse:
            body = await request.json()
            self.bodies.append(body)
            self.behaviour.seen += 1
            if self.behaviour.fail_every and self.behaviour.seen % self.behaviour.fail_every == 0:
                return JSONResponse({"error": {"kind": "overloaded"}}, status_code=503, headers={"Retry-After": "1"})
            async with lock:
                await asyncio.sleep(self.behaviour.service_s)
            return JSONResponse({"status": "optimal", "waypoints": len(body["waypoints"])})

        app = Starlette(routes=[Route("/plan", plan, methods=["POST"])])
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.socket.bind(("127.0.0.1", 0))
        self.port = self.socket.getsockname()[1]
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.socket]}, daemon=True)

    def __enter__(self) -> LocalServer:
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started:
            assert time.monotonic() < deadline and self.thread.is_alive(), "test server did not start"
            time.sleep(0.01)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)
        self.socket.close()


@pytest.fixture
def server() -> Iterator[LocalServer]:
    with LocalServer() as running:
        yield running


def _load(target: str, count: int, rate: float, timeout_s: float = 5.0) -> dict:
    requests = workload.make_requests(8, seed=0, waypoints=12)

    async def scenario() -> dict:
        async with RestSender(target, requests, connections=64, timeout_s=timeout_s) as send:
            await send(0)  # open a connection before the clock starts
            return summarize(await run_open_loop(send, count, rate, timeout_s=timeout_s), rate)

    return asyncio.run(scenario())


def test_a_server_that_keeps_up_shows_low_latency(server: LocalServer) -> None:
    summary = _load(f"127.0.0.1:{server.port}", count=20, rate=40.0)
    assert (summary["sent"], summary["ok"], summary["errors"]) == (20, 20, 0)
    assert summary["latency_ms"]["p50"] < 100
    assert server.bodies[-1]["robot"] == "kinova_gen3_6dof" and len(server.bodies[-1]["waypoints"]) == 12


def test_queueing_behind_a_slow_server_is_not_hidden(server: LocalServer) -> None:
    """40 requests at 100/s into a server that serves one per 20 ms: request i finishes near 20·(i+1) ms but was
    due at 10·i ms, so the last ones wait ~400 ms. A closed-loop client would report ~20 ms throughout."""
    server.behaviour.service_s = 0.02
    summary = _load(f"http://127.0.0.1:{server.port}", count=40, rate=100.0)
    assert summary["ok"] == 40
    assert summary["latency_ms"]["max"] > 250
    assert summary["latency_ms"]["p50"] > 100
    assert summary["throughput_rps"] < 60  # the server's capacity (50/s), not the offered 100/s


def test_server_errors_are_counted(server: LocalServer) -> None:
    server.behaviour.fail_every = 4
    summary = _load(f"127.0.0.1:{server.port}", count=20, rate=50.0)
    assert summary["sent"] == 20
    assert summary["errors"] == summary["error_kinds"]["503"] >= 4
    assert summary["ok"] + summary["errors"] == 20


def test_cli_writes_the_contract_summary_and_a_png(server: LocalServer, tmp_path) -> None:
    out = tmp_path / "run"
    code = main(
        f"--target 127.0.0.1:{server.port} --protocol rest --rate 30 --duration 0.5 --out {out} --warmup 2".split()
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("sent", "ok", "errors", "throughput_rps", "latency_ms"):
        assert key in summary
    assert set(summary["latency_ms"]) >= {"p50", "p90", "p99", "max"}
    assert summary["sent"] == 15 and summary["ok"] == 15 and summary["errors"] == 0
    assert (out / "latency.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert 6 <= min(len(b["waypoints"]) for b in server.bodies) <= max(len(b["waypoints"]) for b in server.bodies)


def test_find_max_steps_up_to_the_servers_capacity(server: LocalServer, tmp_path) -> None:
    """One request per 20 ms is 50/s. 20/s holds p99 ≤ 300 ms (a loose bound: this machine is shared); at
    100/s the queue grows 10 ms per request, to ~500 ms within a 0.5 s step, so the stepping must stop there."""
    server.behaviour.service_s = 0.02
    out = tmp_path / "steps"
    args = (
        f"--target 127.0.0.1:{server.port} --rate 20 --duration 0.5 --out {out} --find-max --rate-step 40"
        " --max-rate 200 --p99-ms 300 --refine 1 --pause-s 0.2 --warmup 1 --waypoints 12"
    )
    code = main(args.split())
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "find-max" and summary["p99_bound_ms"] == 300
    rates = [step["offered_rps"] for step in summary["steps"]]
    assert rates[:2] == [20, 60] or rates[:3] == [20, 60, 100]
    assert summary["max_rate_held"] is not None and 20 <= summary["max_rate_held"] < 100
    assert all(step["passed"] for step in summary["steps"] if step["offered_rps"] <= summary["max_rate_held"])
    failed = [step for step in summary["steps"] if not step["passed"]]
    assert failed and all(step["offered_rps"] > summary["max_rate_held"] for step in failed)
    assert summary["latency_ms"]["p99"] <= 300 and summary["errors"] == 0
    assert (out / "steps.png").is_file() and (out / "latency.png").is_file()


# ---------------------------------------------------------------------------------------------- gRPC


def test_grpc_sender_against_a_local_planner_server() -> None:
    """A grpc.aio server on a loopback port 0 with a Plan handler built from the generated messages: the sender's
    pre-serialised requests decode as PlanRequest, and status codes come back as errors by name."""
    import grpc

    from loadtest.clients import GrpcSender, plan_messages

    request_cls, response_cls = plan_messages()  # the committed stubs: a failure here is a failure, not a skip

    received: list = []

    async def plan(request, context):  # noqa: ANN001 - grpc handler signature
        received.append(request)
        if len(received) % 5 == 0:
            await context.abort(grpc.StatusCode.RESOURCE_EXHAUSTED, "overloaded")
        return response_cls(status="optimal", degree=5)

    async def scenario() -> dict:
        server = grpc.aio.server()
        handler = grpc.method_handlers_generic_handler(
            "trajplan.v1.Planner",
            {"Plan": grpc.unary_unary_rpc_method_handler(plan, request_cls.FromString, response_cls.SerializeToString)},
        )
        server.add_generic_rpc_handlers((handler,))
        port = server.add_insecure_port("127.0.0.1:0")
        await server.start()
        try:
            requests = workload.make_requests(4, seed=2)
            async with GrpcSender(f"127.0.0.1:{port}", requests, channels=2, timeout_s=5.0) as send:
                return summarize(await run_open_loop(send, 20, 50.0, timeout_s=5.0), 50.0)
        finally:
            await server.stop(grace=None)

    summary = asyncio.run(scenario())
    assert summary["sent"] == 20 and summary["ok"] == 16
    assert summary["error_kinds"] == {"RESOURCE_EXHAUSTED": 4}
    assert 6 <= len(received[0].waypoints) <= 24 and len(received[0].waypoints[0].positions) == 6
    assert received[0].robot == "kinova_gen3_6dof"


# ---------------------------------------------------------------------------------------------- HTTP/1.1 client


def _parse(pieces: list[bytes]) -> tuple[Any, bytearray]:
    """Feed `pieces` one by one to a fresh response parser; (parser, what is left in its buffer)."""
    response, buffer = http1._Response(), bytearray()
    for piece in pieces:
        buffer += piece
        response.feed(buffer)
    return response, buffer


def test_http1_parser_finds_the_end_of_every_body_kind_however_the_bytes_arrive() -> None:
    fixed = b"HTTP/1.1 503 Service Unavailable\r\ncontent-length: 5\r\nretry-after: 1\r\n\r\nbusy!"
    chunked = b"HTTP/1.1 200 OK\r\ntransfer-encoding: chunked\r\n\r\n4\r\nWiki\r\n5;x=y\r\npedia\r\n0\r\n\r\n"
    interim = b"HTTP/1.1 100 Continue\r\n\r\nHTTP/1.1 204 No Content\r\n\r\n"
    for message, status in ((fixed, 503), (chunked, 200), (interim, 204)):
        for size in (1, 3, len(message)):
            pieces = [message[i : i + size] for i in range(0, len(message), size)]
            response, rest = _parse([*pieces, b"HTTP/1.1 200"])  # the next response's start stays buffered
            assert (response.done, response.status, response.keep_alive) == (True, status, True), (message, size)
            assert bytes(rest) == b"HTTP/1.1 200"
    partial, _ = _parse([fixed[:-1]])
    assert not partial.done and partial.status == 503
    closing, _ = _parse([b"HTTP/1.1 200 OK\r\nconnection: close\r\ncontent-length: 2\r\n\r\nok"])
    assert closing.done and not closing.keep_alive
    until_close, _ = _parse([b"HTTP/1.0 200 OK\r\n\r\nsome body"])
    assert not until_close.done and until_close.until_close and not until_close.keep_alive
    with pytest.raises(http1.ProtocolError):
        _parse([b"SSH-2.0-OpenSSH\r\n\r\n"])


def test_cancelled_requests_give_their_connections_back(server: LocalServer) -> None:
    """Six requests time out on two connections (the server holds each 0.3 s): every slot comes back, so the next
    request opens a connection and succeeds instead of waiting forever for a cancelled one."""
    server.behaviour.service_s = 0.3

    async def scenario() -> tuple[list[Outcome], int, tuple[bool, str, float | None]]:
        requests = workload.make_requests(2, seed=0, waypoints=6)
        async with RestSender(f"127.0.0.1:{server.port}", requests, connections=2) as send:
            outcomes = await run_open_loop(send, 6, 100.0, timeout_s=0.1)
            assert send._pool is not None
            left_open = send._pool.opened
            server.behaviour.service_s = 0.0
            return outcomes, left_open, await asyncio.wait_for(send(0), 30)

    outcomes, left_open, reply = asyncio.run(scenario())
    assert [o.status for o in outcomes] == [TIMEOUT] * 6
    assert left_open == 0  # every timed-out request closed its connection and freed its slot
    assert reply[:2] == (True, "200")


# ---------------------------------------------------------------------------------------------- schedule lag


def test_a_client_held_back_by_its_connection_cap_says_it_is_behind_schedule(server: LocalServer, tmp_path) -> None:
    """One connection to a server that takes 20 ms per request, 100 requests/s offered: request n cannot leave
    before ~20·n ms although it is due at 10·n ms, so most requests leave late whatever the machine's speed.
    The run must say so (summary and stdout) and must not count the rate as held."""
    server.behaviour.service_s = 0.02
    out = tmp_path / "capped"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(
            f"--target 127.0.0.1:{server.port} --rate 100 --duration 0.5 --connections 1 --warmup 1 "
            f"--waypoints 6 --out {out}".split()
        )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sent"] == 50 and summary["ok"] == 50
    assert summary["behind_schedule"] is True
    assert summary["sent_late"] >= 40 and summary["schedule_lag_ms"]["p99"] > summary["late_ms"] == 10.0
    assert summary["client"]["max_connections"] == 1 and summary["client"]["connection_waits"] >= 40
    assert "WARNING: the load generator fell behind its schedule" in stdout.getvalue()
    assert "--connections" in stdout.getvalue()


# ---------------------------------------------------------------------------------------------- the stub servers


@contextlib.contextmanager
def stub_server(protocol: str) -> Iterator[str]:
    """`python -m loadtest.stub` in its own process on a free port; yields its host:port."""
    process = subprocess.Popen(
        [sys.executable, "-m", "loadtest.stub", "--protocol", protocol, "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()  # "listening on HOST:PORT", or "" if it died
        assert line.startswith("listening on "), f"stub did not start (exit code {process.poll()})"
        yield line.split()[-1]
    finally:
        process.terminate()
        process.wait(timeout=10)


@pytest.mark.parametrize("protocol", ["rest", "grpc"])
def test_cli_against_the_stub_sends_the_schedule_and_reports_its_lag(protocol: str, tmp_path) -> None:
    """200 requests/s for 1 s against the stub: exactly rate × duration requests, every one answered, and the
    schedule lag reported in summary.json and on stdout (its size depends on the machine: not asserted)."""
    out = tmp_path / protocol
    stdout = io.StringIO()
    with stub_server(protocol) as target, contextlib.redirect_stdout(stdout):
        code = main(f"--target {target} --protocol {protocol} --rate 200 --duration 1 --out {out}".split())
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["sent"], summary["ok"], summary["errors"]) == (200, 200, 0)
    lag = summary["schedule_lag_ms"]
    assert 0 <= lag["p50"] <= lag["p99"] <= lag["max"]
    assert 0 <= summary["sent_late"] <= summary["sent"] and isinstance(summary["behind_schedule"], bool)
    assert summary["behind_schedule"] == (lag["p99"] > summary["late_ms"])
    assert 0 < summary["latency_ms"]["p50"] <= summary["latency_ms"]["max"]
    assert "schedule lag ms p99" in stdout.getvalue()
    if protocol == "rest":  # connections opened during the run (the warm-up's one is reused), at most the cap
        assert 0 <= summary["client"]["connections_made"] <= summary["client"]["max_connections"] == 64
