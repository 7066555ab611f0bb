"""The one table from error kinds (`trajplan.errors.TrajplanError.kind`) to HTTP status and gRPC code.

Adapters never invent codes: REST and gRPC both look an error up here, and an HTTP error the web framework (or the
HTTP server) answers itself gets its kind here too (`framework_error`).
"""

from __future__ import annotations

from dataclasses import dataclass

import grpc

from trajplan.errors import TrajplanError


@dataclass(frozen=True)
class ErrorCodes:
    http_status: int
    grpc_code: grpc.StatusCode


ERROR_TABLE: dict[str, ErrorCodes] = {
    "invalid_argument": ErrorCodes(422, grpc.StatusCode.INVALID_ARGUMENT),
    # A body over the limit, refused before it is read; over gRPC grpc itself answers a message over the same
    # limit with RESOURCE_EXHAUSTED ("Received message larger than max").
    "body_too_large": ErrorCodes(413, grpc.StatusCode.RESOURCE_EXHAUSTED),
    "infeasible": ErrorCodes(422, grpc.StatusCode.FAILED_PRECONDITION),
    "overloaded": ErrorCodes(503, grpc.StatusCode.RESOURCE_EXHAUSTED),
    "deadline_exceeded": ErrorCodes(504, grpc.StatusCode.DEADLINE_EXCEEDED),
    "unavailable": ErrorCodes(503, grpc.StatusCode.UNAVAILABLE),
    "internal": ErrorCodes(500, grpc.StatusCode.INTERNAL),
    # Outcomes no handler raises, listed so that every outcome a request can have is in this one table (and in
    # the `status` label of trajplan_request_duration_seconds): a REST method other than the route's, and a
    # client that went away before its answer (499, as nginx logs it; gRPC's cancelled call).
    "method_not_allowed": ErrorCodes(405, grpc.StatusCode.UNIMPLEMENTED),
    "client_disconnect": ErrorCodes(499, grpc.StatusCode.CANCELLED),
}
# Seconds a client should wait before retrying a 503 when the error does not say.
DEFAULT_RETRY_AFTER_S = 1.0
# What a 5xx the framework answered itself says: the details are in the server's log.
INTERNAL_MESSAGE = "internal error; the server logged the details"


def codes_for_kind(kind: str) -> ErrorCodes:
    """The HTTP status and gRPC code of an error kind (unknown kinds are internal errors)."""
    return ERROR_TABLE.get(kind, ERROR_TABLE["internal"])


def codes_for(error: TrajplanError) -> ErrorCodes:
    """The HTTP status and gRPC code of `error`."""
    return codes_for_kind(error.kind)


def http_status_for(error: TrajplanError) -> int:
    """The HTTP status of `error`: the table's for its kind, or the one the framework answered (FrameworkError)."""
    return error.http_status if isinstance(error, FrameworkError) else codes_for(error).http_status


def retry_after_s(error: TrajplanError) -> float | None:
    """Seconds for a `Retry-After` header [s]: every 503 carries one (the error's own, else the default), other
    statuses none."""
    if http_status_for(error) != 503:
        return None
    return error.retry_after_s if error.retry_after_s is not None else DEFAULT_RETRY_AFTER_S


def kind_for_http_status(status: int) -> str:
    """The error kind of an HTTP status the framework answered itself: the kind of the one row with that status
    (405 method_not_allowed, 413 body_too_large); otherwise below 500 (404 no such path, 400 a body it could not
    read, 408 a body too slow) the request was at fault, invalid_argument, and from 500 on internal."""
    kinds = [kind for kind, codes in ERROR_TABLE.items() if codes.http_status == status]
    if len(kinds) == 1:
        return kinds[0]
    return "invalid_argument" if status < 500 else "internal"


class FrameworkError(TrajplanError):
    """An HTTP error the web framework or the HTTP server answered itself with `http_status`, of the kind
    `kind_for_http_status` gives; a 5xx says no more than INTERNAL_MESSAGE."""

    def __init__(self, http_status: int, detail: str) -> None:
        super().__init__(detail if http_status < 500 else INTERNAL_MESSAGE)
        self.kind = kind_for_http_status(http_status)
        self.http_status = http_status
