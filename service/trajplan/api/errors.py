"""The one table from error kinds (`trajplan.errors.TrajplanError.kind`) to HTTP status and gRPC code.

Adapters never invent codes: REST and gRPC both look an error up here.
"""

from __future__ import annotations

from dataclasses import dataclass

import grpc

from trajplan.errors import Overloaded, TrajplanError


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
}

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
    return error.retry_after_s if isinstance(error, Overloaded) else DEFAULT_RETRY_AFTER_S
