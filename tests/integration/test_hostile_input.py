"""Hostile input against a real server on port 0 (issue 11), over REST and gRPC: every row of the table is refused
up front with its status and the field and bound named, and leaves the server ready and planning. Also the HTTP
hygiene: slow heads and bodies are cut off, a connection flood is capped, and disconnects, 405s and 422s are
counted apart from internal errors."""

from __future__ import annotations

import copy
import json
import math
import select
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import httpx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from service_harness import HeuristicPredictor, RunningServer, metric_value, settings, wait_until
from trajplan.api.grpc import (
    ERROR_FIELD_KEY,
    FRONT_METHOD,
    PLAN_METHOD,
    front_request_from_dict,
    request_from_dict,
    response_to_dict,
)
from trajplan.api.proto import planner_pb2, planner_pb2_grpc
from trajplan.api.schemas import parse_request
from trajplan.core.robot import ROBOTS_DIR, available_robots, load_profile
from trajplan.errors import TrajplanError

from tests.evaluator import check_response

HEADER_TIMEOUT_S = 1.0
BODY_TIMEOUT_S = 1.0
MAX_CONNECTIONS = 48
ZERO = [0.0] * 6
# asks for the model start, so a test can hold it in the model's forward pass
NORMAL = {"waypoints": [ZERO, [0.5, 0.4, -0.3, 0.2, 0.1, 0.6]], "jerk_weight": 0.5, "warm_start": "model"}
INSTALL_PATH = str(Path(ROBOTS_DIR).parent)


def _moves(*rows: list[float], **fields: Any) -> dict[str, Any]:
    return {"waypoints": [list(r) for r in rows], "jerk_weight": 0.5} | fields


def _limits(velocity: float, acceleration: float | None = None, jerk: float | None = None) -> dict[str, list[float]]:
    given = {"velocity": velocity, "acceleration": acceleration, "jerk": jerk}
    return {name: [value] * 6 for name, value in given.items() if value is not None}


def _many_waypoints(count: int) -> list[list[float]]:
    return [[0.001 * (i % 100)] * 6 for i in range(count)]


def _tool_pose(angles: list[float]) -> dict[str, list[float]]:
    placement = load_profile("kinova_gen3_6dof").forward_kinematics(np.array(angles))
    quaternion = Rotation.from_matrix(placement.rotation).as_quat()
    return {"position": placement.translation.tolist(), "orientation": quaternion.tolist()}


REACHABLE = _tool_pose([0.1, 0.2, 0.3, 0.1, 0.2, 0.1])  # solved from the default (neutral) seed


def _poses(*changes: dict[str, Any], **fields: Any) -> dict[str, Any]:
    """Three poses, the second with `changes` applied (each a pose's fields), plus request `fields`."""
    second = REACHABLE.copy()
    for change in changes:
        second |= change
    return {"poses": [REACHABLE, second, REACHABLE], "jerk_weight": 0.5} | fields


# (case, request, field the error must name, words the message must hold): each is 422 / INVALID_ARGUMENT.
ROWS: list[tuple[str, dict[str, Any], str, str]] = [
    ("1e300 on a continuous joint", _moves(ZERO, [1e300, 0, 0, 0, 0, 0]), "waypoints[1][0]", "±1000 rad"),
    ("1e15 on a continuous joint", _moves([0, 0, 0, 0, 0, 1e15], [0, 0, 0, 0, 0, 0.3]), "waypoints[0][5]",
     "±1000 rad"),
    ("1001 rad on a continuous joint", _moves(ZERO, [0, 0, 0, 1001, 0, 0]), "waypoints[1][3]", "±1000 rad"),
    ("velocity limit 1e-300", _moves(ZERO, [0.3] * 6, limits={"velocity": [1e-300, 1, 1, 1, 1, 1]}),
     "limits.velocity[0]", "0.001 to 10000 times the robot's own velocity limit"),
    ("every limit 1e100", _moves(ZERO, [0.3] * 6, limits=_limits(1e100, 1e100, 1e100), warm_start="heuristic"),
     "limits.velocity[0]", "0.001 to 10000 times"),
    ("jerk limit 1e100 only", _moves(ZERO, [0.3] * 6, limits=_limits(1.0, 1.0, 1e100)), "limits.jerk[0]",
     "rad/s³"),
    ("velocity limits 1e-9 with samples", _moves(ZERO, [0.3] * 6, limits=_limits(1e-9), sample_rate_hz=100.0),
     "limits.velocity[0]", "0.001 to 10000 times"),
    ("186 rad at 10 kHz", _moves(ZERO, [186, 0, 0, 0, 0, 0], sample_rate_hz=10_000.0), "sample_rate_hz",
     "maximum of 2,000,000"),
    # at least 2.9 s by the velocity limit (174,000 values, accepted up front), 42 s or more by the acceleration
    # limit: refused once planned
    ("samples over the cap once planned", _moves(ZERO, [4, 0, 0, 0, 0, 0], sample_rate_hz=10_000.0,
                                                  limits=_limits(1.3963, 0.009, 0.06)),
     "sample_rate_hz", "the planned"),
    ("sample rate over 10 kHz", _moves(ZERO, [0.3] * 6, sample_rate_hz=10_001.0), "sample_rate_hz", "10000"),
    ("sample_format ros", _moves(ZERO, [0.3] * 6, sample_rate_hz=100.0, sample_format="ros"), "sample_format",
     "'arrays' or 'joint_trajectory'"),
    ("sample_format in capitals", _moves(ZERO, [0.3] * 6, sample_rate_hz=100.0, sample_format="JOINT_TRAJECTORY"),
     "sample_format", "'arrays' or 'joint_trajectory'"),
    ("sample_format without a rate", _moves(ZERO, [0.3] * 6, sample_format="joint_trajectory"), "sample_format",
     "needs sample_rate_hz"),
    ("1001 waypoints", {"waypoints": _many_waypoints(1001)}, "waypoints", "at most 1000 waypoints"),
    ("timeout_ms 1e12", _moves(ZERO, [0.3] * 6, timeout_ms=1e12), "timeout_ms", "at most 60000 ms"),
    ("robot /tmp", _moves(ZERO, [0.3] * 6, robot="/tmp"), "robot", "unknown robot"),
    ("robot ./kinova_gen3_6dof", _moves(ZERO, [0.3] * 6, robot="./kinova_gen3_6dof"), "robot", "unknown robot"),
    ("robot kinova_gen3_6dof/", _moves(ZERO, [0.3] * 6, robot="kinova_gen3_6dof/"), "robot", "unknown robot"),
    ("robot ..", _moves(ZERO, [0.3] * 6, robot=".."), "robot", "unknown robot"),
    ("robot A*300", _moves(ZERO, [0.3] * 6, robot="A" * 300), "robot", "unknown robot 'AAAA"),
    ("pose position of 2", _poses({"position": [0.3, 0.0]}), "poses[1].position", "3 numbers"),
    ("pose position of 4", _poses({"position": [0.3, 0.0, 0.5, 1.0]}), "poses[1].position", "3 numbers"),
    ("orientation of 3", _poses({"orientation": [0.0, 0.0, 1.0]}), "poses[1].orientation", "4 numbers"),
    ("zero quaternion", _poses({"orientation": [0.0] * 4}), "poses[1].orientation", "unit quaternion"),
    ("non-unit quaternion", _poses({"orientation": [0.0, 0.0, 0.0, 1.1]}), "poses[1].orientation",
     "norm 1.1"),
    ("NaN in a pose position", _poses({"position": [0.3, float("nan"), 0.5]}), "poses[1].position[1]", "finite"),
    ("NaN in a quaternion", _poses({"orientation": [float("nan"), 0.0, 0.0, 1.0]}), "poses[1].orientation[0]",
     "finite"),
    ("1e300 m away", _poses({"position": [1e300, 0.0, 0.0]}), "poses[1]", "out of reach"),
    ("a pose below the base", _poses({"position": [0.0, 0.0, -0.9]}), "poses[1]",
     "no inverse-kinematics solution"),
    ("1001 poses", {"poses": [REACHABLE] * 1001}, "poses", "at most 1000 poses"),
    ("one pose", {"poses": [REACHABLE]}, "poses", "at least 2 items"),
    ("waypoints and poses", _poses(waypoints=[ZERO, ZERO]), "poses", "not both"),
    ("neither waypoints nor poses", {"jerk_weight": 0.5}, "waypoints", "poses"),
    ("seed of 5", _poses(seed=[0.0] * 5), "seed", "6 joint values"),
    ("seed outside a limit", _poses(seed=[0.0, 0.0, 2.6, 0.0, 0.0, 0.0]), "seed[2]", "outside"),
    ("seed 1e300", _poses(seed=[1e300, 0.0, 0.0, 0.0, 0.0, 0.0]), "seed[0]", "±1000"),
    ("NaN seed", _poses(seed=[0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]), "seed[1]", "finite"),
    ("seed without poses", _moves(ZERO, [0.3] * 6, seed=ZERO), "seed", "only with poses"),
]


def _front(**fields: Any) -> dict[str, Any]:
    return {"waypoints": [ZERO, [0.5, 0.4, -0.3, 0.2, 0.1, 0.6]]} | fields


# Front requests (case, request, field the error must name, words over REST, words over gRPC): each is 422 /
# INVALID_ARGUMENT on PlanFront. gRPC has no `jerk_weight` field there (3 is reserved): that row sends PlanRequest's
# field 3 beside the front's fields, as a client reusing PlanRequest bytes would; an absent repeated field is empty.
FRONT_ROWS: list[tuple[str, dict[str, Any], str, str, str]] = [
    ("1 weight", _front(jerk_weights=[0.5]), "jerk_weights", *["needs 2 to 32 weights, got 1"] * 2),
    ("33 weights", _front(jerk_weights=[0.01 * i for i in range(33)]), "jerk_weights", *["got 33"] * 2),
    ("weight 1.0", _front(jerk_weights=[0.5, 1.0]), "jerk_weights[1]", *["1 has no minimiser"] * 2),
    ("weight NaN", _front(jerk_weights=[0.5, math.nan]), "jerk_weights[1]", *["must be finite"] * 2),
    ("weight repeated", _front(jerk_weights=[0.5, 0.5]), "jerk_weights[1]", *["repeats jerk_weights[0]"] * 2),
    ("weights missing", _front(), "jerk_weights", "Field required", "needs 2 to 32 weights, got 0"),
    ("jerk_weight and jerk_weights", _front(jerk_weight=0.5, jerk_weights=[0.2, 0.7]), "jerk_weight",
     *["a front takes jerk_weights"] * 2),
]


@pytest.fixture(scope="module")
def profile_copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding a complete, valid profile: the old server loaded it when a request named its path."""
    folder = tmp_path_factory.mktemp("operator_robots") / "gen3_copy"
    shutil.copytree(ROBOTS_DIR / "kinova_gen3_6dof", folder)
    return folder


@pytest.fixture(scope="module")
def server(profile_copy: Path, gate: threading.Event) -> Iterator[RunningServer]:
    running = RunningServer(
        settings(
            http_header_timeout_s=HEADER_TIMEOUT_S,
            http_body_timeout_s=BODY_TIMEOUT_S,
            http_max_connections=MAX_CONNECTIONS,
            robots_dir=profile_copy.parent,
        ),
        predictor=HeuristicPredictor(gate),
    ).start()
    yield running
    gate.set()
    running.stop()


def requests_counted(rest: httpx.Client, status: str, protocol: str = "rest") -> float:
    text = rest.get("/metrics").text
    return metric_value(text, "trajplan_request_duration_seconds_count", {"protocol": protocol, "status": status})


def assert_still_serving(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    assert rest.get("/readyz").status_code == 200
    response = rest.post("/plan", json=NORMAL)
    assert response.status_code == 200, response.text
    assert response.json()["status"] in ("optimal", "feasible")
    assert response_to_dict(stub.Plan(request_from_dict(NORMAL), timeout=30))["duration"] > 0


@pytest.mark.parametrize(("case", "request_data", "field", "words"), ROWS, ids=[r[0] for r in ROWS])
def test_hostile_row_is_refused_over_both_protocols(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, case: str, request_data: dict[str, Any], field: str,
    words: str,
) -> None:
    internal_before = requests_counted(rest, "internal") + requests_counted(rest, "internal", "grpc")
    # Python's JSON: NaN goes out as the token a sloppy client would send
    response = rest.post("/plan", content=json.dumps(request_data), headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["type"] == "invalid_argument" and error["field"] == field, error
    assert words in error["message"] and INSTALL_PATH not in error["message"], error

    with pytest.raises(grpc.RpcError) as caught:
        stub.Plan(request_from_dict(request_data), timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == field
    assert words in caught.value.details()

    assert_still_serving(rest, stub)
    assert requests_counted(rest, "internal") + requests_counted(rest, "internal", "grpc") == internal_before


@pytest.mark.parametrize(("case", "request_data", "field", "rest_words", "grpc_words"), FRONT_ROWS,
                         ids=[r[0] for r in FRONT_ROWS])
def test_hostile_front_row_is_refused_over_both_protocols(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, case: str,
    request_data: dict[str, Any], field: str, rest_words: str, grpc_words: str,
) -> None:
    invalid_before = requests_counted(rest, "invalid_argument")
    response = rest.post("/front", content=json.dumps(request_data), headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["type"] == "invalid_argument" and error["field"] == field, error
    assert rest_words in error["message"], error
    assert requests_counted(rest, "invalid_argument") == invalid_before + 1

    raw = front_request_from_dict(request_data).SerializeToString()
    if "jerk_weight" in request_data:
        raw += planner_pb2.PlanRequest(jerk_weight=request_data["jerk_weight"]).SerializeToString()
    with grpc.insecure_channel(server.grpc_target) as channel, pytest.raises(grpc.RpcError) as caught:
        channel.unary_unary(FRONT_METHOD)(raw, timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == field
    assert grpc_words in (caught.value.details() or "")
    assert_still_serving(rest, stub)


def test_unknown_robot_lists_the_known_ones_and_never_reads_a_path(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, profile_copy: Path
) -> None:
    by_path = rest.post("/plan", json=_moves(ZERO, [0.3] * 6, robot=str(profile_copy)))
    assert by_path.status_code == 422
    message = by_path.json()["error"]["message"]
    assert f"known robots: {', '.join(sorted([*available_robots(), 'gen3_copy']))}" in message
    # The operator's folder (a setting, not the request) is where that profile is served from, by name.
    by_name = rest.post("/plan", json=_moves(ZERO, [0.3] * 6, robot="gen3_copy"))
    assert by_name.status_code == 200, by_name.text
    assert_still_serving(rest, stub)


@pytest.mark.parametrize("method", [PLAN_METHOD, FRONT_METHOD])
@pytest.mark.parametrize("garbage", [b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff", b"\x0a\x7fshort", b"\x07"])
def test_grpc_garbage_bytes_are_invalid_argument(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, garbage: bytes, method: str
) -> None:
    with grpc.insecure_channel(server.grpc_target) as channel:
        raw = channel.unary_unary(method)
        with pytest.raises(grpc.RpcError) as caught:
            raw(garbage, timeout=10)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    assert dict(caught.value.trailing_metadata() or ())[ERROR_FIELD_KEY] == "body"
    assert_still_serving(rest, stub)


def test_rest_garbage_bytes_are_invalid_argument(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    response = rest.post("/plan", content=b"\xff\xfe\x00garbage", headers={"content-type": "application/json"})
    assert response.status_code == 422 and response.json()["error"]["field"] == "body", response.text
    assert_still_serving(rest, stub)


def test_deadline_messages_quote_the_deadline_that_applied(
    rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, gate: threading.Event
) -> None:
    gate.clear()  # the warm-start model holds every batch: the plans below cannot finish in time
    try:
        response = rest.post("/plan", json=NORMAL | {"timeout_ms": 300})
        assert response.status_code == 504
        assert "timeout_ms of 300 ms" in response.json()["error"]["message"]
        with pytest.raises(grpc.RpcError) as caught:
            stub.Plan(request_from_dict(NORMAL), timeout=0.5)
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
        details = caught.value.details() or ""
        assert "client's deadline" in details and "10000" not in details, details
    finally:
        gate.set()
    assert_still_serving(rest, stub)


def test_a_cancelled_grpc_call_is_a_client_disconnect(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, gate: threading.Event
) -> None:
    internal = requests_counted(rest, "internal", "grpc")
    cancelled = requests_counted(rest, "client_disconnect", "grpc")
    gate.clear()  # held in the warm-start model until the client gives up
    try:
        call = stub.Plan.future(request_from_dict(NORMAL), timeout=30)
        wait_until(lambda: server.service.inflight == 1, 10, "the call in flight")
        call.cancel()
        wait_until(lambda: requests_counted(rest, "client_disconnect", "grpc") == cancelled + 1, 10, "the cancel")
    finally:
        gate.set()
    assert requests_counted(rest, "internal", "grpc") == internal
    assert_still_serving(rest, stub)


SECRET = f"LinAlgError('Colocation matrix is singular.') in {INSTALL_PATH}/core/spline.py"


async def _worker_reports_a_core_bug(*args: Any, **kwargs: Any) -> dict[str, Any]:
    raise TrajplanError(f"planning failed: {SECRET}")


async def _service_bug(*args: Any, **kwargs: Any) -> dict[str, Any]:
    raise RuntimeError(SECRET)


@pytest.mark.parametrize(("where", "fault"), [("pool", _worker_reports_a_core_bug), ("service", _service_bug)])
def test_an_unexpected_failure_is_a_500_that_tells_nothing(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub, monkeypatch: pytest.MonkeyPatch,
    where: str, fault: Any,
) -> None:
    if where == "pool":  # the worker's reply to a failure inside the core (it carries the exception's text)
        monkeypatch.setattr(server.service.pool, "submit", fault)
    else:  # an exception the service itself did not expect
        monkeypatch.setattr(server.service, "plan", fault)
    response = rest.post("/plan", json=NORMAL)
    assert response.status_code == 500
    assert response.json()["error"]["type"] == "internal"
    assert "Colocation" not in response.text and INSTALL_PATH not in response.text
    with pytest.raises(grpc.RpcError) as caught:
        stub.Plan(request_from_dict(NORMAL), timeout=30)
    assert caught.value.code() == grpc.StatusCode.INTERNAL
    assert "Colocation" not in (caught.value.details() or "") and INSTALL_PATH not in (caught.value.details() or "")
    monkeypatch.undo()
    assert_still_serving(rest, stub)


# ---------------------------------------------------------------------------------------------- HTTP hygiene


def _connect(server: RunningServer) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.application.http_port), timeout=10)
    sock.settimeout(10)
    return sock


def _read_until_closed(sock: socket.socket) -> bytes:
    received = b""
    try:
        while chunk := sock.recv(65536):
            received += chunk
    except ConnectionResetError:
        pass
    return received


def _send_slowly(sock: socket.socket, data: bytes, gap_s: float, give_up_s: float) -> tuple[bytes | None, float]:
    """Send `data` a byte every `gap_s` [s] until the server answers or closes: (its reply, or None when it did
    neither within `give_up_s`; seconds taken)."""
    start = time.monotonic()
    for byte in data:
        if select.select([sock], [], [], gap_s)[0]:
            return _read_until_closed(sock), time.monotonic() - start
        try:
            sock.sendall(bytes([byte]))
        except OSError:  # closed by the server
            return b"", time.monotonic() - start
        if time.monotonic() - start > give_up_s:
            break
    return None, time.monotonic() - start


def _closed_count(rest: httpx.Client, reason: str) -> float:
    return metric_value(rest.get("/metrics").text, "trajplan_http_connections_closed_total", {"reason": reason})


def test_a_slow_header_is_cut_off(server: RunningServer, rest: httpx.Client, stub: Any) -> None:
    before = _closed_count(rest, "header_timeout")
    head = b"POST /plan HTTP/1.1\r\nhost: localhost\r\ncontent-type: application/json\r\ncontent-length: 2\r\n\r\n"
    with _connect(server) as sock:  # a byte every 0.2 s: the whole head would take 16 s
        reply, elapsed = _send_slowly(sock, head, 0.2, 5 * HEADER_TIMEOUT_S)
    assert reply is not None and (reply == b"" or reply.startswith(b"HTTP/1.1 408")), reply
    assert HEADER_TIMEOUT_S * 0.9 < elapsed < 3 * HEADER_TIMEOUT_S, elapsed
    assert _closed_count(rest, "header_timeout") == before + 1
    assert_still_serving(rest, stub)


def test_a_silent_connection_is_closed(server: RunningServer, rest: httpx.Client) -> None:
    start = time.monotonic()
    with _connect(server) as sock:
        assert _read_until_closed(sock).startswith(b"HTTP/1.1 408")
    assert HEADER_TIMEOUT_S * 0.9 < time.monotonic() - start < 3 * HEADER_TIMEOUT_S


def test_a_slow_body_is_cut_off_and_counted_as_a_disconnect(server: RunningServer, rest: httpx.Client) -> None:
    internal, disconnects = requests_counted(rest, "internal"), requests_counted(rest, "client_disconnect")
    with _connect(server) as sock:
        sock.sendall(b"POST /plan HTTP/1.1\r\nhost: localhost\r\ncontent-type: application/json\r\n"
                     b"content-length: 100\r\n\r\n{\"waypoints\"")
        reply = _read_until_closed(sock)
    assert reply.startswith(b"HTTP/1.1 408"), reply
    wait_until(lambda: requests_counted(rest, "client_disconnect") == disconnects + 1, 10, "the disconnect counted")
    assert requests_counted(rest, "internal") == internal


def test_a_client_disconnect_and_a_405_are_not_internal(server: RunningServer, rest: httpx.Client) -> None:
    internal = requests_counted(rest, "internal")
    disconnects = requests_counted(rest, "client_disconnect")
    not_allowed = requests_counted(rest, "method_not_allowed")
    with _connect(server) as sock:  # a body that stops half-way: the client goes away
        sock.sendall(b"POST /plan HTTP/1.1\r\nhost: localhost\r\ncontent-type: application/json\r\n"
                     b"content-length: 1000\r\n\r\n{\"waypoints\": [[0, 0")
        time.sleep(0.1)
    wait_until(lambda: requests_counted(rest, "client_disconnect") == disconnects + 1, 10, "the disconnect counted")

    response = rest.get("/plan")
    assert response.status_code == 405 and response.json()["error"]["type"] == "method_not_allowed"
    assert requests_counted(rest, "method_not_allowed") == not_allowed + 1
    invalid = requests_counted(rest, "invalid_argument")
    assert rest.post("/plan", json={"waypoints": []}).status_code == 422
    assert requests_counted(rest, "invalid_argument") == invalid + 1
    assert requests_counted(rest, "internal") == internal


def test_connections_beyond_the_cap_are_refused(
    server: RunningServer, rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub
) -> None:
    before = _closed_count(rest, "over_limit")
    sockets = [_connect(server) for _ in range(MAX_CONNECTIONS + 8)]
    try:
        refused = 0
        for sock in sockets[-8:]:  # the others wait for their head (the header timeout)
            refused += sock.recv(65536).startswith(b"HTTP/1.1 503")
        assert refused == 8
    finally:
        for sock in sockets:
            sock.close()
    # (while the closed sockets are still in the server's connection set, uvicorn answers 503 to any request)
    wait_until(lambda: _closed_count(rest, "over_limit") >= before + 8, 10, "the refusals counted")
    assert_still_serving(rest, stub)


def test_many_rows_in_a_row_leave_memory_alone(rest: httpx.Client, stub: planner_pb2_grpc.PlannerStub) -> None:
    """Every alias of a robot is refused, so none is cached: a thousand distinct names cost nothing."""
    from trajplan.core import robot

    before = robot._load_folder.cache_info().currsize
    for i in range(200):
        body = copy.deepcopy(NORMAL) | {"robot": f"./kinova_gen3_6dof{'/' * (i % 3)}{'.' * (i // 3)}"}
        assert rest.post("/plan", json=body).status_code == 422
    assert robot._load_folder.cache_info().currsize == before
    assert_still_serving(rest, stub)


def test_every_accepted_plan_lasts_at_least_the_up_front_bound(rest: httpx.Client) -> None:
    """The sample budget is checked before planning against `min_duration`: it must be a true lower bound."""
    rng = np.random.default_rng(11)
    for _ in range(6):
        end = rng.uniform(-1.0, 1.0, 6).round(4).tolist()
        body = {"waypoints": [ZERO, end], "jerk_weight": float(rng.uniform(0, 0.9)),
                "limits": {"velocity": rng.uniform(0.05, 2.0, 6).round(4).tolist()}}
        response = rest.post("/plan", json=body)
        assert response.status_code == 200, response.text
        bound = parse_request(body).to_problem().min_duration
        assert bound <= response.json()["duration"] * (1 + 1e-9), (bound, response.json()["duration"])


def _corner(factor_v: float, factor_a: float, factor_j: float) -> dict[str, Any]:
    own = load_profile("kinova_gen3_6dof").limits
    limits = {"velocity": (factor_v * own.velocity).tolist(), "acceleration": (factor_a * own.acceleration).tolist(),
              "jerk": (factor_j * own.jerk).tolist()}
    return _moves(ZERO, [0.005, -0.004, 0.003, 0.005, -0.002, 0.004], [0.01] * 6, limits=limits)


_EDGE = [1000.0, 0.0, 0.0, -1000.0, 0.0, 1000.0]  # the continuous joints at the ±1000 rad bound
CORNERS: list[tuple[str, dict[str, Any]]] = [
    (f"limits x{v:g} x{a:g} x{j:g}", _corner(v, a, j)) for v in (1e-3, 1e4) for a in (1e-3, 1e4) for j in (1e-3, 1e4)
] + [
    ("at ±1000 rad", _moves(_EDGE, [999.5, 0.3, -0.2, -999.6, 0.1, 999.8])),
    ("100 rad back from the bound", _moves(_EDGE, [900.0, 0, 0, -900.0, 0, 900.0])),
]


@pytest.mark.parametrize(("case", "body"), CORNERS, ids=[c[0] for c in CORNERS])
def test_the_corners_of_the_bounds_plan_within_the_contract(rest: httpx.Client, case: str, body: dict) -> None:
    """Accepted means plannable: at every corner of the accepted range the plan passes the independent check."""
    response = rest.post("/plan", json=body)
    assert response.status_code == 200, response.text
    check_response(response.json(), np.asarray(body["waypoints"]), load_profile("kinova_gen3_6dof"),
                   body["jerk_weight"], body.get("limits"))
