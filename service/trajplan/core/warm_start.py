"""Warm starts for the SQP: the non-learned heuristic. The learned one enters through the same interface: any
source of initial intervals (I − 1,) [s] is passed to `trajplan.core.planner.plan` as `initial_intervals`."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from trajplan.core.evaluate import Evaluation, evaluate
from trajplan.core.problem import PlanProblem
from trajplan.core.sqp import kernel_limit_figures, moving_ends_figures
from trajplan.core.time_scaling import best_time_scale, feasible_time_scale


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


class TimeScaledStart:
    """A start at its best uniform time scale (the one that keeps the velocity, acceleration and jerk limits and
    minimises the objective): intervals (I − 1,) [s], the hull's limit ratios per kind and the objective; its
    trajectory (`evaluation`) is built on first use. At rest the scale and figures come from the engine's kernel
    in closed form (`kernel_limit_figures`), so a plan whose SQP converges never builds the start's spline (a
    12-waypoint plan's warm start 0.71 → 0.28 ms, measured in session 9); with moving ends the scale is searched
    on the kernel's knot states of the trajectory's three parts (`moving_ends_figures`), no spline built either."""

    def __init__(
        self, problem: PlanProblem, intervals: np.ndarray, ratios: dict[str, float], objective: float,
        evaluation: Evaluation | None = None,
    ) -> None:
        self.problem = problem
        self.intervals = intervals
        self.ratios = ratios
        self.objective = objective
        if evaluation is not None:
            self.__dict__["evaluation"] = evaluation

    @functools.cached_property
    def evaluation(self) -> Evaluation:
        return evaluate(self.problem, self.intervals)

    @property
    def within_limits(self) -> bool:
        return _excess(self.ratios) == 0.0

    @property
    def rank(self) -> tuple[float, float]:
        """(excess over the limits, objective): the lower, the better start."""
        return _excess(self.ratios), self.objective


def time_scaled_starts(problem: PlanProblem, shapes: Sequence[np.ndarray]) -> list[TimeScaledStart]:
    """Each interval shape (I − 1,) (any positive multiple of a time law) at its best uniform time scale."""
    if not problem.at_rest:
        figures = moving_ends_figures(problem, list(shapes))
        return [
            TimeScaledStart(problem, np.asarray(shape, dtype=float) * factor, ratios, objective)
            for shape, (factor, ratios, objective) in zip(shapes, figures, strict=True)
        ]
    lam = problem.jerk_weight
    starts = []
    for shape, (ratios, duration, jerk) in zip(shapes, kernel_limit_figures(problem, list(shapes)), strict=True):
        feasible = feasible_time_scale(ratios["velocity"], ratios["acceleration"], ratios["jerk"])
        factor = max(feasible, best_time_scale(jerk, duration, lam)) or 1.0
        scaled_ratios = {
            "position": ratios["position"], "velocity": ratios["velocity"] / factor,
            "acceleration": ratios["acceleration"] / factor**2, "jerk": ratios["jerk"] / factor**3,
        }
        objective = lam * jerk / factor**3 + (1 - lam) * duration * factor
        starts.append(TimeScaledStart(problem, np.asarray(shape, dtype=float) * factor, scaled_ratios, objective))
    return starts


def heuristic_time_law(problem: PlanProblem) -> TimeScaledStart:
    """The best of the candidate shapes (`candidate_shapes`), each at its best time scale: the lowest objective
    among those inside every limit (or the least violating: the smallest sum of the excess ratios)."""
    return min(time_scaled_starts(problem, candidate_shapes(problem)), key=lambda start: start.rank)


def heuristic_start(problem: PlanProblem) -> Evaluation:
    """The heuristic start's trajectory (`heuristic_time_law`): at rest feasible in velocity, acceleration and
    jerk by construction."""
    return heuristic_time_law(problem).evaluation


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

    def untrained_motion(self, problem: PlanProblem) -> str | None:
        """Why `problem`'s path lies outside what the predictor was trained on (it then predicts None for it),
        None where it does not."""
        ...
