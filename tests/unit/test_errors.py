"""The one error table, without starting processes: every error class crosses a pipe through to_dict / from_dict
unchanged, every kind is a row of the table, and REST (the app's real handlers, in process) and gRPC (a real
grpc.aio server on port 0) answer every error with the same kind, the table's status and code, and the same field
and retry delay; the app's own errors and the HTTP server's refusals are the same one response."""

from __future__ import annotations

import asyncio
import json
import math
import pickle
from collections.abc import AsyncIterator
from typing import Any

import grpc
import h11
import httpx
import pytest
from fastapi import FastAPI
from trajplan.api.errors import (
    ERROR_TABLE,
    INTERNAL_MESSAGE,
    FrameworkError,
    codes_for_kind,
    kind_for_http_status,
)
from trajplan.api.grpc import ERROR_FIELD_KEY, ERROR_RETRY_AFTER_KEY, ERROR_TYPE_KEY, _served
from trajplan.api.http_protocol import _raw_response
from trajplan.api.rest import create_app
from trajplan.api.rest_errors import error_response, register_error_handlers
from trajplan.errors import (
    ERROR_CLASSES,
    BodyTooLarge,
    DeadlineExceeded,
    InfeasibleProblem,
    InvalidRequest,
    ModelError,
    Overloaded,
    TrajplanError,
    Unavailable,
    UnknownRobot,
)
from trajplan.metrics import Metrics
from trajplan.runtime.batcher import BatchFailed

# One error of every class trajplan defines.
ERRORS: list[TrajplanError] = [
    TrajplanError("planning failed: ValueError('x')"),
    InvalidRequest("waypoints[3][1]", "nan is not a finite number"),
    UnknownRobot("r2d2", ["ur5e", "kinova_gen3_6dof"]),
    BodyTooLarge(4096),
    InfeasibleProblem("no trajectory inside the position limits"),
    Overloaded("8 plans in flight", retry_after_s=2.5),
    DeadlineExceeded("the plan did not finish within its timeout_ms of 300 ms"),
    Unavailable("the service is shutting down"),
    ModelError("model store: version 'v9' not found"),
    BatchFailed("the model's forward pass failed"),
    FrameworkError(405, "Method Not Allowed"),
]
# Kinds that are outcomes, not errors: no error has them.
OUTCOMES_ONLY = {"client_disconnect"}


def _ids(errors: list[TrajplanError]) -> list[str]:
    return [type(error).__name__ for error in errors]


def test_the_errors_are_one_of_every_class() -> None:
    ours = {cls for cls in ERROR_CLASSES.values() if cls.__module__.startswith("trajplan.")}
    assert {type(error) for error in ERRORS} == ours


@pytest.mark.parametrize("error", ERRORS, ids=_ids(ERRORS))
def test_every_class_round_trips_through_to_dict_and_a_pipe(error: TrajplanError) -> None:
    rebuilt = TrajplanError.from_dict(pickle.loads(pickle.dumps(error.to_dict())))
    assert type(rebuilt) is type(error)
    assert vars(rebuilt) == vars(error) and str(rebuilt) == str(error)
    assert (rebuilt.kind, rebuilt.field, rebuilt.retry_after_s) == (error.kind, error.field, error.retry_after_s)
    assert rebuilt.body() == error.body()


def test_an_unknown_class_comes_back_as_an_internal_error() -> None:
    rebuilt = TrajplanError.from_dict({"class": "NoSuchError", "message": "lost"})
    assert type(rebuilt) is TrajplanError and rebuilt.kind == "internal" and rebuilt.message == "lost"


def test_every_kind_is_a_row_and_every_row_a_kind() -> None:
    kinds = {error.kind for error in ERRORS}
    assert kinds <= set(ERROR_TABLE)
    assert set(ERROR_TABLE) - kinds == OUTCOMES_ONLY


@pytest.mark.parametrize(
    ("status", "kind"),
    [(405, "method_not_allowed"), (413, "body_too_large"), (404, "invalid_argument"), (408, "invalid_argument"),
     (422, "invalid_argument"), (500, "internal"), (502, "internal")],
)
def test_a_status_the_framework_answers_has_its_kind_from_the_table(status: int, kind: str) -> None:
    assert kind_for_http_status(status) == kind
    error = FrameworkError(status, "detail")
    assert error.kind == kind and error.message == ("detail" if status < 500 else INTERNAL_MESSAGE)


# ---------------------------------------------------------------------------------------------- REST and gRPC


def _rest_answers(errors: list[Exception]) -> list[httpx.Response]:
    """The REST answer of each exception raised in a route, through the app's registered handlers."""
    app = FastAPI()
    register_error_handlers(app)

    @app.get("/raise/{index}")
    async def raise_error(index: int) -> None:
        raise errors[index]

    async def answers() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return [await client.get(f"/raise/{index}") for index in range(len(errors))]

    return asyncio.run(answers())


def _grpc_answers(errors: list[Exception]) -> list[grpc.aio.AioRpcError]:
    """The gRPC failure of each exception raised by an RPC answered through the servicer's `_served`."""

    async def answers() -> list[grpc.aio.AioRpcError]:
        async def fail(raw: bytes, context: grpc.aio.ServicerContext) -> bytes:
            async def answer(deadline: float | None) -> bytes:
                raise errors[int(raw)]

            return await _served("Raise", context, answer)

        server = grpc.aio.server()
        handler = grpc.unary_unary_rpc_method_handler(fail)
        server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler("test.Errors", {"Raise": handler}),))
        port = server.add_insecure_port("127.0.0.1:0")
        await server.start()
        caught = []
        try:
            async with grpc.aio.insecure_channel(f"127.0.0.1:{port}") as channel:
                call = channel.unary_unary("/test.Errors/Raise")
                for index in range(len(errors)):
                    with pytest.raises(grpc.aio.AioRpcError) as failure:
                        await call(str(index).encode(), timeout=10)
                    caught.append(failure.value)
        finally:
            await server.stop(None)
        return caught

    return asyncio.run(answers())


def _metadata(failure: grpc.aio.AioRpcError) -> dict[str, Any]:
    return {key: value for key, value in failure.trailing_metadata() or ()}


def test_rest_and_grpc_answer_every_error_with_the_same_kind_from_the_table() -> None:
    for error, response, failure in zip(ERRORS, _rest_answers(ERRORS), _grpc_answers(ERRORS), strict=True):
        codes = codes_for_kind(error.kind)
        expected_status = error.http_status if isinstance(error, FrameworkError) else codes.http_status
        assert response.status_code == expected_status, (error, response.text)
        assert response.json() == {"error": error.body()}, error
        metadata = _metadata(failure)
        assert metadata[ERROR_TYPE_KEY] == response.json()["error"]["type"] == error.kind
        assert failure.code() == codes.grpc_code and failure.details() == error.message
        assert metadata.get(ERROR_FIELD_KEY) == response.json()["error"].get("field") == error.field
        if expected_status == 503:
            retry = error.retry_after_s or 1.0
            assert float(metadata[ERROR_RETRY_AFTER_KEY]) == retry, error
            assert response.headers["Retry-After"] == str(max(1, math.ceil(retry))), error
        else:
            assert ERROR_RETRY_AFTER_KEY not in metadata and "Retry-After" not in response.headers, error


def test_a_bug_is_internal_over_both_and_says_nothing_of_itself() -> None:
    bug = [RuntimeError("secret path /etc/trajplan")]
    (response,), (failure,) = _rest_answers(bug), _grpc_answers(bug)  # type: ignore[arg-type]
    assert response.status_code == 500 and response.json() == {"error": {"type": "internal",
                                                                         "message": INTERNAL_MESSAGE}}
    assert failure.code() == grpc.StatusCode.INTERNAL and _metadata(failure)[ERROR_TYPE_KEY] == "internal"
    assert "secret" not in response.text and "secret" not in (failure.details() or "")


# ---------------------------------------------------------------------------------------------- the app's own


@pytest.fixture(scope="module")
def app() -> tuple[FastAPI, Metrics]:
    metrics = Metrics()
    return create_app(None, metrics, max_body_bytes=1024), metrics  # type: ignore[arg-type]  # service not reached


def _counted(metrics: Metrics, status: str) -> float:
    value = metrics.registry.get_sample_value(
        "trajplan_request_duration_seconds_count", {"protocol": "rest", "status": status}
    )
    return value or 0.0


async def _in_chunks(content: bytes) -> AsyncIterator[bytes]:  # no Content-Length: refused while it streams in
    for start in range(0, len(content), 256):
        yield content[start : start + 256]


@pytest.mark.parametrize(
    ("method", "path", "content", "status", "kind", "field"),
    [
        ("POST", "/plan", b" " * 2048, 413, "body_too_large", "body"),
        ("POST", "/front", _in_chunks, 413, "body_too_large", "body"),
        ("POST", "/plan", b'{"waypoints": [[0, 0', 422, "invalid_argument", "body"),
        ("POST", "/plan", b'{"waypoints": 3}', 422, "invalid_argument", "waypoints"),
        ("GET", "/plan", None, 405, "method_not_allowed", None),
        ("GET", "/no/such/path", None, 404, "invalid_argument", None),
    ],
    ids=["413 by length", "413 streamed", "no JSON", "a field", "405", "404"],
)
def test_the_apps_own_errors_are_answered_from_the_table(
    app: tuple[FastAPI, Metrics], method: str, path: str, content: Any, status: int, kind: str, field: str | None
) -> None:
    rest, metrics = app
    before = _counted(metrics, kind)

    async def answer() -> httpx.Response:
        body = content(b" " * 4096) if callable(content) else content
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=rest), base_url="http://test") as client:
            return await client.request(method, path, content=body, headers={"content-type": "application/json"})

    response = asyncio.run(answer())
    assert response.status_code == status, response.text
    error = response.json()["error"]
    assert (error["type"], error.get("field")) == (kind, field), error
    if kind == "body_too_large":
        assert error == BodyTooLarge(1024).body()
    if content == b'{"waypoints": [[0, 0':
        assert error["message"].startswith("not valid JSON: "), error
    if status == 405:
        assert response.headers["allow"] == "POST"
    if path in ("/plan", "/front"):  # the planning paths count each outcome by its kind
        assert _counted(metrics, kind) == before + 1


@pytest.mark.parametrize(
    "error",
    [FrameworkError(408, "request body not received within 5 s"), Overloaded("more than 2 connections are open")],
    ids=["408", "503"],
)
def test_the_http_servers_own_refusals_are_the_same_response(error: TrajplanError) -> None:
    client = h11.Connection(h11.CLIENT)
    client.send(h11.Request(method="POST", target="/plan", headers=[("host", "test")]))
    client.receive_data(_raw_response(error))
    head, data = client.next_event(), client.next_event()
    assert isinstance(head, h11.Response) and isinstance(data, h11.Data), (head, data)
    expected = error_response(error)
    assert head.status_code == expected.status_code and json.loads(data.data) == {"error": error.body()}
    headers = {name.decode(): value.decode() for name, value in head.headers}
    assert headers["connection"] == "close" and headers["content-type"] == "application/json"
    assert headers.get("retry-after") == ("1" if expected.status_code == 503 else None)
    assert isinstance(client.next_event(), h11.EndOfMessage)
