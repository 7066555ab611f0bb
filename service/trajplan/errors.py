"""The one error hierarchy of trajplan.

Every error a caller can see is a `TrajplanError`. Each subclass names its `kind`; the adapters map a kind to
an HTTP status and a gRPC code through one table (`trajplan.api.errors`), so no adapter invents codes.
`to_dict` / `from_dict` carry an error across a process boundary (the SQP workers) as plain data, class and all.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

# Every TrajplanError class by its name (filled as each class is defined): the classes `from_dict` rebuilds.
ERROR_CLASSES: dict[str, type[TrajplanError]] = {}


class TrajplanError(Exception):
    """Base of every expected failure. `kind` selects the status the adapters return; `field` is the request
    field at fault (a dotted path) where one is, `retry_after_s` the seconds a caller should wait before a retry
    where the error says."""

    kind = "internal"
    field: str | None = None
    retry_after_s: float | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        ERROR_CLASSES[cls.__name__] = cls

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def body(self) -> dict[str, str]:
        """The contract's error object `{"type", "field"?, "message"}`: what REST sends under `"error"` and the
        CLI prints for an invalid request."""
        return {"type": self.kind, "message": self.message}

    def to_dict(self) -> dict[str, Any]:
        """The error as plain data: `class` (the class's name) and the instance's attributes (`message`, and
        `field`, `reason`, `retry_after_s` where it has them). `TrajplanError.from_dict` rebuilds it."""
        return {"class": type(self).__name__, **vars(self)}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> TrajplanError:
        """The error `to_dict` gave, of the same class with the same attributes (the base class for a name no
        class has). Its constructor is not run: UnknownRobot builds its message from arguments not kept."""
        attributes = dict(data)
        cls = ERROR_CLASSES.get(str(attributes.pop("class", "")), TrajplanError)
        error = cls.__new__(cls)
        Exception.__init__(error, str(attributes.get("message", "")))
        vars(error).update(attributes)
        return error


ERROR_CLASSES[TrajplanError.__name__] = TrajplanError


class InvalidRequest(TrajplanError):
    """The request is malformed or violates the robot profile. `field` is a dotted path, e.g. `waypoints[3][1]`."""

    kind = "invalid_argument"
    field: str

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason

    def body(self) -> dict[str, str]:
        return {"type": self.kind, "field": self.field, "message": self.reason}


class UnknownRobot(InvalidRequest):
    """The request names a robot profile that is not installed."""

    MAX_SHOWN = 64  # characters of the requested name echoed in the message

    def __init__(self, name: str, known: list[str]) -> None:
        shown = name if len(name) <= self.MAX_SHOWN else name[: self.MAX_SHOWN] + "…"
        super().__init__("robot", f"unknown robot {shown!r}; known robots: {', '.join(sorted(known))}")


class BodyTooLarge(InvalidRequest):
    """The request body is over the server's limit [bytes], refused before it is parsed (`field` is `body`)."""

    kind = "body_too_large"

    def __init__(self, limit_bytes: int) -> None:
        super().__init__("body", f"request body over {limit_bytes} bytes")


class InfeasibleProblem(TrajplanError):
    """No trajectory through the waypoints keeps every limit (e.g. the path must overshoot a position limit)."""

    kind = "infeasible"


class Overloaded(TrajplanError):
    """The queue is full; the caller should retry after `retry_after_s` [s]."""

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
