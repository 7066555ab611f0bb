"""The committed gRPC stubs are exactly what protoc generates from proto/trajplan/v1/planner.proto, and the
messages mirror the REST request and response fields."""

from __future__ import annotations

import grpc_tools  # noqa: F401 - installed wherever the tests run (proto_gen runs its protoc): fail, not skip
from trajplan.api import proto_gen
from trajplan.api.proto import planner_pb2
from trajplan.api.schemas import (
    PlanRequestModel,
    PlanResponseModel,
    RobotInfoModel,
    RobotLimitsModel,
    RobotListModel,
)


def test_committed_stubs_match_a_fresh_generation() -> None:
    fresh = proto_gen.generate()
    assert set(fresh) == set(proto_gen.STUB_NAMES)
    for name, text in fresh.items():
        committed = (proto_gen.STUB_DIR / name).read_text()
        assert committed == text, f"{name} is stale: run python -m trajplan.api.proto_gen"
    assert proto_gen.differences() == []


def test_messages_mirror_the_rest_fields() -> None:
    request_fields = set(planner_pb2.PlanRequest.DESCRIPTOR.fields_by_name)
    assert request_fields == set(PlanRequestModel.model_fields)
    response_fields = set(planner_pb2.PlanResponse.DESCRIPTOR.fields_by_name)
    assert response_fields == set(PlanResponseModel.model_fields)
    assert planner_pb2.DESCRIPTOR.package == "trajplan.v1"
    assert list(planner_pb2.Waypoint.DESCRIPTOR.fields_by_name) == ["positions"]
    assert list(planner_pb2.ControlPoint.DESCRIPTOR.fields_by_name) == ["values"]


def test_robot_messages_mirror_the_rest_listing() -> None:
    assert set(planner_pb2.ListRobotsResponse.DESCRIPTOR.fields_by_name) == set(RobotListModel.model_fields)
    assert set(planner_pb2.RobotInfo.DESCRIPTOR.fields_by_name) == set(RobotInfoModel.model_fields)
    assert set(planner_pb2.RobotLimits.DESCRIPTOR.fields_by_name) == set(RobotLimitsModel.model_fields)
    methods = planner_pb2.DESCRIPTOR.services_by_name["Planner"].methods_by_name
    assert methods["ListRobots"].input_type.name == "ListRobotsRequest"
    assert methods["ListRobots"].output_type.name == "ListRobotsResponse"
