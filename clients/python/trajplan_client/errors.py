"""The contract's errors as exceptions, mapped from an HTTP status and error body or from a gRPC status.

REST errors are `{"error": {"type", "field"?, "message"}}` (503 with `Retry-After`); gRPC errors carry the same
`type` (and `field`, or the seconds to wait) in trailing metadata. The `type` decides the class; the status code
decides it only when the server did not say (a proxy's 503, a client-side deadline, a refused connection).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import grpc

ERROR_TYPE_KEY = "trajplan-error-type"
ERROR_FIELD_KEY = "trajplan-error-field"
ERROR_RETRY_AFTER_KEY = "trajplan-retry-after-s"


class TrajplanClientError(Exception):
    """Base of every error the clients raise. `kind` is the contract's error `type` (e.g. "internal");
    `status` the HTTP status or gRPC code name it came with."""

    kind = "error"

    def __init__(self, message: str, *, status: int | str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.status = status


class InvalidArgument(TrajplanClientError):
    """The request was refused as invalid; `field` names the offending field, e.g. `waypoints[1][3]`."""

    kind = "invalid_argument"

    def __init__(self, message: str, *, field: str, status: int | str | None = None) -> None:
        super().__init__(f"{field}: {message}" if not message.startswith(f"{field}:") else message, status=status)
        self.field = field


class BodyTooLarge(InvalidArgument):
    """The request body was over the server's limit (HTTP 413); `field` is `body`."""

    kind = "body_too_large"


class Infeasible(TrajplanClientError):
    """No trajectory through the waypoints keeps every limit."""

    kind = "infeasible"


class RetryableError(TrajplanClientError):
    """The server could not take the request now; `retry_after_s` [s] is how long it asked the client to wait
    (None when it did not say)."""

    def __init__(self, message: str, *, retry_after_s: float | None = None, status: int | str | None = None) -> None:
        super().__init__(message, status=status)
        self.retry_after_s = retry_after_s


class Overloaded(RetryableError):
    """The server's queue is full (HTTP 503, gRPC RESOURCE_EXHAUSTED)."""

    kind = "overloaded"


class Unavailable(RetryableError):
    """The server is shutting down or starting, or could not be reached."""

    kind = "unavailable"


class DeadlineExceeded(TrajplanClientError):
    """The plan was not ready within its deadline (the request's `timeout_ms` or the client's timeout)."""

    kind = "deadline_exceeded"


class InternalError(TrajplanClientError):
    """The server failed; its log holds the details."""

    kind = "internal"


_BY_KIND: dict[str, type[TrajplanClientError]] = {
    cls.kind: cls
    for cls in (InvalidArgument, BodyTooLarge, Infeasible, Overloaded, Unavailable, DeadlineExceeded, InternalError)
}
_KIND_BY_HTTP_STATUS = {422: "invalid_argument", 400: "invalid_argument", 413: "body_too_large",
                        503: "unavailable", 504: "deadline_exceeded", 500: "internal"}
_KIND_BY_GRPC_CODE = {
    grpc.StatusCode.INVALID_ARGUMENT: "invalid_argument",
    grpc.StatusCode.FAILED_PRECONDITION: "infeasible",
    grpc.StatusCode.DEADLINE_EXCEEDED: "deadline_exceeded",
    grpc.StatusCode.UNAVAILABLE: "unavailable",
    grpc.StatusCode.INTERNAL: "internal",
    # RESOURCE_EXHAUSTED is an overload only when the server says so (metadata): grpc itself uses it for a reply
    # over the client's receive limit, which no retry cures.
}


def error_from_http(status: int, body: Any, retry_after: str | None) -> TrajplanClientError:
    """The exception for an HTTP error response: `body` the decoded JSON (or None), `retry_after` the header."""
    error = body.get("error") if isinstance(body, Mapping) else None
    error = error if isinstance(error, Mapping) else {}
    kind = str(error.get("type") or _KIND_BY_HTTP_STATUS.get(status, "error"))
    message = str(error.get("message") or f"HTTP {status}")
    field = error.get("field")
    return _build(kind, message, status=status, field=str(field) if field else None, retry_after=retry_after)


def error_from_rpc(error: grpc.RpcError) -> TrajplanClientError:
    """The exception for a failed gRPC call (sync or grpc.aio)."""
    code: grpc.StatusCode = error.code()
    metadata = _metadata(error.trailing_metadata())
    kind = metadata.get(ERROR_TYPE_KEY) or _KIND_BY_GRPC_CODE.get(code, "error")
    message = str(error.details() or code.name)
    return _build(kind, message, status=code.name, field=metadata.get(ERROR_FIELD_KEY),
                  retry_after=metadata.get(ERROR_RETRY_AFTER_KEY))


def _build(
    kind: str, message: str, *, status: int | str, field: str | None, retry_after: str | None
) -> TrajplanClientError:
    cls = _BY_KIND.get(kind, TrajplanClientError)
    if issubclass(cls, InvalidArgument):
        return cls(message, field=field or "body", status=status)
    if issubclass(cls, RetryableError):
        return cls(message, retry_after_s=_seconds(retry_after), status=status)
    error = cls(message, status=status)
    if cls is TrajplanClientError:
        error.kind = kind
    return error


def _seconds(value: str | None) -> float | None:
    """A Retry-After value in seconds (the HTTP-date form is not used by trajplan and reads as None)."""
    try:
        seconds = float(value) if value is not None else None
    except ValueError:
        return None
    return seconds if seconds is not None and seconds >= 0 else None


def _metadata(pairs: Iterable[tuple[str, str | bytes]] | None) -> dict[str, str]:
    return {key: value.decode() if isinstance(value, bytes) else value for key, value in pairs or ()}
