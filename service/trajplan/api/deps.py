"""What the REST routes depend on, each named once (the FastAPI template's `api/deps.py`): the shared resources
that trajplan.main starts in the lifespan and `create_app` puts on `app.state`, and the request's outcome that
the routes and the error handlers record for PlanMiddleware's `trajplan_request_duration_seconds`."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService

OUTCOME_KEY = "trajplan_outcome"  # in the ASGI scope's state: "ok" or an error kind


# Both are `async def`: FastAPI runs a plain `def` dependency in its thread pool, a thread hand-off per request
# to read an attribute.
async def get_service(request: Request) -> PlanningService:
    service: PlanningService = request.app.state.service
    return service


async def get_metrics(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


ServiceDep = Annotated[PlanningService, Depends(get_service)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]


def set_outcome(request: Request, outcome: str) -> None:
    """Record the request's outcome ("ok" or an error kind of trajplan.api.errors.ERROR_TABLE)."""
    request.scope.setdefault("state", {})[OUTCOME_KEY] = outcome
