"""The one plan result, field by field, in its three forms: `PlanResult.to_dict()` (what the service answers and
REST sends), the REST response model the routes declare (`PlanResponseModel`, `FrontResponseModel`) and the
gRPC messages (`PlanResponse`, `PlanFrontResponse`), with the adapter's mapping between dict and message
(`response_from_dict` / `response_to_dict` and the front's). A field added in one place and not the others
fails a test that names it. The proto's field lists are read from its descriptors."""

from __future__ import annotations

import types
import typing
from typing import Any

import numpy as np
import pytest
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from pydantic import BaseModel
from trajplan.api import grpc as grpc_api
from trajplan.api import routes
from trajplan.api.proto import planner_pb2
from trajplan.api.schemas import (
    FrontPointModel,
    FrontResponseModel,
    JointTrajectory,
    JointTrajectoryPoint,
    PlanResponseModel,
    SampleArrays,
)
from trajplan.core.feasibility import SAMPLE_SERIES, joint_trajectory
from trajplan.core.front import front_response
from trajplan.core.planner import PlanResult, PlanStatus
from trajplan.core.sqp import SolverStatus

# Where the proto legitimately differs from the REST models: (message, field) → why. Keep it this small.
PROTO_ONLY: dict[tuple[str, str], str] = {
    # REST's `samples` is one of two shapes (SampleArrays | JointTrajectory); the proto's Samples holds the arrays
    # shape's fields and carries the other shape as this sub-message (a proto3 field cannot be a union of a message
    # and bare repeated fields).
    ("Samples", "joint_trajectory"): "the JointTrajectory shape of REST's samples union",
}

JOINTS = ["j1", "j2"]
ARRAYS: dict[str, Any] = {"t": [0.0, 0.25, 0.5]} | {
    name: [[0.1 * i + order, -0.2 * i - order] for i in range(3)] for order, name in enumerate(SAMPLE_SERIES)
}


def full_result(samples: dict[str, Any] | None = None) -> PlanResult:
    """A PlanResult with every field set to a value that is not its proto3 default (so an unmapped field shows)."""
    return PlanResult(
        status=PlanStatus.OPTIMAL,
        knots=np.array([0.0] * 6 + [1.5] * 6),
        coefficients=np.array([[0.0, 0.5], [0.25, 0.75], [0.5, 1.0], [0.75, 1.25], [1.0, 1.5], [1.25, 1.75]]),
        waypoint_times=np.array([0.0, 0.75, 1.5]),
        duration=1.5,
        jerk=2.25,
        objective=1.875,
        iterations=7,
        warm_start="model",
        model_version="gen3-test-1",
        max_limit_ratio={"position": 0.5, "velocity": 0.75, "acceleration": 0.875, "jerk": 1.0},
        timings_ms={"inference": 0.5, "sqp": 2.0, "total": 3.0},
        samples=ARRAYS if samples is None else samples,
        solver_status=SolverStatus.CONVERGED,
        warm_start_note="the model's start was not finite",
        waypoints=np.array([[0.0, 0.5], [0.5, 1.0], [1.25, 1.75]]),
    )


def minimal_result() -> PlanResult:
    """The same with every optional field left out (no model, no note, no poses, no samples)."""
    result = full_result()
    result.model_version = result.warm_start_note = result.samples = result.waypoints = None
    result.warm_start = "heuristic"
    return result


def round_trip(data: dict[str, Any]) -> dict[str, Any]:
    """The plan response dict through the gRPC message and back (as a client reads it)."""
    message = planner_pb2.PlanResponse.FromString(grpc_api.response_from_dict(data).SerializeToString())
    return grpc_api.response_to_dict(message)


def proto_fields(descriptor: Descriptor) -> set[str]:
    return {f.name for f in descriptor.fields if (descriptor.name, f.name) not in PROTO_ONLY}


def mismatches(**sources: set[str]) -> list[str]:
    """One line per field not in every source: which have it and which lack it."""
    lines = []
    for name in sorted(set().union(*sources.values())):
        lacking = [where for where, names in sources.items() if name not in names]
        if lacking:
            having = [where for where in sources if where not in lacking]
            lines.append(f"field {name!r}: in {', '.join(having)}; missing from {', '.join(lacking)}")
    return lines


# ---------------------------------------------------------------------------------------------- plan response


def test_the_plan_routes_declare_the_models_compared_here() -> None:
    # The routes send the service's dict (to_dict) as JSON themselves; response_model is what the API document
    # promises, so the dict and the model must agree.
    declared = {route.path: route.response_model for route in routes.router.routes if hasattr(route, "path")}
    assert declared[routes.PLAN_PATH] is PlanResponseModel
    assert declared[routes.FRONT_PATH] is FrontResponseModel
    methods = planner_pb2.DESCRIPTOR.services_by_name["Planner"].methods_by_name
    assert methods["Plan"].output_type is planner_pb2.PlanResponse.DESCRIPTOR
    assert methods["PlanFront"].output_type is planner_pb2.PlanFrontResponse.DESCRIPTOR


def test_plan_response_fields_are_the_same_in_the_result_the_rest_model_and_the_proto() -> None:
    data = full_result().to_dict()
    assert mismatches(
        **{
            "PlanResponse (proto)": proto_fields(planner_pb2.PlanResponse.DESCRIPTOR),
            "PlanResponseModel (REST)": set(PlanResponseModel.model_fields),
            "PlanResult.to_dict()": set(data),
            "grpc.response_to_dict": set(round_trip(data)),
        }
    ) == []


@pytest.mark.parametrize("name", [f.name for f in planner_pb2.PlanResponse.DESCRIPTOR.fields])
def test_each_plan_response_field_crosses_the_grpc_mapping_and_the_rest_model_unchanged(name: str) -> None:
    data = full_result().to_dict()
    message = grpc_api.response_from_dict(data)
    assert name in {f.name for f, _ in message.ListFields()}, f"response_from_dict does not set {name!r}"
    assert round_trip(data)[name] == data[name], f"{name!r} changes on its way through PlanResponse"
    rest = PlanResponseModel.model_validate(data).model_dump(mode="json")
    assert rest[name] == data[name], f"{name!r} changes on its way through PlanResponseModel"


@pytest.mark.parametrize("name", [f.name for f in planner_pb2.PlanResponse.DESCRIPTOR.fields])
def test_each_plan_response_field_has_the_same_shape_in_the_proto_and_the_rest_model(name: str) -> None:
    # repeated ↔ list, map ↔ dict; a field with presence (proto3 `optional`, a message) ↔ a model field that
    # admits null. (A repeated field has no presence: REST's absent `waypoints` is the proto's empty list.)
    field = planner_pb2.PlanResponse.DESCRIPTOR.fields_by_name[name]
    assert name in PlanResponseModel.model_fields, f"{name!r} is not in PlanResponseModel"
    assert shape(field) == model_shape(PlanResponseModel, name, repeated=field.is_repeated), name


def shape(field: FieldDescriptor) -> tuple[str, bool]:
    if field.message_type is not None and field.message_type.GetOptions().map_entry:
        return "map", False
    return ("repeated" if field.is_repeated else "single"), field.has_presence


def model_shape(model: type[BaseModel], name: str, *, repeated: bool) -> tuple[str, bool]:
    annotation = model.model_fields[name].annotation
    union = typing.get_origin(annotation) in (typing.Union, types.UnionType)
    members = typing.get_args(annotation) if union else (annotation,)
    nullable = type(None) in members
    containers = {typing.get_origin(m) for m in members} & {list, dict}
    if containers == {dict}:
        return "map", False
    if containers == {list}:
        return "repeated", False if repeated else nullable  # the proto cannot say absent for a list
    return ("single" if not containers else f"mixed {sorted(c.__name__ for c in containers)}"), nullable


@pytest.mark.parametrize("result", [full_result, minimal_result, lambda: full_result(joint_trajectory(ARRAYS, JOINTS))],
                         ids=["every field", "optional fields absent", "joint_trajectory samples"])
def test_a_plan_response_dict_comes_back_from_its_message_unchanged(result: Any) -> None:
    data = result().to_dict()
    assert round_trip(data) == data
    assert PlanResponseModel.model_validate(data).model_dump(mode="json", exclude_unset=True) == data


# ---------------------------------------------------------------------------------------------- samples


def test_samples_fields_are_the_same_in_both_rest_shapes_the_planner_and_the_proto() -> None:
    trajectory = joint_trajectory(ARRAYS, JOINTS)
    assert mismatches(
        **{
            "Samples (proto)": proto_fields(planner_pb2.Samples.DESCRIPTOR),
            "SampleArrays (REST)": set(SampleArrays.model_fields),
            "core sample()": {"t", *SAMPLE_SERIES},
            "grpc.samples_to_dict": set(samples_round_trip(ARRAYS)),
        }
    ) == []
    assert mismatches(
        **{
            "JointTrajectory (proto)": proto_fields(planner_pb2.JointTrajectory.DESCRIPTOR),
            "JointTrajectory (REST)": set(JointTrajectory.model_fields),
            "core joint_trajectory()": set(trajectory),
            "grpc.samples_to_dict": set(samples_round_trip(trajectory)),
        }
    ) == []
    assert mismatches(
        **{
            "JointTrajectoryPoint (proto)": proto_fields(planner_pb2.JointTrajectoryPoint.DESCRIPTOR),
            "JointTrajectoryPoint (REST)": set(JointTrajectoryPoint.model_fields),
            "core joint_trajectory() points": set(trajectory["points"][0]),
            "grpc.samples_to_dict points": set(samples_round_trip(trajectory)["points"][0]),
        }
    ) == []


@pytest.mark.parametrize("name", sorted(proto_fields(planner_pb2.Samples.DESCRIPTOR)))
def test_each_samples_array_crosses_the_grpc_mapping_unchanged(name: str) -> None:
    assert samples_round_trip(ARRAYS)[name] == ARRAYS[name], name


def samples_round_trip(samples: dict[str, Any]) -> dict[str, Any]:
    message = planner_pb2.Samples()
    grpc_api.fill_samples(message, samples)
    return grpc_api.samples_to_dict(planner_pb2.Samples.FromString(message.SerializeToString()))


def test_joint_trajectory_samples_cross_the_grpc_mapping_unchanged() -> None:
    trajectory = joint_trajectory(ARRAYS, JOINTS)
    assert samples_round_trip(trajectory) == trajectory


# ---------------------------------------------------------------------------------------------- front response


def front_dict() -> dict[str, Any]:
    fast, smooth = full_result().to_dict(), minimal_result().to_dict()
    smooth["duration"], smooth["jerk"] = 2.5, 1.25  # slower and smoother: both on the front
    return front_response([0.25, 0.75], [fast, smooth])


def front_round_trip(data: dict[str, Any]) -> dict[str, Any]:
    message = grpc_api.front_response_from_dict(data).SerializeToString()
    return grpc_api.front_response_to_dict(planner_pb2.PlanFrontResponse.FromString(message))


def test_front_response_fields_are_the_same_in_the_core_the_rest_model_and_the_proto() -> None:
    data = front_dict()
    assert mismatches(
        **{
            "PlanFrontResponse (proto)": proto_fields(planner_pb2.PlanFrontResponse.DESCRIPTOR),
            "FrontResponseModel (REST)": set(FrontResponseModel.model_fields),
            "core front_response()": set(data),
            "grpc.front_response_to_dict": set(front_round_trip(data)),
        }
    ) == []
    assert len(data["front"]) == 2
    assert mismatches(
        **{
            "FrontPoint (proto)": proto_fields(planner_pb2.FrontPoint.DESCRIPTOR),
            "FrontPointModel (REST)": set(FrontPointModel.model_fields),
            "core front_response() points": set(data["front"][0]),
            "grpc.front_response_to_dict points": set(front_round_trip(data)["front"][0]),
        }
    ) == []
    plans = planner_pb2.PlanFrontResponse.DESCRIPTOR.fields_by_name["plans"]
    assert plans.message_type is planner_pb2.PlanResponse.DESCRIPTOR  # a front's plans are plan responses
    assert FrontResponseModel.model_fields["plans"].annotation == list[PlanResponseModel]


@pytest.mark.parametrize("name", [f.name for f in planner_pb2.FrontPoint.DESCRIPTOR.fields])
def test_each_front_point_field_crosses_the_grpc_mapping_unchanged(name: str) -> None:
    data = front_dict()
    assert [p[name] for p in front_round_trip(data)["front"]] == [p[name] for p in data["front"]], name


def test_a_front_response_dict_comes_back_from_its_message_unchanged() -> None:
    data = front_dict()
    assert front_round_trip(data) == data
    assert FrontResponseModel.model_validate(data).model_dump(mode="json", exclude_unset=True) == data
