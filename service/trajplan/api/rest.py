"""The REST adapter's app factory: the routes of `trajplan.api.routes`, the error handlers of
`trajplan.api.rest_errors` (every error through the one table in `trajplan.api.errors`) and PlanMiddleware. It
holds no planning logic."""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractAsyncContextManager

from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from trajplan import __version__
from trajplan.api.deps import OUTCOME_KEY
from trajplan.api.rest_errors import BodyOverLimit, error_response, register_error_handlers
from trajplan.api.routes import PLANNING_PATHS, router
from trajplan.errors import BodyTooLarge
from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService


def create_app(
    service: PlanningService,
    metrics: Metrics,
    *,
    max_body_bytes: int,
    lifespan: Callable[[FastAPI], AbstractAsyncContextManager[None]] | None = None,
) -> FastAPI:
    """The REST app over `service`. `lifespan` starts and stops the shared resources (see trajplan.main)."""
    app = FastAPIOffline(  # /docs and /redoc from the package's own Swagger UI and ReDoc files, no CDN
        title="trajplan",
        version=__version__,
        description="Time-jerk optimal quintic B-spline trajectories through joint-space waypoints. "
        "Units: radians, seconds.",
        lifespan=lifespan,
    )
    app.state.service = service
    app.state.metrics = metrics
    register_error_handlers(app)
    app.include_router(router)
    app.add_middleware(PlanMiddleware, metrics=metrics, max_body_bytes=max_body_bytes)
    return app


class PlanMiddleware:
    """For `POST /plan` and `POST /front`: refuses a body over `max_body_bytes` with BodyTooLarge (413) before it
    is parsed (by Content-Length, or while it streams in), and records the request's duration by protocol and
    outcome (a client that went away before its response started is `client_disconnect`, never `internal`)."""

    def __init__(self, app: ASGIApp, *, metrics: Metrics, max_body_bytes: int) -> None:
        self.app = app
        self.metrics = metrics
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] not in PLANNING_PATHS:
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        state = scope.setdefault("state", {})
        try:
            length = int(dict(scope["headers"]).get(b"content-length", b"0"))
        except ValueError:
            length = 0
        if length > self.max_body_bytes:
            error = BodyTooLarge(self.max_body_bytes)
            await error_response(error)(scope, receive, send)
            self.metrics.observe_request("rest", error.kind, time.perf_counter() - start)
            return

        received = 0
        too_large = disconnected = responded = False

        async def limited_receive() -> Message:
            nonlocal received, too_large, disconnected
            message = await receive()
            if message["type"] == "http.disconnect" and not responded:
                disconnected = True
            elif message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body_bytes:
                    too_large = True
                    raise BodyOverLimit(BodyTooLarge(self.max_body_bytes))
            return message

        async def watched_send(message: Message) -> None:
            nonlocal responded
            responded = responded or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, watched_send)
        finally:  # an unexpected exception (a 500) is still counted, as "internal"
            outcome = state.get(OUTCOME_KEY, "internal")
            if too_large:
                outcome = BodyTooLarge.kind
            elif disconnected:
                outcome = "client_disconnect"
            self.metrics.observe_request("rest", outcome, time.perf_counter() - start)
