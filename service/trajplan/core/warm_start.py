"""Warm starts for the SQP: the non-learned heuristic. The learned one enters through the same interface: any
source of initial intervals (I − 1,) [s] is passed to `trajplan.core.planner.plan` as `initial_intervals`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from trajplan.core.evaluate import Evaluation, best_time_scale, scaled
from trajplan.core.problem import PlanProblem
from trajplan.core.sqp import kernel_limit_figures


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
    smallest sum of the excess ratios). At rest the candidates are compared on the engine's kernel
    (`kernel_limit_figures`, the scale in closed form) and only the best is built as a spline; with moving ends
    each is evaluated and its scale searched."""
    shapes = candidate_shapes(problem)
    if not problem.at_rest:
        evaluations = [scaled(problem, shape) for shape in shapes]
        return min(evaluations, key=lambda e: (_excess(e.hull_ratio), e.objective))
    ranks = [_scaled_rank(problem.jerk_weight, *figures) for figures in kernel_limit_figures(problem, shapes)]
    return scaled(problem, shapes[min(range(len(shapes)), key=ranks.__getitem__)])


def _scaled_rank(lam: float, ratios: dict[str, float], duration: float, jerk: float) -> tuple[float, float]:
    """(excess over the limits, objective) of a shape with these figures at its best uniform time scale, at
    rest: scaling by s divides velocity by s, acceleration by s², jerk and J by s³ and multiplies T by s (no
    scale, as `evaluate.rescaled`, when the path does not move)."""
    feasible = max(ratios["velocity"], np.sqrt(ratios["acceleration"]), np.cbrt(ratios["jerk"]))
    factor = max(feasible, best_time_scale(jerk, duration, lam)) or 1.0
    scaled_ratios = {
        "position": ratios["position"], "velocity": ratios["velocity"] / factor,
        "acceleration": ratios["acceleration"] / factor**2, "jerk": ratios["jerk"] / factor**3,
    }
    return _excess(scaled_ratios), lam * jerk / factor**3 + (1 - lam) * duration * factor


def _excess(ratios: dict[str, float]) -> float:
    """The sum of the ratios' excess over 1 beyond `Evaluation.within_limits`' tolerance: a limit met to the last
    bit (a ratio of 1 + 2e-16 after scaling) ranks as met, so rounding does not pick the worse shape."""
    return sum(max(r - 1.0 - 1e-9, 0.0) for r in ratios.values())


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
