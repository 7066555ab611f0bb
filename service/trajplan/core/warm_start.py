"""Warm starts for the SQP: the non-learned heuristic. The learned one enters through the same interface: any
source of initial intervals (I − 1,) [s] is passed to `trajplan.core.planner.plan` as `initial_intervals`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from trajplan.core.evaluate import Evaluation, scaled
from trajplan.core.problem import PlanProblem


def minimum_time_shape(
    waypoints: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, jerk: np.ndarray
) -> np.ndarray:
    """Per-segment minimum time (I − 1,), up to a common factor: the slowest joint's max(Δ/v, sqrt(Δ/a),
    cbrt(Δ/j)) (each term is the time one limit alone needs for a step Δ, up to a constant). waypoints (I, K)
    [rad]; limits (K,). Floored at 5 % of the longest, so a repeated waypoint still gets a positive share."""
    step = np.abs(np.diff(np.asarray(waypoints, dtype=float), axis=0))
    per_limit = np.maximum.reduce([step / velocity, np.sqrt(step / acceleration), np.cbrt(step / jerk)])
    return _floored(per_limit.max(axis=1))


def _floored(shape: np.ndarray) -> np.ndarray:
    top = float(shape.max())
    return np.maximum(shape, 0.05 * top) if top > 0 else np.ones_like(shape)


def candidate_shapes(problem: PlanProblem) -> list[np.ndarray]:
    """Relative interval shapes (I − 1,) from the waypoint steps, before time scaling: the per-segment minimum
    time (`minimum_time_shape`), the limit-normalised chord length and its square root (centripetal), uniform.
    Zero-length steps (a repeated waypoint) get a small positive share."""
    limits = problem.limits
    step = np.abs(np.diff(problem.waypoints, axis=0))
    chord = np.linalg.norm(step / limits.velocity, axis=1)
    minimum = minimum_time_shape(problem.waypoints, limits.velocity, limits.acceleration, limits.jerk)
    return [minimum] + [_floored(shape) for shape in (chord, np.sqrt(chord), np.ones(len(step)))]


def heuristic_start(problem: PlanProblem) -> Evaluation:
    """The best of the candidate shapes, each optimally time-scaled: at rest feasible in velocity, acceleration
    and jerk by construction; the lowest objective among those inside every limit (or the least violating: the
    smallest sum of the excess ratios)."""
    evaluations = [scaled(problem, shape) for shape in candidate_shapes(problem)]
    return min(evaluations, key=lambda e: (sum(max(r - 1.0, 0.0) for r in e.hull_ratio.values()), e.objective))


class IntervalPredictor(Protocol):
    """A learned warm start: predicts the waypoint intervals of many problems in one forward pass.

    `predict` returns, per problem, intervals (I − 1,) [s] or None where the prediction is unusable (another
    robot than `robot`, too many waypoints for the model, non-finite or non-positive output); callers then fall
    back to the heuristic.
    """

    version: str
    robot: str  # the robot profile the model was trained for
    max_waypoints: int

    def predict(self, problems: Sequence[PlanProblem]) -> list[np.ndarray | None]: ...
