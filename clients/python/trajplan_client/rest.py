"""REST clients of trajplan (httpx): `RestClient` (blocking) and `AsyncRestClient` (asyncio)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import httpx

from trajplan_client.errors import DeadlineExceeded, TrajplanClientError, Unavailable, error_from_http
from trajplan_client.models import (
    PlanFrontRequest,
    PlanFrontResponse,
    PlanRequest,
    PlanResponse,
    Robot,
    robots_from_json,
)
from trajplan_client.retry import RetryPolicy, call_with_retries, call_with_retries_async

PLAN_PATH = "/plan"
FRONT_PATH = "/front"
ROBOTS_PATH = "/robots"
DEFAULT_TIMEOUT_S = 30.0


@contextmanager
def _transport_errors() -> Iterator[None]:
    """httpx's own failures as the client's errors: a timeout is DeadlineExceeded, no connection Unavailable."""
    try:
        yield
    except httpx.TimeoutException as exc:
        raise DeadlineExceeded(f"no answer within the client's timeout: {exc}") from exc
    except httpx.TransportError as exc:
        raise Unavailable(f"cannot reach the server: {exc}") from exc


def _decoded(response: httpx.Response) -> dict[str, Any]:
    """The JSON object of a 2xx response; any other status raises the contract's error for it."""
    try:
        body = response.json()
    except ValueError:
        body = None
    if response.is_success and isinstance(body, dict):
        return body
    if response.is_success:
        raise TrajplanClientError(f"HTTP {response.status_code} without a JSON object", status=response.status_code)
    raise error_from_http(response.status_code, body, response.headers.get("Retry-After"))


class RestClient:
    """Blocking client of a trajplan server's REST API at `base_url` (e.g. "http://localhost:8000").

    `timeout_s` [s] bounds each HTTP exchange; `retry` says how 503s are retried. Raises the exceptions of
    `trajplan_client.errors`. Use as a context manager, or call `close()`.
    """

    def __init__(self, base_url: str, *, timeout_s: float = DEFAULT_TIMEOUT_S, retry: RetryPolicy | None = None):
        self.retry = retry or RetryPolicy()
        self._http = httpx.Client(base_url=base_url, timeout=timeout_s)

    def plan(self, request: PlanRequest) -> PlanResponse:
        """`POST /plan`: the trajectory through the request's waypoints (or poses)."""
        return PlanResponse.from_json(self._send("POST", PLAN_PATH, request.to_json()))

    def plan_front(self, request: PlanFrontRequest) -> PlanFrontResponse:
        """`POST /front`: one plan per jerk weight, and their time-jerk front."""
        return PlanFrontResponse.from_json(self._send("POST", FRONT_PATH, request.to_json()))

    def robots(self) -> list[Robot]:
        """`GET /robots`: the robot profiles the server plans for."""
        return robots_from_json(self._send("GET", ROBOTS_PATH))

    def _send(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        def attempt() -> dict[str, Any]:
            with _transport_errors():
                return _decoded(self._http.request(method, path, json=body))

        return call_with_retries(self.retry, attempt)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> RestClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncRestClient:
    """The asyncio twin of `RestClient` (httpx.AsyncClient): the same methods, awaited."""

    def __init__(self, base_url: str, *, timeout_s: float = DEFAULT_TIMEOUT_S, retry: RetryPolicy | None = None):
        self.retry = retry or RetryPolicy()
        self._http = httpx.AsyncClient(base_url=base_url, timeout=timeout_s)

    async def plan(self, request: PlanRequest) -> PlanResponse:
        """`POST /plan`: the trajectory through the request's waypoints (or poses)."""
        return PlanResponse.from_json(await self._send("POST", PLAN_PATH, request.to_json()))

    async def plan_front(self, request: PlanFrontRequest) -> PlanFrontResponse:
        """`POST /front`: one plan per jerk weight, and their time-jerk front."""
        return PlanFrontResponse.from_json(await self._send("POST", FRONT_PATH, request.to_json()))

    async def robots(self) -> list[Robot]:
        """`GET /robots`: the robot profiles the server plans for."""
        return robots_from_json(await self._send("GET", ROBOTS_PATH))

    async def _send(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        async def attempt() -> dict[str, Any]:
            with _transport_errors():
                return _decoded(await self._http.request(method, path, json=body))

        return await call_with_retries_async(self.retry, attempt)

    async def close(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncRestClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
