"""Without a server: requests become the contract's JSON and gRPC messages (and back), responses read into typed
objects whose `to_bspline()` is scipy's spline, and error bodies map to the contract's exceptions."""

from __future__ import annotations

import numpy as np
import pytest
from google.protobuf import json_format
from scipy.interpolate import BSpline
from trajplan_client import (
    BodyTooLarge,
    Infeasible,
    InvalidArgument,
    JointTrajectory,
    LimitOverrides,
    Overloaded,
    PlanRequest,
    PlanResponse,
    Pose,
    Samples,
    TrajplanClientError,
    Unavailable,
    wire,
)
from trajplan_client.errors import error_from_http
from trajplan_client.proto import planner_pb2

SERIES = ("position", "velocity", "acceleration", "jerk")
REQUEST = PlanRequest(
    waypoints=np.array([[0.0] * 6, [0.5] * 6, [1.0, 0.2, 0.3, 0.4, 0.5, 0.6]]), jerk_weight=0.25,
    limits=LimitOverrides(velocity=[1.0] * 6), sample_rate_hz=100.0, knots_per_interval=2, refine=False,
)


def test_request_json_leaves_absent_fields_out() -> None:
    data = REQUEST.to_json()
    assert data == {
        "waypoints": [[0.0] * 6, [0.5] * 6, [1.0, 0.2, 0.3, 0.4, 0.5, 0.6]], "jerk_weight": 0.25,
        "limits": {"velocity": [1.0] * 6}, "sample_rate_hz": 100.0, "knots_per_interval": 2, "refine": False,
    }


def test_request_json_round_trips_through_the_grpc_message() -> None:
    data = REQUEST.to_json()
    message = wire.to_message(data, planner_pb2.PlanRequest)
    assert isinstance(message, planner_pb2.PlanRequest)
    assert list(message.waypoints[2].positions) == [1.0, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert list(message.limits.velocity.values) == [1.0] * 6 and not message.limits.HasField("jerk")
    assert message.knots_per_interval == 2 and not message.HasField("timeout_ms")
    assert wire.to_json(message) == data


def test_a_poses_request_round_trips_without_waypoints() -> None:
    data = PlanRequest(poses=[Pose(position=[0.3, 0.0, 0.5], orientation=[0.0, 0.0, 0.0, 1.0])] * 2,
                       seed=[0.0] * 6).to_json()
    message = wire.to_message(data, planner_pb2.PlanRequest)
    assert len(message.poses) == 2 and not message.waypoints
    assert wire.to_json(message) == data


def test_a_field_the_stubs_lack_is_named() -> None:
    with pytest.raises(json_format.ParseError, match="no_such_field"):
        wire.to_message({"waypoints": [[0.0] * 6], "no_such_field": 1}, planner_pb2.PlanRequest)


def _response(**fields: object) -> planner_pb2.PlanResponse:
    return planner_pb2.PlanResponse(
        status="optimal", degree=5, knots=[0] * 6 + [2.0] * 6, duration=2.0, jerk=1.5, objective=1.75,
        iterations=3, warm_start="heuristic", waypoint_times=[0.0, 2.0], max_limit_ratio={"jerk": 0.5},
        timings_ms={"total": 1.0}, coefficients=[planner_pb2.ControlPoint(values=[float(j), -j]) for j in range(6)],
        **fields,
    )


def test_a_grpc_response_reads_like_the_rest_json() -> None:
    plan = PlanResponse.from_json(wire.to_json(_response()))
    assert plan.coefficients.shape == (6, 2) and plan.knots.shape == (12,)
    assert plan.warm_start_note is None and plan.model_version is None and plan.samples is None
    assert plan.waypoints is None and plan.max_limit_ratio == {"jerk": 0.5}
    spline = plan.to_bspline()  # one Bézier piece: it starts at the first control point and ends at the last
    assert isinstance(spline, BSpline) and spline.k == 5
    np.testing.assert_allclose(spline([0.0, 2.0]), [[0.0, 0.0], [5.0, -5.0]], atol=1e-12)


def test_grpc_joint_trajectory_samples_read_as_the_rest_object() -> None:
    """Samples.joint_trajectory (field 6) is REST's whole `samples` object; the empty arrays fields are absent."""
    message = planner_pb2.Samples()
    message.joint_trajectory.joint_names.extend(["a", "b"])
    message.joint_trajectory.points.add(time_from_start=0.5, positions=[1.0, 2.0], velocities=[0.0, 0.1],
                                        accelerations=[0.2, 0.3])
    data = wire.to_json(message)
    assert data == {"joint_names": ["a", "b"], "points": [
        {"time_from_start": 0.5, "positions": [1.0, 2.0], "velocities": [0.0, 0.1], "accelerations": [0.2, 0.3]}]}
    trajectory = PlanResponse.from_json(wire.to_json(_response(samples=message))).samples
    assert isinstance(trajectory, JointTrajectory) and trajectory.joint_names == ["a", "b"]
    assert trajectory.points[0].time_from_start == 0.5 and list(trajectory.points[0].accelerations) == [0.2, 0.3]
    arrays = planner_pb2.Samples(t=[0.0], **{name: [planner_pb2.JointValues(values=[1.0])] for name in SERIES})
    assert isinstance(PlanResponse.from_json(wire.to_json(_response(samples=arrays))).samples, Samples)


@pytest.mark.parametrize(
    ("status", "body", "retry_after", "expected"),
    [
        (422, {"error": {"type": "infeasible", "message": "overshoots"}}, None, Infeasible),
        (422, {"error": {"type": "invalid_argument", "field": "limits.jerk", "message": "must be positive"}},
         None, InvalidArgument),
        (413, {"error": {"type": "body_too_large", "field": "body", "message": "request body over 1024 bytes"}},
         None, BodyTooLarge),
        (413, None, None, BodyTooLarge),  # a proxy's 413 without the contract's body
        (503, {"error": {"type": "overloaded", "message": "queue full"}}, "2", Overloaded),
        (503, None, "3", Unavailable),  # a proxy's 503 without the contract's body
        (418, "teapot", None, TrajplanClientError),
    ],
)
def test_http_errors_map_to_the_contracts_exceptions(status, body, retry_after, expected) -> None:
    error = error_from_http(status, body, retry_after)
    assert type(error) is expected and error.status == status
    if isinstance(error, InvalidArgument):
        field = body["error"]["field"] if body else "body"
        message = body["error"]["message"] if body else f"HTTP {status}"
        assert error.field == field and str(error) == f"{field}: {message}"
    if expected in (Overloaded, Unavailable):
        assert error.retry_after_s == float(retry_after)
