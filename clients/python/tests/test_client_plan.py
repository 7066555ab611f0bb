"""Every client (REST and gRPC, blocking and asyncio) plans against a real `trajplan serve`: the spline of
`to_bspline()` passes the waypoints, the samples lie on it, and the contract's errors arrive as the typed
exceptions, naming the field."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.interpolate import BSpline
from trajplan_client import (
    DeadlineExceeded,
    GrpcClient,
    InvalidArgument,
    PlanRequest,
    RestClient,
    RetryPolicy,
    Samples,
    TrajplanClientError,
    Unavailable,
)

WAYPOINTS = np.array([[0, 0, 0, 0, 0, 0], [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]])
REQUEST = PlanRequest(waypoints=WAYPOINTS, jerk_weight=0.5)
# A 60-waypoint plan: a client descheduled on a busy machine for as long as a 3-waypoint plan takes (a few ms) found
# that answer already there, inside its own 0.1 ms timeout (seen once, the tests beside a dataset generator)
SLOW_REQUEST = PlanRequest(
    waypoints=np.column_stack([0.8 * np.sin(np.linspace(0.0, 6.0, 60) + joint) for joint in range(6)]),
    jerk_weight=0.5,
)


def test_plan_round_trip_passes_the_waypoints_and_rests_at_both_ends(client) -> None:
    plan = client("plan", PlanRequest(waypoints=WAYPOINTS, jerk_weight=0.5, sample_rate_hz=200))
    assert plan.status in ("optimal", "feasible") and plan.degree == 5
    spline = plan.to_bspline()
    assert isinstance(spline, BSpline)
    assert plan.waypoint_times[0] == 0 and plan.waypoint_times[-1] == pytest.approx(plan.duration)
    np.testing.assert_allclose(spline(plan.waypoint_times), WAYPOINTS, atol=1e-6)
    velocity = spline.derivative()
    np.testing.assert_allclose(velocity([0.0, plan.duration]), np.zeros((2, 6)), atol=1e-6)
    assert max(plan.max_limit_ratio.values()) <= 1 + 1e-9
    assert plan.objective == pytest.approx(0.5 * plan.jerk + 0.5 * plan.duration)
    assert {"inference", "sqp", "total"} <= set(plan.timings_ms)
    assert plan.warm_start == "heuristic" and plan.waypoints is None


def test_samples_lie_on_the_spline(client) -> None:
    plan = client("plan", PlanRequest(waypoints=WAYPOINTS, jerk_weight=0.5, sample_rate_hz=100))
    samples = plan.samples
    assert isinstance(samples, Samples)
    assert samples.t[0] == 0 and samples.t.ndim == 1 and samples.position.shape == (len(samples.t), 6)
    spline = plan.to_bspline()
    np.testing.assert_allclose(samples.position, spline(samples.t), atol=1e-6)
    np.testing.assert_allclose(samples.velocity, spline.derivative(1)(samples.t), atol=1e-6)
    np.testing.assert_allclose(samples.jerk, spline.derivative(3)(samples.t), atol=1e-5)


def test_rest_and_grpc_return_the_same_plan(server) -> None:
    with RestClient(server.rest_url) as rest, GrpcClient(server.grpc_target) as grpc_client:
        by_rest, by_grpc = rest.plan(REQUEST), grpc_client.plan(REQUEST)
    np.testing.assert_allclose(by_grpc.knots, by_rest.knots, rtol=1e-12)
    np.testing.assert_allclose(by_grpc.coefficients, by_rest.coefficients, rtol=1e-12, atol=1e-15)
    assert by_grpc.status == by_rest.status and by_grpc.model_version is by_rest.model_version is None


@pytest.mark.parametrize(
    ("request_", "field", "says"),
    [
        (PlanRequest(waypoints=[[0] * 6, [0] * 5]), "waypoints[1]", "6 joints"),
        (PlanRequest(waypoints=[[0] * 6, [0, 9, 0, 0, 0, 0]]), "waypoints[1][1]", "position limits"),
        (PlanRequest(waypoints=WAYPOINTS, robot="no_such_robot"), "robot", "unknown robot"),
        (PlanRequest(waypoints=WAYPOINTS, jerk_weight=1.0), "jerk_weight", "[0, 1)"),
    ],
)
def test_bad_input_raises_invalid_argument_naming_the_field(client, request_, field, says) -> None:
    with pytest.raises(InvalidArgument) as raised:
        client("plan", request_)
    assert raised.value.field == field
    assert says in raised.value.message and str(raised.value).startswith(f"{field}: ")
    assert raised.value.status in (422, "INVALID_ARGUMENT")


def test_the_servers_deadline_raises_deadline_exceeded(client) -> None:
    with pytest.raises(DeadlineExceeded, match="timeout_ms"):
        client("plan", PlanRequest(waypoints=WAYPOINTS, timeout_ms=0.01))


def test_the_clients_own_timeout_raises_deadline_exceeded(client) -> None:
    with pytest.raises(DeadlineExceeded):
        client("plan", SLOW_REQUEST, timeout_s=1e-4)


def test_no_server_is_unavailable_after_the_bounded_retries(client, closed_port) -> None:
    start = time.monotonic()
    with pytest.raises(Unavailable) as raised:
        client("plan", REQUEST, port=closed_port, retry=RetryPolicy(max_attempts=3, default_delay_s=0.2))
    assert time.monotonic() - start >= 2 * 0.2  # two waits of the default delay: no server gave a Retry-After
    assert raised.value.retry_after_s is None and isinstance(raised.value, TrajplanClientError)
