"""A lean HTTP/1.1 client for the load generator: pre-built request bytes over a pool of keep-alive connections,
responses parsed only as far as their status and where they end.

httpx costs about 2 ms of CPU per request once a thousand are in flight, which made the load generator, not the
server, the bottleneck near 400 requests/s on 2 cores. This client does no header building, no body decoding and
no per-request allocation beyond one future, so one core drives well over 1,000 requests/s.

One request at a time per connection (no pipelining, which would queue requests behind each other on the server).
Connections open on demand up to `max_connections`; beyond that a request waits for one to come free, and
`connection_waits` counts those waits (a sign that the connection cap, not the schedule, set the send time).
Bodies: Content-Length, chunked, or (without either) until the server closes; 1xx heads are skipped.
"""

from __future__ import annotations

import asyncio
import contextlib
import ssl as ssl_module
from collections import deque

_HEAD_END = b"\r\n\r\n"
_CRLF = b"\r\n"


class ProtocolError(Exception):
    """The server sent something that is not an HTTP/1.1 response."""


class _Response:
    """Incremental parse of one response: `feed(buffer)` consumes what it can, `done` once the body ended."""

    def __init__(self) -> None:
        self.status = 0
        self.keep_alive = True
        self.done = False
        self._head = True
        self._remaining = 0  # body bytes still to skip (Content-Length) or of the current chunk
        self._chunked = False
        self._chunk_state = "size"  # "size", "data" (plus CRLF) or "trailer"
        self.until_close = False

    def feed(self, buffer: bytearray) -> None:
        while not self.done:
            if self._head:
                if not self._parse_head(buffer):
                    return
            elif self._chunked:
                if not self._parse_chunk(buffer):
                    return
            elif self.until_close:
                buffer.clear()
                return
            else:
                taken = min(self._remaining, len(buffer))
                del buffer[:taken]
                self._remaining -= taken
                if self._remaining:
                    return
                self.done = True

    def _parse_head(self, buffer: bytearray) -> bool:
        end = buffer.find(_HEAD_END)
        if end < 0:
            return False
        lines = bytes(buffer[:end]).split(_CRLF)
        del buffer[: end + len(_HEAD_END)]
        parts = lines[0].split(b" ", 2)
        if len(parts) < 2 or not parts[0].startswith(b"HTTP/1.") or not parts[1].isdigit():
            raise ProtocolError(f"bad status line {lines[0][:80]!r}")
        status = int(parts[1])
        if 100 <= status < 200:  # an interim response: the real one follows
            return True
        self.status, self._head = status, False
        self.keep_alive = parts[0] != b"HTTP/1.0"
        length: int | None = None
        for line in lines[1:]:
            name, _, value = line.partition(b":")
            name, value = name.strip().lower(), value.strip().lower()
            if name == b"content-length":
                length = int(value)
            elif name == b"transfer-encoding" and b"chunked" in value:
                self._chunked = True
            elif name == b"connection":
                self.keep_alive = value != b"close" and (self.keep_alive or value == b"keep-alive")
        if status in (204, 304) or (length is not None and not self._chunked):
            self._remaining = 0 if status in (204, 304) else int(length or 0)
            self.done = self._remaining == 0
        elif not self._chunked:
            self.until_close, self.keep_alive = True, False
        return True

    def _parse_chunk(self, buffer: bytearray) -> bool:
        if self._chunk_state == "data":
            taken = min(self._remaining, len(buffer))
            del buffer[:taken]
            self._remaining -= taken
            if self._remaining:
                return False
            self._chunk_state = "size"
            return True
        end = buffer.find(_CRLF)
        if end < 0:
            return False
        line = bytes(buffer[:end])
        del buffer[: end + len(_CRLF)]
        if self._chunk_state == "trailer":
            self.done = line == b""
            return True
        size = int(line.split(b";", 1)[0].strip() or b"0", 16)
        if size == 0:
            self._chunk_state = "trailer"
        else:
            self._chunk_state, self._remaining = "data", size + len(_CRLF)
        return True


class _Connection(asyncio.Protocol):
    """One keep-alive connection carrying one request at a time."""

    def __init__(self) -> None:
        self.transport: asyncio.Transport | None = None
        self.buffer = bytearray()
        self.response: _Response | None = None
        self.waiter: asyncio.Future[int] | None = None
        self.closed = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport

    def send(self, data: bytes, waiter: asyncio.Future[int]) -> None:
        assert self.transport is not None and not self.closed
        self.response, self.waiter = _Response(), waiter
        self.transport.write(data)

    def data_received(self, data: bytes) -> None:
        if self.response is None or self.waiter is None:  # nothing asked for: the server is misbehaving
            self.abort()
            return
        self.buffer += data
        try:
            self.response.feed(self.buffer)
        except (ProtocolError, ValueError) as exc:
            self._finish(exc)
            self.abort()
            return
        if self.response.done:
            if not self.response.keep_alive:
                self.abort()
            self._finish(None)

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        if self.response is not None and self.response.until_close and self.response.status:
            self.response.done = True
            self._finish(None)
        else:
            self._finish(ConnectionResetError("the server closed the connection"))

    def _finish(self, error: BaseException | None) -> None:
        waiter, self.waiter = self.waiter, None
        response = self.response
        if waiter is None or waiter.done() or response is None:
            return
        if error is None:
            waiter.set_result(response.status)
        else:
            waiter.set_exception(error)

    @property
    def reusable(self) -> bool:
        return not self.closed and self.response is not None and self.response.done and self.response.keep_alive

    def abort(self) -> None:
        self.closed = True
        if self.transport is not None:
            self.transport.abort()


class Http1Pool:
    """Keep-alive HTTP/1.1 connections to one host. `await request(data)` → (status code, loop time the bytes
    were written [s]); `close()` when done. Use within one event loop."""

    def __init__(self, host: str, port: int, *, tls: bool = False, max_connections: int = 64) -> None:
        if max_connections < 1:
            raise ValueError(f"max_connections must be ≥ 1, got {max_connections}")
        self.host, self.port = host, port
        self.ssl: ssl_module.SSLContext | None = ssl_module.create_default_context() if tls else None
        self.max_connections = max_connections
        self.opened = 0  # connections open or opening now
        self.connections_made = 0  # over the pool's life
        self.connection_waits = 0  # requests that waited for a free connection
        self._idle: deque[_Connection] = deque()
        self._waiters: deque[asyncio.Future[_Connection | None]] = deque()

    async def request(self, data: bytes) -> tuple[int, float]:
        """Send `data` (a whole request) on a free connection; the response's status and the write time [s]."""
        loop = asyncio.get_running_loop()
        connection = await self._acquire(loop)
        waiter: asyncio.Future[int] = loop.create_future()
        try:
            sent = loop.time()
            connection.send(data, waiter)
            status = await waiter
        except BaseException:
            connection.abort()  # cancelled or failed mid-response: its state is unknown
            self._release(connection)
            raise
        self._release(connection)
        return status, sent

    async def _acquire(self, loop: asyncio.AbstractEventLoop) -> _Connection:
        while self._idle:
            connection = self._idle.pop()  # the most recently used: its socket is warmest
            if not connection.closed:
                return connection
            self.opened -= 1
        if self.opened >= self.max_connections:
            self.connection_waits += 1
            waiter: asyncio.Future[_Connection | None] = loop.create_future()
            self._waiters.append(waiter)
            try:
                handed = await waiter
            except asyncio.CancelledError:
                self._give_back(waiter)
                raise
            if handed is not None:
                return handed
        else:
            self.opened += 1  # the slot handed over (handed None) is already counted
        return await self._open(loop)

    def _give_back(self, waiter: asyncio.Future[_Connection | None]) -> None:
        """A waiter was cancelled: pass on whatever it was handed just before (a connection or a free slot)."""
        with contextlib.suppress(ValueError):
            self._waiters.remove(waiter)
        if not waiter.done() or waiter.cancelled():
            return
        handed = waiter.result()
        if handed is not None:
            self._release(handed)
        else:
            self.opened -= 1
            self._wake()

    async def _open(self, loop: asyncio.AbstractEventLoop) -> _Connection:
        try:
            _, connection = await loop.create_connection(
                _Connection, self.host, self.port, ssl=self.ssl, server_hostname=self.host if self.ssl else None
            )
        except BaseException:
            self.opened -= 1
            self._wake()
            raise
        self.connections_made += 1
        return connection

    def _release(self, connection: _Connection) -> None:
        if connection.reusable:
            while self._waiters:
                waiter = self._waiters.popleft()
                if not waiter.done():
                    waiter.set_result(connection)
                    return
            self._idle.append(connection)
            return
        connection.abort()
        self.opened -= 1
        self._wake()

    def _wake(self) -> None:
        """A connection slot came free: let the first waiter open a new connection in it."""
        while self._waiters and self.opened < self.max_connections:
            waiter = self._waiters.popleft()
            if not waiter.done():
                self.opened += 1
                waiter.set_result(None)
                return

    def close(self) -> None:
        """Close every idle connection (busy ones close when their request ends or is cancelled)."""
        while self._idle:
            self._idle.pop().abort()
        self.opened = 0
