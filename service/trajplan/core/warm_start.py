"""Warm starts for the SQP: the non-learned heuristic. The learned one enters through the same interface: any
source of initial intervals (I − 1,) [s] is passed to `refine`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from trajplan.core.evaluate import Evaluation, scaled
from trajplan.core.problem import PlanProblem


def candidate_shapes(problem: PlanProblem) -> list[np.ndarray]:
    """Relative interval shapes (I − 1,) from the waypoint steps, before time scaling.

    - per-segment minimum time: the slowest joint's max(Δ/v, sqrt(Δ/a), cbrt(Δ/j)) (each term is the time one
      limit alone needs for a step Δ, up to a constant);
    - limit-normalised chord length and its square root (centripetal); uniform.
    Zero-length steps (a repeated waypoint) get a small positive share.
    """
    limits = problem.limits
    step = np.abs(np.diff(problem.waypoints, axis=0))
    per_limit = np.maximum.reduce(
        [step / limits.velocity, np.sqrt(step / limits.acceleration), np.cbrt(step / limits.jerk)]
    )
    chord = np.linalg.norm(step / limits.velocity, axis=1)
    shapes = [per_limit.max(axis=1), chord, np.sqrt(chord), np.ones(len(step))]
    floored = []
    for shape in shapes:
        top = float(shape.max())
        floored.append(np.maximum(shape, 0.05 * top) if top > 0 else np.ones_like(shape))
    return floored


def heuristic_start(problem: PlanProblem) -> Evaluation:
    """The best of the candidate shapes, each optimally time-scaled: feasible in velocity, acceleration and jerk
    by construction; the lowest objective among those inside the position limits (or the least violating)."""
    evaluations = [scaled(problem, shape) for shape in candidate_shapes(problem)]
    return min(evaluations, key=lambda e: (max(e.hull_ratio["position"] - 1.0, 0.0), e.objective))


class IntervalPredictor(Protocol):
    """A learned warm start: predicts the waypoint intervals of many problems in one forward pass.

    `predict` returns, per problem, intervals (I − 1,) [s] or None where the prediction is unusable (too many
    waypoints for the model, non-finite or non-positive output); callers then fall back to the heuristic.
    """

    version: str
    max_waypoints: int

    def predict(self, problems: Sequence[PlanProblem]) -> list[np.ndarray | None]: ...
