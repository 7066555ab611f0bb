"""Planning end to end within one process: warm start → SQP refinement → feasibility guarantee → result."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajplan.core.evaluate import LIMIT_KINDS, Evaluation, evaluate, scale_factor, scaled, time_scaled
from trajplan.core.feasibility import dense_limit_ratios, sample
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import DEGREE
from trajplan.core.sqp import SolverCache
from trajplan.core.warm_start import heuristic_start
from trajplan.errors import InfeasibleProblem

# A solve whose hull exceeds a limit by at most this much is brought back inside by uniform time scaling
# (exact for velocity, acceleration and jerk); beyond it the SQP is taken as failed.
_REPAIR_TOLERANCE = 1e-3
_POSITION_TOLERANCE = 1e-9


@dataclass
class PlanResult:
    """A planned trajectory and its figures, the contract's plan response (`to_dict`).

    knots: (n + 6,) [s]; coefficients: (n, K) [rad]; waypoint_times: (I,) [s].
    """

    status: str
    knots: np.ndarray
    coefficients: np.ndarray
    waypoint_times: np.ndarray
    duration: float
    jerk: float
    objective: float
    iterations: int
    warm_start: str
    model_version: str | None
    max_limit_ratio: dict[str, float]
    timings_ms: dict[str, float]
    samples: dict[str, Any] | None = None
    solver_status: str = ""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "status": self.status,
            "degree": DEGREE,
            "knots": self.knots.tolist(),
            "coefficients": self.coefficients.tolist(),
            "waypoint_times": self.waypoint_times.tolist(),
            "duration": self.duration,
            "jerk": self.jerk,
            "objective": self.objective,
            "iterations": self.iterations,
            "warm_start": self.warm_start,
            "model_version": self.model_version,
            "max_limit_ratio": dict(self.max_limit_ratio),
            "timings_ms": dict(self.timings_ms),
            "solver_status": self.solver_status,
        }
        if self.samples is not None:
            out["samples"] = self.samples
        return out


def plan(
    problem: PlanProblem,
    cache: SolverCache,
    *,
    initial_intervals: np.ndarray | None = None,
    warm_start: str = "heuristic",
    model_version: str | None = None,
    refine: bool = True,
    sample_rate_hz: float | None = None,
    inference_ms: float = 0.0,
) -> PlanResult:
    """Plan `problem`.

    initial_intervals: (I − 1,) [s] from a learned warm start (labelled `warm_start`, e.g. "model"); None, or
    intervals that are not finite and positive, use the heuristic (and say so in the result's `warm_start`).
    With `refine` False the (time-scaled, hence feasible) start itself is returned.
    Raises InfeasibleProblem when no trajectory inside the position limits was found.
    """
    start = time.perf_counter()
    if not usable_intervals(initial_intervals, problem.n_waypoints):
        warm_start, model_version = "heuristic", None
        initial = heuristic_start(problem)
    else:
        initial = scaled(problem, np.asarray(initial_intervals, dtype=float))
        if initial.hull_ratio["position"] > 1.0 + _POSITION_TOLERANCE:
            # a learned start whose path leaves a position range: the heuristic may not
            fallback = heuristic_start(problem)
            if fallback.hull_ratio["position"] < initial.hull_ratio["position"]:
                warm_start, model_version, initial = "heuristic", None, fallback
    heuristic_ms = (time.perf_counter() - start) * 1e3

    iterations, build_ms, sqp_ms = 0, 0.0, 0.0
    status, solver_status = "feasible", "not refined"
    final = initial
    if refine:
        start_point = initial
        for attempt in range(2):
            outcome = cache.solve(problem, start_point.intervals, start_point.hull_ratio["position"] - 1.0)
            iterations += outcome.iterations
            build_ms += outcome.build_ms
            sqp_ms += outcome.solve_ms
            solver_status = outcome.return_status
            if not usable_intervals(outcome.intervals, problem.n_waypoints):
                break
            reached = evaluate(problem, outcome.intervals)
            candidate = _repaired(problem, reached)
            if candidate is not None:
                start_inside = initial.hull_ratio["position"] <= 1.0 + _POSITION_TOLERANCE
                if outcome.converged or not start_inside or candidate.objective <= initial.objective:
                    final = candidate
                    status = "optimal" if outcome.converged else "feasible"
                break
            # Still outside a position range: one restart from where the SQP stopped, if it got closer (a
            # fresh BFGS model from there often finishes what the first run could not).
            if attempt == 0 and reached.hull_ratio["position"] < start_point.hull_ratio["position"]:
                start_point = reached
                continue
            break
    if final.hull_ratio["position"] > 1.0 + _POSITION_TOLERANCE:
        raise InfeasibleProblem(
            "no trajectory through these waypoints inside the position limits was found "
            f"(best start exceeds a position limit by {100 * (final.hull_ratio['position'] - 1):.3g} % of its range)"
        )
    result_ms = time.perf_counter()
    ratios = dense_limit_ratios(problem, final.spline, final.times)
    samples = sample(final.spline, sample_rate_hz) if sample_rate_hz else None
    post_ms = (time.perf_counter() - result_ms) * 1e3
    total_ms = (time.perf_counter() - start) * 1e3 - build_ms + inference_ms
    return PlanResult(
        status=status,
        knots=np.asarray(final.spline.t, dtype=float),
        coefficients=np.asarray(final.spline.c, dtype=float),
        waypoint_times=final.times,
        duration=final.duration,
        jerk=final.jerk,
        objective=final.objective,
        iterations=iterations,
        warm_start=warm_start,
        model_version=model_version,
        max_limit_ratio=ratios,
        timings_ms={
            "inference": inference_ms,
            "warm_start": heuristic_ms,
            "sqp": sqp_ms,
            "check": post_ms,
            "total": total_ms,
            "solver_build": build_ms,
        },
        samples=samples,
        solver_status=solver_status,
    )


def usable_intervals(intervals: np.ndarray | None, n_waypoints: int) -> bool:
    """Whether `intervals` can start or end a plan: (I − 1,) finite and positive."""
    if intervals is None:
        return False
    array = np.asarray(intervals, dtype=float)
    return array.shape == (n_waypoints - 1,) and bool(np.all(np.isfinite(array)) and np.all(array > 0))


def _repaired(problem: PlanProblem, candidate: Evaluation) -> Evaluation | None:
    """Bring a solve that overshoots v/a/j by at most the repair tolerance back inside by time scaling."""
    if candidate.hull_ratio["position"] > 1.0 + _POSITION_TOLERANCE:
        return None
    worst = max(candidate.hull_ratio[k] for k in LIMIT_KINDS[1:])
    if worst <= 1.0:
        return candidate
    if worst > 1.0 + _REPAIR_TOLERANCE:
        return None
    factor = scale_factor(candidate, problem.jerk_weight, optimal=False) * (1 + 1e-12)
    return time_scaled(candidate, factor, problem.jerk_weight)
