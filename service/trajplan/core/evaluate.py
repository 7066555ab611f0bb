"""Numeric evaluation of a candidate time law: the spline, its exact limit ratios and objective, time scaling."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline

from trajplan.core.feasibility import limit_ratios, position_ratios
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import (
    hull_arrays,
    interpolate,
    jerk_from_ordinates,
    spline_spans,
    times_from_intervals,
    waypoint_knots,
)
from trajplan.core.sqp import moving_ends_scaling
from trajplan.core.time_scaling import MovingEndsScaling, best_time_scale, feasible_time_scale


@dataclass(frozen=True)
class Evaluation:
    """A time law's trajectory and its figures.

    intervals: (I − 1,) [s] between waypoints; times: (I,) [s] waypoint times; knot_times: (S + 1,) [s], every
    knot of the spline; spans_per_interval: (I − 1,) its knot spans in each waypoint interval (S in all, the
    waypoints at `spline.waypoint_knots` of them);
    hull_ratio: per limit kind, the largest Bézier-hull |value| / limit over all joints
    and instants (an upper bound of the true ratio, exact at the knots; position measured from the middle of the
    range over half the range); duration T [s]; jerk J [rad/s³]; objective λ·J + (1 − λ)·T.
    """

    intervals: np.ndarray
    times: np.ndarray
    knot_times: np.ndarray
    spline: BSpline
    hull_ratio: dict[str, float]
    duration: float
    jerk: float
    objective: float
    spans_per_interval: np.ndarray

    @property
    def within_limits(self) -> bool:
        return all(r <= 1.0 + 1e-9 for r in self.hull_ratio.values())


def evaluate(problem: PlanProblem, intervals: np.ndarray) -> Evaluation:
    """Build and measure the interpolating quintic with knots at the waypoints, `intervals` (I − 1,) [s] apart."""
    times = times_from_intervals(np.asarray(intervals, dtype=float))
    return evaluate_knots(problem, times, problem.waypoints, np.ones(problem.n_waypoints - 1, dtype=np.int64))


def evaluate_knots(
    problem: PlanProblem, knot_times: np.ndarray, knot_positions: np.ndarray, spans_per_interval: np.ndarray
) -> Evaluation:
    """Build and measure the quintic through `knot_positions` (S + 1, K) [rad] at `knot_times` (S + 1,) [s], in
    the problem's end states, with `spans_per_interval` (I − 1,) spans in each waypoint interval (the waypoints
    must be the knot positions at `waypoint_knots(spans_per_interval)`)."""
    knot_times = np.asarray(knot_times, dtype=float)
    spline = interpolate(knot_times, np.asarray(knot_positions, dtype=float), problem.end_states)
    times = knot_times[waypoint_knots(spans_per_interval)]
    ordinates = spline_spans(spline, knot_times)  # once, for the hull ratios and for J
    ratio = limit_ratios(problem.limits, *hull_arrays(ordinates))
    duration = float(knot_times[-1])
    jerk = jerk_from_ordinates(np.diff(knot_times), ordinates[3], duration)
    lam = problem.jerk_weight
    objective = lam * jerk + (1 - lam) * duration
    return Evaluation(
        np.diff(times), times, knot_times, spline, ratio, duration, jerk, objective,
        np.asarray(spans_per_interval, dtype=np.int64),
    )


def refined_knots(
    evaluation: Evaluation, waypoints: np.ndarray, spans_per_interval: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same trajectory written on `spans_per_interval` (I − 1,) equal spans in each waypoint interval: knot
    times (S + 1,) [s] and the spline's positions there, the waypoints exactly (a spline through them that is
    refined from `evaluation`'s knots is the same curve)."""
    counts = np.asarray(spans_per_interval, dtype=np.int64)
    times = evaluation.times
    at_waypoint = waypoint_knots(counts)
    interval = np.repeat(np.arange(counts.size), counts)  # each new span's waypoint interval
    fraction = (np.arange(interval.size) - at_waypoint[interval]) / counts[interval]
    knot_times = np.append(times[:-1][interval] + np.diff(times)[interval] * fraction, times[-1])
    if np.all(counts == 1):
        return knot_times, np.array(waypoints, dtype=float)
    positions = evaluation.spline(knot_times)
    positions[at_waypoint] = waypoints  # exactly, not the spline's rounding of them
    return knot_times, positions


def interval_position_ratios(problem: PlanProblem, evaluation: Evaluation) -> np.ndarray:
    """(I − 1,) the largest Bézier-hull position |q − centre| / half range over the bounded joints on each
    waypoint interval's spans (0 where no joint is bounded): which intervals leave a position range."""
    if not problem.limits.bounded.any():
        return np.zeros(problem.n_waypoints - 1)
    ordinates = np.stack(spline_spans(evaluation.spline, evaluation.knot_times)[0])  # (6, S, K)
    per_span = np.max(position_ratios(problem.limits, ordinates), axis=(0, 2))
    return np.maximum.reduceat(per_span, waypoint_knots(evaluation.spans_per_interval)[:-1])


def scale_factor(evaluation: Evaluation, jerk_weight: float, optimal: bool = True) -> float:
    """Uniform time-scale factor s (all intervals × s) that makes v, a, j feasible and, if `optimal`, best.

    Scaling time by s scales velocity by 1/s, acceleration by 1/s², jerk and J by 1/s³ and T by s; the path,
    hence position, is unchanged. The objective λ·J/s³ + (1 − λ)·T·s is minimised at s = (3λJ / ((1 − λ)T))^¼.
    """
    r = evaluation.hull_ratio
    feasible = feasible_time_scale(r["velocity"], r["acceleration"], r["jerk"])
    if not optimal:
        return float(feasible)
    return float(max(feasible, best_time_scale(evaluation.jerk, evaluation.duration, jerk_weight)))


def scaled(problem: PlanProblem, intervals: np.ndarray) -> Evaluation:
    """Evaluate `intervals` (I − 1,) [s], then time-scale them to the best scale that keeps v, a and j (`rescaled`)."""
    return rescaled(problem, evaluate(problem, intervals))


def rescaled(problem: PlanProblem, evaluation: Evaluation) -> Evaluation:
    """`evaluation` scaled uniformly in time to the best scale that keeps the velocity, acceleration and jerk
    limits. At rest the scaled trajectory has the same control points on knots × s, so its figures follow in
    closed form (`scale_factor`, `time_scaled`); with moving ends the scale is searched (`time_scaling`) and the
    trajectory interpolated again on the scaled knots."""
    if problem.at_rest:
        factor = scale_factor(evaluation, problem.jerk_weight)
        return evaluation if factor == 0.0 else time_scaled(evaluation, factor, problem.jerk_weight)
    scaling, positions = _moving_ends(problem, evaluation)
    factor = scaling.best_scale()
    return evaluate_knots(problem, evaluation.knot_times * factor, positions, evaluation.spans_per_interval)


def repaired(problem: PlanProblem, evaluation: Evaluation) -> Evaluation | None:
    """`evaluation` scaled uniformly in time to the nearest scale that keeps the velocity, acceleration and jerk
    limits (for an overshoot of a fraction of a per cent); None when no scale within 1 % keeps them."""
    if problem.at_rest:
        factor = scale_factor(evaluation, problem.jerk_weight, optimal=False) * (1 + 1e-12)
        return time_scaled(evaluation, factor, problem.jerk_weight)
    scaling, positions = _moving_ends(problem, evaluation)
    nearest = scaling.nearest_feasible_scale()
    if nearest is None:
        return None
    return evaluate_knots(problem, evaluation.knot_times * nearest, positions, evaluation.spans_per_interval)


def on_sample_grid(problem: PlanProblem, evaluation: Evaluation, rate_hz: float) -> Evaluation:
    """`evaluation` scaled uniformly in time to a whole number of sample periods 1 / `rate_hz` [Hz], so that samples
    at k / rate end exactly at T: at rest stretched to the next one (≤ one period longer; that only lowers velocity,
    acceleration and jerk); with moving ends interpolated again on the scaled knots, the next whole number or the
    one below, whichever keeps every limit, else unscaled (then its last sample stays off the grid)."""
    periods = np.ceil(evaluation.duration * rate_hz - 1e-9)
    factor = float(periods / (evaluation.duration * rate_hz))
    if factor <= 1.0:
        return evaluation
    if problem.at_rest:
        return time_scaled(evaluation, factor, problem.jerk_weight)
    # Moving ends: a stretch may break a limit the optimum touches (a start acceleration held longer); the whole
    # number of periods just below is tried too.
    positions = _knot_positions(problem, evaluation)
    for count in (periods, periods - 1):
        if count < 1:
            continue
        factor = float(count / (evaluation.duration * rate_hz))
        stretched = evaluate_knots(problem, evaluation.knot_times * factor, positions, evaluation.spans_per_interval)
        if stretched.within_limits:
            return stretched
    return evaluation


def _moving_ends(problem: PlanProblem, evaluation: Evaluation) -> tuple[MovingEndsScaling, np.ndarray]:
    """The scaling search of `evaluation`'s trajectory (from the engine's kernel, `sqp.moving_ends_scaling`) and
    its knot positions (S + 1, K)."""
    positions = _knot_positions(problem, evaluation)
    return moving_ends_scaling(problem, evaluation.knot_times, positions), positions


def _knot_positions(problem: PlanProblem, evaluation: Evaluation) -> np.ndarray:
    """`evaluation`'s positions at its knots (S + 1, K) [rad], the waypoints exactly."""
    positions = evaluation.spline(evaluation.knot_times)
    positions[waypoint_knots(evaluation.spans_per_interval)] = problem.waypoints
    return positions


def time_scaled(evaluation: Evaluation, factor: float, jerk_weight: float) -> Evaluation:
    """`evaluation` of a trajectory at rest at both ends with every interval multiplied by `factor` (> 0)."""
    spline = BSpline(evaluation.spline.t * factor, evaluation.spline.c, evaluation.spline.k)
    r = evaluation.hull_ratio
    ratio = {
        "position": r["position"],
        "velocity": r["velocity"] / factor,
        "acceleration": r["acceleration"] / factor**2,
        "jerk": r["jerk"] / factor**3,
    }
    duration = evaluation.duration * factor
    jerk = evaluation.jerk / factor**3
    return Evaluation(
        intervals=evaluation.intervals * factor,
        times=evaluation.times * factor,
        knot_times=evaluation.knot_times * factor,
        spline=spline,
        hull_ratio=ratio,
        duration=duration,
        jerk=jerk,
        objective=jerk_weight * jerk + (1 - jerk_weight) * duration,
        spans_per_interval=evaluation.spans_per_interval,
    )
