"""An evaluator independent of the optimiser: it only reads the contract's response fields and judges them with
scipy's BSpline sampled at ≥ 1 kHz plus the knots, and Gauss–Legendre quadrature for J."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.interpolate import BSpline
from trajplan.core.robot import RobotProfile

WAYPOINT_TOL = 1e-6
LIMIT_TOL = 1e-6
END_STATE_TOL = 1e-9  # rad/s, rad/s²


def check_response(
    response: dict[str, Any],
    waypoints: np.ndarray,
    profile: RobotProfile,
    jerk_weight: float,
    limits: dict[str, list[float]] | None = None,
    start_state: dict[str, list[float]] | None = None,
    end_state: dict[str, list[float]] | None = None,
) -> dict[str, float]:
    """Assert every contract invariant of a plan response; return the measured limit ratios. start_state /
    end_state: the request's (velocity, acceleration at the first / last waypoint; None or a part left out: 0)."""
    limits = limits or {}
    knots = np.asarray(response["knots"])
    coefficients = np.asarray(response["coefficients"])
    times = np.asarray(response["waypoint_times"])
    assert response["degree"] == 5
    assert knots.shape == (coefficients.shape[0] + 6,)
    assert coefficients.shape[1] == waypoints.shape[1]
    assert times.shape == (len(waypoints),)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    duration = float(times[-1])
    assert np.isclose(response["duration"], duration, rtol=1e-12)
    spline = BSpline(knots, coefficients, 5)
    assert np.all(np.isfinite(coefficients))
    # every waypoint hit at its time; the requested state (rest unless given) at both ends
    assert np.max(np.abs(spline(times) - waypoints)) <= WAYPOINT_TOL
    for derivative, part in ((1, "velocity"), (2, "acceleration")):
        for when, state in ((0.0, start_state), (duration, end_state)):
            wanted = np.asarray((state or {}).get(part) or np.zeros(waypoints.shape[1]))
            # the derivative spline's end value is its end coefficient: no rounding amplified by 1/h² as in spline(t, 2)
            reached = spline.derivative(derivative)(when)
            assert np.max(np.abs(reached - wanted)) <= END_STATE_TOL, (part, when, reached - wanted)
    grid = np.unique(np.concatenate([np.linspace(0, duration, max(2, int(duration * 1000) + 1)), knots]))
    velocity = np.asarray(limits.get("velocity") or profile.limits.velocity)
    acceleration = np.asarray(limits.get("acceleration") or profile.limits.acceleration)
    jerk = np.asarray(limits.get("jerk") or profile.limits.jerk)
    ratios = {
        "velocity": float(np.max(np.abs(spline(grid, 1)) / velocity)),
        "acceleration": float(np.max(np.abs(spline(grid, 2)) / acceleration)),
        "jerk": float(np.max(np.abs(spline(grid, 3)) / jerk)),
    }
    position = spline(grid)
    lower, upper = profile.limits.position_lower, profile.limits.position_upper
    bounded = np.isfinite(lower)
    assert np.all(position[:, bounded] >= lower[bounded] - LIMIT_TOL)
    assert np.all(position[:, bounded] <= upper[bounded] + LIMIT_TOL)
    for kind, ratio in ratios.items():
        assert ratio <= 1 + LIMIT_TOL, f"{kind} limit exceeded: ratio {ratio}"
        assert response["max_limit_ratio"][kind] <= 1 + LIMIT_TOL
    # J by 8-point Gauss-Legendre per knot span (q''' is quadratic there, so this is exact up to rounding)
    nodes, weights = np.polynomial.legendre.leggauss(8)
    integral = np.zeros(waypoints.shape[1])
    spans = np.unique(knots)
    for t0, t1 in zip(spans[:-1], spans[1:], strict=True):
        t = (t1 - t0) / 2 * nodes + (t1 + t0) / 2
        integral += (t1 - t0) / 2 * np.sum(weights[:, None] * spline(t, 3) ** 2, axis=0)
    jerk_metric = float(np.sum(np.sqrt(integral / duration)))
    # Absolute floor: scipy's third derivative of a spline whose knots are 1 ms apart carries rounding noise of
    # order 1e-4 rad/s³ even when every control point of a joint is equal; 1e-5 of the jerk limits is far below
    # anything a trajectory cares about.
    floor = 1e-5 * float(np.sum(jerk))
    assert np.isclose(response["jerk"], jerk_metric, rtol=1e-6, atol=floor)
    objective = jerk_weight * jerk_metric + (1 - jerk_weight) * duration
    assert np.isclose(response["objective"], objective, rtol=1e-6, atol=floor)
    return ratios
