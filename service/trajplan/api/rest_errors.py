"""REST's side of the one error table (`trajplan.api.errors`): the one function that builds every error response
REST sends, and the one function that registers the exception handlers answering every error with it."""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable, Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from trajplan.api.deps import set_outcome
from trajplan.api.errors import INTERNAL_MESSAGE, FrameworkError, http_status_for, retry_after_s
from trajplan.api.schemas import error_field
from trajplan.errors import BodyTooLarge, InvalidRequest, TrajplanError


def error_response(error: TrajplanError, headers: Mapping[str, str] | None = None) -> JSONResponse:
    """The REST answer of `error`: `{"error": error.body()}` with its status from the table, a Retry-After [s,
    whole, rounded up] on every 503, and `headers` (a 405's Allow)."""
    retry = retry_after_s(error)
    retry_header = {"Retry-After": str(max(1, math.ceil(retry)))} if retry is not None else {}
    return JSONResponse(
        {"error": error.body()}, status_code=http_status_for(error), headers={**(headers or {}), **retry_header}
    )


class BodyOverLimit(StarletteHTTPException):
    """`error` raised while the body streams in, as an HTTPException: FastAPI's body reading passes that on (any
    other exception there it answers as a 400)."""

    def __init__(self, error: BodyTooLarge) -> None:
        super().__init__(http_status_for(error), error.message)
        self.error = error


def invalid_request(exc: RequestValidationError) -> InvalidRequest:
    """The first error FastAPI's validation found, naming its field (`body` for bytes that are no JSON)."""
    errors = exc.errors()
    first: dict[str, Any] = dict(errors[0]) if errors else {"loc": ("body",), "msg": "invalid request"}
    if first.get("type") == "json_invalid":
        return InvalidRequest("body", f"not valid JSON: {dict(first.get('ctx') or {}).get('error', first['msg'])}")
    return InvalidRequest(error_field(tuple(first["loc"])), str(first["msg"]))


def http_error(exc: StarletteHTTPException) -> TrajplanError:
    """An HTTP error raised in the app: the body limit's BodyTooLarge, or one of the framework's own (404, 405)."""
    return exc.error if isinstance(exc, BodyOverLimit) else FrameworkError(exc.status_code, str(exc.detail))


# Each exception the app can end in → its TrajplanError. Anything else is a bug: its details stay in the log
# (uvicorn logs the traceback; Starlette re-raises after this response), the body says nothing of them.
TRANSLATIONS: dict[type[Exception], Callable[[Any], TrajplanError]] = {
    TrajplanError: lambda exc: exc,
    RequestValidationError: invalid_request,
    StarletteHTTPException: http_error,
    Exception: lambda exc: TrajplanError(INTERNAL_MESSAGE),
}


def register_error_handlers(app: FastAPI) -> None:
    """Answer every exception in TRANSLATIONS as `error_response` of its TrajplanError, recording the error's
    kind as the request's outcome."""
    for exception_type, translate in TRANSLATIONS.items():
        app.add_exception_handler(exception_type, _handler(translate))


def _handler(translate: Callable[[Any], TrajplanError]) -> Callable[[Request, Any], Awaitable[Response]]:
    async def handle(request: Request, exc: Exception) -> Response:
        error = translate(exc)
        set_outcome(request, error.kind)
        return error_response(error, exc.headers if isinstance(exc, StarletteHTTPException) else None)

    return handle
