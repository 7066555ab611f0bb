"""uvicorn's h11 protocol with the read deadlines and the connection cap that uvicorn 0.54 does not have.

uvicorn (h11 or httptools) only times out an idle keep-alive connection: a client that sends a request's head or
body slowly (or connects and sends nothing) holds its connection, and a file descriptor, for ever. This subclass
keeps one deadline per connection:

- head: from the connection (or a keep-alive request's first byte) until the request's head is complete;
- body: from the complete head until the end of the body.

A connection past its deadline gets a 408 (when no response has started) and is closed, so the app sees a client
disconnect. A connection beyond `max_connections` gets a 503 (overloaded) and is closed at once. Both are REST's
one error response (`trajplan.api.rest_errors.error_response`). Each close is reported to
`on_close(reason)` with reason "header_timeout", "body_timeout" or "over_limit".
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from typing import ClassVar

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from trajplan.api.errors import FrameworkError
from trajplan.api.rest_errors import error_response
from trajplan.errors import Overloaded, TrajplanError

CLOSE_REASONS = ("header_timeout", "body_timeout", "over_limit")


@dataclass(frozen=True)
class ConnectionLimits:
    """Deadlines [s] for a request's head and body, and the most connections open at once."""

    header_timeout_s: float
    body_timeout_s: float
    max_connections: int
    on_close: Callable[[str], None] | None = None


def _raw_response(error: TrajplanError) -> bytes:
    """The complete HTTP/1.1 response of `error` (REST's one error response, `error_response`), closing the
    connection."""
    response = error_response(error)
    status = HTTPStatus(response.status_code)
    head = f"HTTP/1.1 {status.value} {status.phrase}\r\n".encode()
    headers = b"".join(name + b": " + value + b"\r\n" for name, value in response.raw_headers)
    return head + headers + b"connection: close\r\n\r\n" + response.body


def guarded_protocol(limits: ConnectionLimits) -> type[asyncio.Protocol]:
    """An `H11Protocol` subclass enforcing `limits`, for `uvicorn.Config(http=...)`."""

    class GuardedH11Protocol(_GuardedH11Protocol):
        pass

    GuardedH11Protocol.limits = limits
    return GuardedH11Protocol


class _GuardedH11Protocol(H11Protocol):
    limits: ClassVar[ConnectionLimits]
    _read_timer: asyncio.TimerHandle | None = None
    _read_phase: str | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        super().connection_made(transport)  # type: ignore[arg-type]
        if len(self.connections) > self.limits.max_connections:
            message = f"more than {self.limits.max_connections} connections are open; retry later"
            self._refuse(_raw_response(Overloaded(message, retry_after_s=1.0)), "over_limit")
            return
        self._arm("header_timeout")

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._follow_state()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._follow_state()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _follow_state(self) -> None:
        """Arm the deadline of what the client still owes: an incomplete head, an incomplete body, or nothing."""
        state = self.conn.their_state
        if self.transport.is_closing():
            self._disarm()
        elif state is h11.SEND_BODY:
            self._arm("body_timeout")
        elif state is h11.IDLE and self.conn.trailing_data[0]:  # part of a head is buffered
            self._arm("header_timeout")
        else:  # head and body received, or idle between requests (uvicorn's keep-alive timeout applies)
            self._disarm()

    def _arm(self, phase: str) -> None:
        if self._read_phase == phase:
            return  # the deadline runs from the start of the phase, not from the last byte
        self._disarm()
        seconds = self.limits.header_timeout_s if phase == "header_timeout" else self.limits.body_timeout_s
        self._read_phase = phase
        self._read_timer = self.loop.call_later(seconds, self._expired, phase, seconds)

    def _disarm(self) -> None:
        if self._read_timer is not None:
            self._read_timer.cancel()
        self._read_timer, self._read_phase = None, None

    def _expired(self, phase: str, seconds: float) -> None:
        self._read_timer, self._read_phase = None, None
        if self.transport.is_closing():
            return
        part = "head" if phase == "header_timeout" else "body"
        started = self.cycle is not None and self.cycle.response_started
        timeout = FrameworkError(HTTPStatus.REQUEST_TIMEOUT, f"request {part} not received within {seconds:g} s")
        response = b"" if started else _raw_response(timeout)
        self._refuse(response, phase)

    def _refuse(self, response: bytes, reason: str) -> None:
        if response:
            self.transport.write(response)
        self.transport.close()
        if self.limits.on_close is not None:
            self.limits.on_close(reason)
