"""The one table from error kinds (`trajplan.errors.TrajplanError.kind`) to HTTP status and gRPC code.

Adapters never invent codes: REST and gRPC both look an error up here.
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


def kind_for_http_status(status: int) -> str:
    """The error kind of an HTTP error the web framework raised itself (routing, body parsing)."""
    if status == ERROR_TABLE["method_not_allowed"].http_status:
        return "method_not_allowed"
    return "invalid_argument" if status < 500 else "internal"

# Seconds a client should wait before retrying a 503 when the error does not say.
DEFAULT_RETRY_AFTER_S = 1.0


def codes_for_kind(kind: str) -> ErrorCodes:
    """The HTTP status and gRPC code of an error kind (unknown kinds are internal errors)."""
    return ERROR_TABLE.get(kind, ERROR_TABLE["internal"])


def codes_for(error: TrajplanError) -> ErrorCodes:
    """The HTTP status and gRPC code of `error`."""
    return codes_for_kind(error.kind)


def retry_after_s(error: TrajplanError) -> float | None:
    """Seconds for a `Retry-After` header: every 503 carries one, other statuses none."""
    if codes_for(error).http_status != 503:
        return None
    return error.retry_after_s if error.retry_after_s is not None else DEFAULT_RETRY_AFTER_S
