"""The one error hierarchy of trajplan.

Every error a caller can see is a `TrajplanError`. Each subclass names its `kind`; the adapters map a kind to
an HTTP status and a gRPC code through one table (`trajplan.api.errors`), so no adapter invents codes.
"""

from __future__ import annotations

from typing import Any


class TrajplanError(Exception):
    """Base of every expected failure. `kind` selects the status the adapters return."""

    kind = "internal"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "message": self.message}


class InvalidRequest(TrajplanError):
    """The request is malformed or violates the robot profile. `field` is a dotted path, e.g. `waypoints[3][1]`."""

    kind = "invalid_argument"

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "field": self.field, "message": self.reason}


class UnknownRobot(InvalidRequest):
    """The request names a robot profile that is not installed."""

    MAX_SHOWN = 64  # characters of the requested name echoed in the message

    def __init__(self, name: str, known: list[str]) -> None:
        shown = name if len(name) <= self.MAX_SHOWN else name[: self.MAX_SHOWN] + "…"
        super().__init__("robot", f"unknown robot {shown!r}; known robots: {', '.join(sorted(known))}")


class InfeasibleProblem(TrajplanError):
    """No trajectory through the waypoints keeps every limit (e.g. the path must overshoot a position limit)."""

    kind = "infeasible"


class Overloaded(TrajplanError):
    """The queue is full; the caller should retry later."""

    kind = "overloaded"

    def __init__(self, message: str = "server overloaded, retry later", retry_after_s: float = 1.0) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class DeadlineExceeded(TrajplanError):
    """The request's deadline passed before its plan was ready."""

    kind = "deadline_exceeded"


class Unavailable(TrajplanError):
    """The service cannot take the request now: shutting down, or the worker holding it died."""

    kind = "unavailable"


class ModelError(TrajplanError):
    """A model in the store is missing, tampered with or does not match its configuration."""

    kind = "internal"
