"""docs/api.md is tested against what the code serves: every field of the request and response models and of their
gRPC messages (with its field number), every error kind with its HTTP status and gRPC code from the one error
table, every metric with its type and labels, every endpoint. A name added to the code and not to the document
fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.routing import iter_route_contexts
from pydantic import BaseModel
from trajplan.api import grpc as grpc_api
from trajplan.api import schemas
from trajplan.api.errors import ERROR_TABLE
from trajplan.api.proto import planner_pb2
from trajplan.api.rest import create_app
from trajplan.metrics import STAGES, Metrics

DOC = Path(__file__).resolve().parents[2] / "docs" / "api.md"
# Each model and message is documented in its own section of docs/api.md.
MODEL_SECTIONS: list[tuple[type[BaseModel], str]] = [
    (schemas.PlanRequestModel, "Plan request"),
    (schemas.LimitOverrides, "Plan request"),
    (schemas.JointStateModel, "Plan request"),
    (schemas.PoseModel, "Plan request"),
    (schemas.FrontResponseModel, "Pareto front"),
    (schemas.FrontPointModel, "Pareto front"),
    (schemas.RobotListModel, "Robots"),
    (schemas.RobotInfoModel, "Robots"),
    (schemas.RobotLimitsModel, "Robots"),
    (schemas.PlanResponseModel, "Plan response"),
    (schemas.SampleArrays, "Samples"),
    (schemas.JointTrajectory, "Samples"),
    (schemas.JointTrajectoryPoint, "Samples"),
    (schemas.ErrorDetail, "Errors"),
    (schemas.Readiness, "Endpoints"),
]
# (message, section, how its gRPC column names it: the number alone, or the message name then the number)
MESSAGE_SECTIONS: list[tuple[str, str, str]] = [
    ("PlanRequest", "Plan request", "{number} "),
    ("PlanResponse", "Plan response", "{number} "),
    ("Samples", "Samples", "{number} "),
    ("JointTrajectory", "Samples", "`JointTrajectory` {number} "),
    ("JointTrajectoryPoint", "Samples", "`JointTrajectoryPoint` {number} "),
]


def sections() -> dict[str, str]:
    """docs/api.md's `## ` sections: title → text."""
    parts = re.split(r"^## (.+)$", DOC.read_text(), flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def rows(text: str) -> dict[str, list[list[str]]]:
    """The table rows of `text` by their first cell (a `name` in backticks): name → the rows' cells."""
    found: dict[str, list[list[str]]] = {}
    for line in text.splitlines():
        cells = [cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip().strip("|"))]  # not at \|
        if line.startswith("|") and re.fullmatch(r"`[^`]+`", cells[0]):
            found.setdefault(cells[0].strip("`"), []).append(cells)
    return found


@pytest.mark.parametrize(("model", "section"), MODEL_SECTIONS, ids=[m.__name__ for m, _ in MODEL_SECTIONS])
def test_every_model_field_is_documented_in_its_section(model: type[BaseModel], section: str) -> None:
    text = sections()[section]
    missing = [name for name in model.model_fields if f"`{name}`" not in text]
    assert not missing, f"{model.__name__} fields missing from docs/api.md § {section}: {missing}"


@pytest.mark.parametrize(("message", "section", "column"), MESSAGE_SECTIONS, ids=[m[0] for m in MESSAGE_SECTIONS])
def test_every_grpc_field_is_documented_with_its_number(message: str, section: str, column: str) -> None:
    table = rows(sections()[section])
    descriptor = planner_pb2.DESCRIPTOR.message_types_by_name[message]
    for field in descriptor.fields:
        cells = table.get(field.name, [])
        assert any(row[1].startswith(column.format(number=field.number)) for row in cells), (
            f"{message}.{field.name} = {field.number} is not a row of docs/api.md § {section}: {cells}"
        )


def test_every_error_kind_has_its_http_status_and_grpc_code() -> None:
    table = rows(sections()["Errors"])
    for kind, codes in ERROR_TABLE.items():
        assert kind in table, f"error kind {kind} missing from docs/api.md § Errors"
        (row,) = table[kind]
        assert row[1].startswith(str(codes.http_status)), (kind, row)
        assert row[2] == codes.grpc_code.name, (kind, row)


def test_every_metric_is_documented_with_its_type_and_labels() -> None:
    table = rows(sections()["Metrics"])
    metrics = Metrics()
    for family in metrics.registry.collect():
        name = family.name + ("_total" if family.type == "counter" else "")
        assert name in table, f"metric {name} missing from docs/api.md § Metrics"
        (row,) = table[name]
        assert row[1] == family.type, (name, row)
        collector = metrics.registry._names_to_collectors[family.name]  # the collector's own label names
        for label in getattr(collector, "_labelnames", ()):
            assert f"`{label}`" in row[2], (name, label, row)


def test_every_stage_is_documented_in_the_metric_and_the_timings() -> None:
    """Each `stage` label value of trajplan_stage_duration_seconds, in its row and among `timings_ms`'s keys."""
    (metric,) = rows(sections()["Metrics"])["trajplan_stage_duration_seconds"]
    (timings,) = rows(sections()["Plan response"])["timings_ms"]
    for stage in STAGES:
        assert f"`{stage}`" in metric[2], stage
        assert f"`{stage}`" in timings[3], stage


def test_every_grpc_error_metadata_key_is_documented() -> None:
    text = sections()["Errors"]
    for key in (grpc_api.ERROR_TYPE_KEY, grpc_api.ERROR_FIELD_KEY, grpc_api.ERROR_RETRY_AFTER_KEY):
        assert f"`{key}`" in text, key


def test_every_endpoint_is_documented() -> None:
    app = create_app(None, Metrics(), max_body_bytes=1024)  # type: ignore[arg-type]  # routes only, never called
    text = sections()["Endpoints"]
    routes = list(iter_route_contexts(app.routes))  # app.routes holds the included router itself, unexpanded
    served = [
        f"{method} {route.path}"
        for route in routes
        for method in sorted(route.methods or ())
        if method != "HEAD" and "oauth2-redirect" not in str(route.path)  # Swagger UI's OAuth2 page: no OAuth here
    ]
    assert {"POST /plan", "GET /docs", "GET /redoc", "GET /openapi.json"} <= set(served)
    missing = [endpoint for endpoint in served if f"`{endpoint}`" not in text]
    assert not missing, f"endpoints missing from docs/api.md § Endpoints: {missing}"
    mounts = [route.path for route in routes if route.methods is None]
    assert mounts, "no mount found: the docs' static files are served from one"
    assert all(f"`{path}/`" in text for path in mounts), mounts


def test_the_readme_links_the_api_document() -> None:
    assert "(docs/api.md)" in (DOC.parents[1] / "README.md").read_text()
