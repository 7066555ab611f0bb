"""Planning end to end within one process: warm start → SQP refinement → feasibility guarantee → result."""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from scipy.interpolate import BSpline

from trajplan.core.evaluate import (
    Evaluation,
    evaluate_knots,
    interval_position_ratios,
    on_sample_grid,
    refined_knots,
    repaired,
    rescaled,
)
from trajplan.core.feasibility import LIMIT_KINDS, limit_ratios, position_ratios, sample, sampled_limit_ratios
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import DEGREE, hull_arrays, spline_spans, times_from_intervals, waypoint_knots
from trajplan.core.sqp import SolverSettings, SolverStatus, SqpSolver, levelled_intervals
from trajplan.core.warm_start import TimeScaledStart, candidate_shapes, heuristic_time_law, time_scaled_starts
from trajplan.errors import DeadlineExceeded, InfeasibleProblem, InvalidRequest, TrajplanError

# A solve whose hull exceeds a limit by at most this much is brought back inside by uniform time scaling
# (exact for velocity, acceleration and jerk); beyond it the SQP is taken as failed.
_REPAIR_TOLERANCE = 1e-3
_POSITION_TOLERANCE = 1e-9


class PlanStatus(StrEnum):
    """The response's `status`: the trajectory keeps every limit in both; `OPTIMAL` when the SQP converged."""

    OPTIMAL = "optimal"
    FEASIBLE = "feasible"  # limits hold, optimality not proven (stopped early, or refine false)


WarmStartLabel = Literal["model", "heuristic"]


@dataclass
class PlanResult:
    """A planned trajectory and its figures, the contract's plan response (`to_dict`). Picklable: it is what a
    worker process returns. The runtime completes `warm_start_note`, `waypoints` (with poses) and `samples`.

    knots: (n + 6,) [s]; coefficients: (n, K) [rad]; waypoint_times: (I,) [s]; waypoints: (I, K) [rad].
    """

    status: PlanStatus
    knots: np.ndarray
    coefficients: np.ndarray
    waypoint_times: np.ndarray
    duration: float
    jerk: float
    objective: float
    iterations: int
    warm_start: WarmStartLabel
    model_version: str | None
    max_limit_ratio: dict[str, float]
    timings_ms: dict[str, float]
    samples: dict[str, Any] | None = None
    solver_status: SolverStatus = SolverStatus.NOT_REFINED
    warm_start_note: str | None = None
    waypoints: np.ndarray | None = None  # only when inverse kinematics found them (a request with poses)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "status": self.status.value,
            "degree": DEGREE,
            "knots": self.knots.tolist(),
            "coefficients": self.coefficients.tolist(),
            "waypoint_times": self.waypoint_times.tolist(),
            "duration": self.duration,
            "jerk": self.jerk,
            "objective": self.objective,
            "iterations": self.iterations,
            "warm_start": self.warm_start,
            "warm_start_note": self.warm_start_note,
            "model_version": self.model_version,
            "max_limit_ratio": dict(self.max_limit_ratio),
            "timings_ms": dict(self.timings_ms),
            "solver_status": self.solver_status.value,
        }
        if self.waypoints is not None:
            out["waypoints"] = self.waypoints.tolist()
        if self.samples is not None:
            out["samples"] = self.samples
        return out


@dataclass(frozen=True)
class PlanOptions:
    """How to plan a problem: `plan`'s keyword arguments as one picklable value, as the runtime sends them to a
    worker process (`plan(problem, solver, **options.keywords())`)."""

    initial_intervals: np.ndarray | None = None
    warm_start: WarmStartLabel = "heuristic"
    model_version: str | None = None
    refine: bool = True
    sample_rate_hz: float | None = None
    include_samples: bool = True
    inference_ms: float = 0.0
    knots_per_interval: int | None = None
    deadline: float | None = None

    def keywords(self) -> dict[str, Any]:
        return {field.name: getattr(self, field.name) for field in fields(self)}


DEFAULT_KNOTS_PER_INTERVAL = 1
# Omitted, knots_per_interval is 1 (the fastest), then 2 in the intervals where one knot per interval left a
# position range (and their neighbours), then 2 everywhere (measured: tool paths whose spline must stop near a
# limit between waypoints; `_next_spans_per_interval`).
AUTO_KNOTS_PER_INTERVAL = (DEFAULT_KNOTS_PER_INTERVAL, 2)
MAX_KNOTS_PER_INTERVAL = 16
MAX_SPANS = 8000  # knots_per_interval × (I − 1): bounds one plan's time and memory
WAYPOINT_TOLERANCE_RAD = 1e-6
END_STATE_TOLERANCE = 1e-9


def plan(
    problem: PlanProblem,
    solver: SqpSolver,
    *,
    initial_intervals: np.ndarray | None = None,
    warm_start: WarmStartLabel = "heuristic",
    model_version: str | None = None,
    refine: bool = True,
    sample_rate_hz: float | None = None,
    include_samples: bool = True,
    inference_ms: float = 0.0,
    knots_per_interval: int | None = None,
    deadline: float | None = None,
    split_pressed: bool = True,
) -> PlanResult:
    """Plan `problem`.

    initial_intervals: (I − 1,) [s] from a learned warm start (labelled `warm_start`, e.g. "model"); None, or
    intervals that are not finite and positive, use the heuristic (and say so in the result's `warm_start`), as
    does a start from which the SQP found no trajectory inside the limits (planned again from the heuristic).
    With `refine` False the (time-scaled, hence feasible) start itself is returned, levelled (`_levelled`), on more
    knots where its curve leaves a position range (`_unrefined`). knots_per_interval: spans of
    the spline per waypoint interval (1 to MAX_KNOTS_PER_INTERVAL); None chooses: DEFAULT_KNOTS_PER_INTERVAL,
    then AUTO_KNOTS_PER_INTERVAL's 2 where that cannot keep the position limits (first in the intervals that left
    a range, `_next_spans_per_interval`), and with `split_pressed` once more on 2 spans where the one-span plan
    presses a position range and the estimate says splitting pays (`_pressed_spans_per_interval`; False: the
    one-span plan is the answer, as the dataset's ground truth, whose labels are one-span interval shapes, needs).
    deadline: time.monotonic() [s] after
    which the SQP stops and its best feasible iterate is returned. sample_rate_hz: the rate [Hz] the trajectory
    will be sampled at: its duration is scaled to a whole number of sample periods (`on_sample_grid`: at rest
    the next one; with moving ends the next or the one below, or none when both would break a limit), so that
    the samples k / rate end at T; `include_samples` returns them too.
    Raises InfeasibleProblem when no trajectory inside the position limits was found, TrajplanError when a
    trajectory fails the final check (never returned).
    """
    start = time.perf_counter()
    for count in [knots_per_interval] if knots_per_interval is not None else AUTO_KNOTS_PER_INTERVAL:
        _check_knots(problem, count)
    warm_start, model_version, initial = _start(problem, initial_intervals, warm_start, model_version, not refine)
    heuristic_ms = (time.perf_counter() - start) * 1e3
    if refine:
        try:
            refined = _refine(problem, solver, initial, knots_per_interval, deadline, split_pressed)
        except InfeasibleProblem:
            if warm_start == "heuristic":
                raise
            # the SQP found no trajectory inside the limits from the given start: from the heuristic's it may
            warm_start, model_version, initial = "heuristic", None, heuristic_time_law(problem)
            refined = _refine(problem, solver, initial, knots_per_interval, deadline, split_pressed)
    else:
        try:
            refined = _unrefined(problem, initial.evaluation, knots_per_interval)
        except InfeasibleProblem:
            if warm_start == "heuristic":
                raise
            # both starts left a range and the given one's split did not come back inside: the heuristic's may
            warm_start, model_version = "heuristic", None
            initial = _levelled(problem, heuristic_time_law(problem))
            refined = _unrefined(problem, initial.evaluation, knots_per_interval)
    checked = time.perf_counter()
    final = on_sample_grid(problem, refined.best, sample_rate_hz) if sample_rate_hz else refined.best
    ratios = final_check(problem, final)
    samples = sample(final.spline, sample_rate_hz) if sample_rate_hz and include_samples else None
    timings_ms = {"inference": inference_ms, "warm_start": heuristic_ms, "sqp": refined.sqp_ms,
                  "check": (time.perf_counter() - checked) * 1e3}
    timings_ms["total"] = (time.perf_counter() - start) * 1e3 + inference_ms
    return PlanResult(
        status=refined.status,
        knots=np.asarray(final.spline.t, dtype=float),
        coefficients=np.asarray(final.spline.c, dtype=float),
        waypoint_times=final.times,
        duration=final.duration,
        jerk=final.jerk,
        objective=final.objective,
        iterations=refined.iterations,
        warm_start=warm_start,
        model_version=model_version,
        max_limit_ratio=ratios,
        timings_ms=timings_ms,
        samples=samples,
        solver_status=refined.solver_status,
    )


@dataclass(frozen=True)
class _Refinement:
    """What the SQP attempts of one plan reached: the best trajectory inside every limit, its status, the last
    attempt's stopping reason, and the iterations and solve time [ms] of all attempts together."""

    best: Evaluation
    status: PlanStatus
    solver_status: SolverStatus
    iterations: int
    sqp_ms: float


def _refine(
    problem: PlanProblem, solver: SqpSolver, start: TimeScaledStart, knots_per_interval: int | None,
    deadline: float | None, split_pressed: bool,
) -> _Refinement:
    """The SQP from `start` with `knots_per_interval` spans in every interval; None: with one, then, until a
    trajectory keeps every limit, with the spans `_next_spans_per_interval` adds (a retry starts with its inner
    knots pulled inside the position ranges); once one keeps them, with `split_pressed`, once more from it with the
    spans `_pressed_spans_per_interval` adds where it presses a position range. On splines of at least
    `alternate_from` spans, the knots between waypoints are refined by alternation (as QP variables, their
    positions would take the sparse QP), but for the pressed retry's. A solve replaces the best when it
    converged, is no worse, or the best breaks a limit (the start's trajectory is built only for that comparison);
    the pressed retry's only when it is lower.
    Raises DeadlineExceeded (the deadline stopped it first) or InfeasibleProblem when none keeps the limits."""
    iterations, sqp_ms = 0, 0.0
    status, solver_status = PlanStatus.FEASIBLE, SolverStatus.NOT_REFINED
    best: Evaluation | None = None  # None: the start
    counts: np.ndarray | None = np.full(problem.n_waypoints - 1, knots_per_interval or DEFAULT_KNOTS_PER_INTERVAL)
    pressed = False
    while counts is not None:
        alternate = False
        if np.all(counts == 1):
            knot_times, positions = times_from_intervals(start.intervals), np.array(problem.waypoints, dtype=float)
        elif pressed:  # the plan inside every limit, written on more knots: the SQP can only improve it
            assert best is not None
            knot_times, positions = refined_knots(best, problem.waypoints, counts)
        else:
            knot_times, positions = refined_knots(start.evaluation, problem.waypoints, counts)
            positions = _inside_ranges(problem, positions, counts)
            alternate = 0 < solver.settings.alternate_from <= counts.sum()
        last = knots_per_interval is not None or _split_everywhere(counts)
        outcome = solver.solve(
            problem, np.diff(knot_times), positions, counts, deadline, alternate=alternate, bring_back=last
        )
        iterations, sqp_ms = iterations + outcome.iterations, sqp_ms + outcome.solve_ms
        reached = evaluate_knots(problem, times_from_intervals(outcome.spans), outcome.knot_positions, counts)
        candidate = _repaired(problem, reached)
        if pressed:  # from a plan inside every limit: kept only where it is lower (a deadline may stop it at once)
            accepted = (
                candidate is not None and best is not None and candidate.within_limits
                and candidate.objective < best.objective * (1 - _PRESSED_LOWER)
            )
        else:
            accepted = candidate is not None and (outcome.converged or _no_worse(candidate, best or start.evaluation))
        if accepted or not pressed:  # a pressed retry that did not improve leaves the plan and its status as they were
            solver_status = outcome.return_status
        if accepted:
            best = candidate
            status = PlanStatus.OPTIMAL if outcome.converged else PlanStatus.FEASIBLE
        best = best or start.evaluation
        if knots_per_interval is not None or pressed:
            break
        if best.within_limits:
            if not split_pressed:
                break
            pressed = True
            counts = _pressed_spans_per_interval(problem, best, outcome.position_multipliers, counts, solver.settings)
        else:
            counts = _next_spans_per_interval(problem, reached, counts)
    assert best is not None
    if not best.within_limits and solver_status == SolverStatus.DEADLINE:
        raise DeadlineExceeded("the deadline passed before a trajectory inside the limits was found")
    if not best.within_limits:
        raise InfeasibleProblem(_infeasible_message(problem, best))
    return _Refinement(best, status, solver_status, iterations, sqp_ms)


def _no_worse(candidate: Evaluation, best: Evaluation) -> bool:
    """Whether an unconverged solve's `candidate` replaces `best`: no worse, or `best` breaks a limit."""
    return candidate.objective <= best.objective or not best.within_limits


def _unrefined(problem: PlanProblem, initial: Evaluation, knots_per_interval: int | None) -> _Refinement:
    """refine false: the start itself, time-scaled into the velocity, acceleration and jerk limits, written on
    `knots_per_interval` spans per interval where given (the same curve). Where its curve leaves a limit: the
    curve on more knots, those between waypoints pulled inside the ranges (`_split_start`), on the given count
    or (None) on the spans the SQP's retry would take. Raises InfeasibleProblem when that leaves a limit too."""
    ones = np.ones(problem.n_waypoints - 1, dtype=np.int64)
    if knots_per_interval is None:
        answer = initial if initial.within_limits else _split_start(
            problem, initial, _next_spans_per_interval(problem, initial, ones), retry=True
        )
    elif knots_per_interval == 1:
        answer = initial if initial.within_limits else None
    else:
        counts = ones * knots_per_interval
        answer = (
            evaluate_knots(problem, *refined_knots(initial, problem.waypoints, counts), counts)
            if initial.within_limits else _split_start(problem, initial, counts, retry=False)
        )
    if answer is None:
        raise InfeasibleProblem(_infeasible_message(problem, initial))
    return _Refinement(answer, PlanStatus.FEASIBLE, SolverStatus.NOT_REFINED, 0, 0.0)


# How far inside the position ranges fast mode's split start pulls its knots between waypoints, tried in turn
# (fraction of the range; the SQP's retry starts at the first). On the fast-mode cases of `bench/fast_mode.py`
# that left a range with one span (19 of 60 at 12, 24 and 48 waypoints), 1 % alone (no retry on 2 everywhere)
# brought 6 inside, 1 / 3 / 5 % with that retry 11, these 13 (session 18)
_SPLIT_MARGINS = (0.01, 0.02, 0.04, 0.08)


def _split_start(
    problem: PlanProblem, start: Evaluation, counts: np.ndarray | None, retry: bool
) -> Evaluation | None:
    """`start`'s trajectory written on `counts` (I − 1,) spans per interval, its knots between waypoints pulled
    inside the ranges (`_SPLIT_MARGINS`), each at its best time scale: the lowest inside every limit; with `retry`,
    where none is, the same on the spans the SQP would retry next (`_next_spans_per_interval`: 2 everywhere);
    None where none keeps every limit. Fast mode answers with it: the extra knots let the curve bend back inside,
    as they do for the SQP's retry, which starts from the same split (`_refine`)."""
    while counts is not None:
        knot_times, positions = refined_knots(start, problem.waypoints, counts)
        candidates = [
            rescaled(problem, evaluate_knots(problem, knot_times, _inside_ranges(problem, positions, counts, margin),
                                             counts))
            for margin in _SPLIT_MARGINS
        ]
        inside = [candidate for candidate in candidates if candidate.within_limits]
        if inside:
            return min(inside, key=lambda candidate: candidate.objective)
        counts = _next_spans_per_interval(problem, candidates[0], counts) if retry else None
    return None


_SPLIT_NEIGHBOURS = 1  # intervals on each side of one that left (or presses) a position range, split with it


def _with_neighbours(intervals: np.ndarray) -> np.ndarray:
    """The boolean mask (I − 1,) of `intervals` widened by `_SPLIT_NEIGHBOURS` on each side."""
    near = intervals.copy()
    for shift in range(1, _SPLIT_NEIGHBOURS + 1):
        near[shift:] |= intervals[:-shift]
        near[:-shift] |= intervals[shift:]
    return near


_PRESSED_GAIN = 3e-3  # a one-span plan is planned again on more spans where that would gain this much (relative)
_PRESSED_SAMPLES = 41  # per interval, where the curve's own distance from a position limit is measured
_PRESSED_LOWER = 1e-9  # the split plan replaces the one-span plan where lower by more than rounding (the same curve)
# ... and where its QP is no longer condensed, only where the estimate is at least this. Condensed, 128–160-waypoint
# one-span plans stay inside their ranges, and some were 18–28 % above the sparse engine's plans, which had left a
# range and been retried on 2 spans; this bound restores those (bench/RESULTS.md, session 15). At 0.3 % one
# 200-waypoint plan in 10 split 196 intervals: 9.6 % lower, 20 s instead of 2.7. Longer plans (sparse one-span QPs,
# which still leave their ranges and are retried) keep the condensed bound: a split of nearly every interval
# took 20 s at 200 waypoints, and the retry's QP grows with the path
_PRESSED_PAST_BOUND = 1e-2


def _pressed_spans_per_interval(
    problem: PlanProblem, best: Evaluation, position_multipliers: np.ndarray, counts: np.ndarray,
    settings: SolverSettings,
) -> np.ndarray | None:
    """After a plan on one span per interval that keeps every limit: 2 spans in each interval (and its neighbours)
    whose Bézier hull holds the plan at a position limit, where splitting would gain at least `_PRESSED_GAIN` of
    the objective by the first-order estimate Σ μ · (1 − r): μ, the last QP's multipliers on an interval's position
    rows (`position_multipliers` (I − 1, K), gain per unit of limit ratio), and 1 − r the room between the curve
    itself (sampled) and the limit that its hull hides. None where nothing gains that much, where `counts` has more
    than one span somewhere, or where the split spline has more than `settings.condense_free_below` spans and free
    positions (its QP is no longer condensed: a retry of seconds), unless the one-span plan's QP was condensed
    (`settings.condense_below`) and the estimate is at least `_PRESSED_PAST_BOUND`.
    Measured on tool paths (bench/RESULTS.md, session 14): where the estimate was ≥ 0.3 % the retry gained
    0.3–8.4 %, where it was lower at most 0.46 %."""
    if not np.all(counts == DEFAULT_KNOTS_PER_INTERVAL) or not np.any(position_multipliers > 0):
        return None
    bounded = problem.limits.bounded
    times = best.times
    fraction = np.linspace(0.0, 1.0, _PRESSED_SAMPLES)
    samples = times[:-1, None] + np.diff(times)[:, None] * fraction[None, :]
    curve = best.spline(samples.ravel()).reshape(*samples.shape, problem.dof)
    room = np.maximum(1.0 - position_ratios(problem.limits, curve).max(axis=1), 0.0)  # (I − 1, B)
    gains = np.sum(position_multipliers[:, bounded] * room, axis=1)
    if gains.sum() < _PRESSED_GAIN * abs(best.objective):
        return None
    split = np.where(_with_neighbours(gains > 0), AUTO_KNOTS_PER_INTERVAL[-1], counts)
    independent = split.sum() + (split - 1).sum() * problem.dof
    if independent <= settings.condense_free_below:
        return split
    condensed = problem.n_waypoints - 1 <= settings.condense_below
    return split if condensed and gains.sum() >= _PRESSED_PAST_BOUND * abs(best.objective) else None


def _next_spans_per_interval(problem: PlanProblem, reached: Evaluation, counts: np.ndarray) -> np.ndarray | None:
    """The spans per interval (I − 1,) of the next attempt after `reached`, planned on `counts`, left a limit.
    After one span everywhere: 2 in each interval whose spans left a position range and in `_SPLIT_NEIGHBOURS`
    on each side (splitting only where the curve must bend back inside keeps the added variables few; measured
    in bench/RESULTS.md, session 7). Otherwise, or when that splits none: 2 in every interval. None when every
    interval has 2 already (AUTO_KNOTS_PER_INTERVAL's last)."""
    everywhere = np.maximum(counts, AUTO_KNOTS_PER_INTERVAL[-1])
    if np.all(counts == DEFAULT_KNOTS_PER_INTERVAL):
        near = _with_neighbours(interval_position_ratios(problem, reached) > 1.0 + _POSITION_TOLERANCE)
        if near.any():
            return np.where(near, everywhere, counts)
    return None if _split_everywhere(counts) else everywhere


def _split_everywhere(counts: np.ndarray) -> bool:
    """Whether spans per interval `counts` (I − 1,) are the automatic choice's last: its most in every interval."""
    return bool(np.all(counts >= AUTO_KNOTS_PER_INTERVAL[-1]))


def _inside_ranges(
    problem: PlanProblem, positions: np.ndarray, spans_per_interval: np.ndarray, margin: float = 0.01
) -> np.ndarray:
    """Knot positions (S + 1, K) [rad] with those between waypoints pulled `margin` (a fraction of the range, 1 %
    for the SQP) inside every position range: the start of a retry with more knots, after the curve through the
    waypoints alone left a range."""
    limits = problem.limits
    bounded = limits.bounded
    distance = margin * np.where(bounded, limits.position_upper - limits.position_lower, 0.0)
    lower = np.where(bounded, limits.position_lower + distance, -np.inf)
    upper = np.where(bounded, limits.position_upper - distance, np.inf)
    inner = np.ones(len(positions), dtype=bool)
    inner[waypoint_knots(spans_per_interval)] = False
    out = positions.copy()
    out[inner] = np.clip(positions[inner], lower, upper)
    return out


def _check_knots(problem: PlanProblem, knots_per_interval: int) -> None:
    if not 1 <= knots_per_interval <= MAX_KNOTS_PER_INTERVAL:
        raise InvalidRequest(
            "knots_per_interval", f"must be an integer in [1, {MAX_KNOTS_PER_INTERVAL}], got {knots_per_interval}"
        )
    if knots_per_interval * (problem.n_waypoints - 1) > MAX_SPANS:
        raise InvalidRequest(
            "knots_per_interval",
            f"{knots_per_interval} spans per interval over {problem.n_waypoints - 1} intervals exceed the maximum of "
            f"{MAX_SPANS} spans",
        )


def _start(
    problem: PlanProblem, initial_intervals: np.ndarray | None, warm_start: WarmStartLabel,
    model_version: str | None, best_of_both: bool = False,
) -> tuple[WarmStartLabel, str | None, TimeScaledStart]:
    """The time-scaled start and its label: the given intervals, or the heuristic where they are unusable; with
    `best_of_both` (the start is the answer: refine false) whichever of the two keeps the limits with the lower
    objective, the given one first weighed against its blends towards the heuristic's shape (`_best_blend`,
    labelled as the given start: they are that start's shape, bent towards the heuristic's). A given start that
    leaves a position range is still refined from: the SQP brings it back inside (on tool paths of 12–48
    waypoints where a learned start did, 1.3–1.7× faster than from the heuristic start, the same objectives;
    bench/RESULTS.md, session 9), and `plan` starts again from the heuristic only where it found no trajectory
    inside the limits."""
    if not usable_intervals(initial_intervals, problem.n_waypoints):
        heuristic = heuristic_time_law(problem)
        return "heuristic", None, _levelled(problem, heuristic) if best_of_both else heuristic
    given = np.asarray(initial_intervals, dtype=float)
    if not best_of_both:
        (initial,) = time_scaled_starts(problem, [given])
        return warm_start, model_version, initial
    # the given start and the heuristic's candidates scaled in one pass of the kernel
    initial, *candidates = time_scaled_starts(problem, [given, *candidate_shapes(problem)])
    fallback = min(candidates, key=lambda start: start.rank)
    if fallback.within_limits and problem.at_rest:
        initial = _best_blend(problem, initial, fallback) or initial
    if (not fallback.within_limits, fallback.objective) < (not initial.within_limits, initial.objective):
        return "heuristic", None, _levelled(problem, fallback)
    return warm_start, model_version, _levelled(problem, initial)


def _levelled(problem: PlanProblem, start: TimeScaledStart) -> TimeScaledStart:
    """Fast mode's answer: `start`, or its levelled time law (`sqp.levelled_intervals`) where that keeps every
    limit with a lower objective. Measured on `bench/fast_mode.py --cases 20` (session 18): the median gap to the
    refined plan at 12 / 24 / 48 waypoints 1.20 / 2.14 / 2.03 % → 0.78 / 1.99 / 1.53 % (at rest, the model's start),
    for about 0.3 ms more; from motion (`--start-share 0.3`, the heuristic's start) 9.79 / 14.23 / 12.09 % →
    5.24 / 7.29 / 6.90 % (both on the paths one span answers). It is not used where the SQP follows, whose time it
    did not change (0.98–1.03×)."""
    if not start.within_limits:
        return start
    levelled = levelled_intervals(problem, start.intervals)
    if levelled is None:
        return start
    candidate = TimeScaledStart(problem, *levelled)
    return candidate if candidate.within_limits and candidate.objective < start.objective else start


# Geometric blends of a given start's interval shape with the heuristic's, given^(1 − w) · heuristic^w, that fast
# mode weighs against the given start: a few near it where the given start keeps every limit (with `v5`, the best
# of w = 0, 0.1, 0.25 took the median objective gap at 12 / 24 / 48 waypoints from 1.12 / 2.58 / 2.37 % to 1.05 /
# 2.23 / 2.09 %, nine weights no further), the whole way across where it leaves a range (`bench/fast_mode.py
# --cases 20`, bench/RESULTS.md session 13). At rest only: from motion each blend's scale is searched, and the
# blends took fast mode from 7.8 to 11.2 ms at 12 waypoints for a median gap of 1.71 instead of 2.03 % on the
# one-span answers (`--start-share 0.3`, session 18)
BLEND_WEIGHTS_INSIDE = (0.1, 0.25)
BLEND_WEIGHTS_OUTSIDE = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _best_blend(problem: PlanProblem, given: TimeScaledStart, heuristic: TimeScaledStart) -> TimeScaledStart | None:
    """Of the given start and its blends with the heuristic's shape (`BLEND_WEIGHTS_INSIDE`, or
    `BLEND_WEIGHTS_OUTSIDE` where the given one leaves a limit: at rest a position range, since the time scale
    keeps the others), each at its best time scale, the one inside every limit with the lowest objective; None
    where none is inside. The shape decides where the curve through the waypoints bulges, so a blend can come
    back inside while keeping most of what the given start knows of the optimum."""
    weights = BLEND_WEIGHTS_INSIDE if given.within_limits else BLEND_WEIGHTS_OUTSIDE
    log_given = np.log(given.intervals / given.intervals.sum())
    log_heuristic = np.log(heuristic.intervals / heuristic.intervals.sum())
    blends = time_scaled_starts(problem, [np.exp((1 - w) * log_given + w * log_heuristic) for w in weights])
    inside = [start for start in [given, *blends] if start.within_limits]
    return min(inside, key=lambda start: start.objective, default=None)


def _inside_positions(evaluation: Evaluation) -> bool:
    return evaluation.hull_ratio["position"] <= 1.0 + _POSITION_TOLERANCE


def _infeasible_message(problem: PlanProblem, best: Evaluation) -> str:
    """Why no plan: the position limits (the path itself), else a limit the start and end states could not keep
    (at rest every time law is scaled into the velocity, acceleration and jerk limits, so only moving ends get
    here)."""
    if not _inside_positions(best):
        return (
            "no trajectory through these waypoints inside the position limits was found "
            f"(best start exceeds a position limit by {100 * (best.hull_ratio['position'] - 1):.3g} % of its range)"
        )
    kind = max(LIMIT_KINDS[1:], key=lambda k: best.hull_ratio[k])
    return (
        f"no trajectory through these waypoints from the given start_state to the end_state keeping the {kind} "
        f"limits was found (the best exceeds them {best.hull_ratio[kind]:.3g} times); try a state closer to rest "
        "or more room before the first and after the last waypoint"
    )


def final_check(problem: PlanProblem, evaluation: Evaluation) -> dict[str, float]:
    """The last step before any trajectory leaves the core: recompute, from the spline alone, that it passes
    every waypoint (≤ 1e-6 rad) at its waypoint time, starts and ends in the requested states (≤ 1e-9 of the
    limits) and keeps every limit on the Bézier hull of every span (hence at every instant). Returns the
    limit ratios for the response, sampled on every span (`sampled_limit_ratios`).
    Raises TrajplanError (an internal error, never a wrong plan) when any of these fails."""
    spline, times = evaluation.spline, evaluation.times
    knots = np.asarray(spline.t, dtype=float)
    if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(spline.c)) and np.all(np.diff(times) > 0)):
        raise TrajplanError("the planned trajectory is not finite; no plan is returned")
    passing = float(np.max(np.abs(spline(times) - problem.waypoints)))
    if passing > WAYPOINT_TOLERANCE_RAD:
        raise TrajplanError(f"the planned trajectory misses a waypoint by {passing:.3g} rad; no plan is returned")
    velocity, acceleration = _end_derivatives(spline)
    limits, states = problem.limits, problem.states
    wanted_velocity = np.stack([states.start_velocity, states.end_velocity])
    wanted_acceleration = np.stack([states.start_acceleration, states.end_acceleration])
    if np.any(np.abs(velocity - wanted_velocity) > END_STATE_TOLERANCE * limits.velocity) or np.any(
        np.abs(acceleration - wanted_acceleration) > END_STATE_TOLERANCE * limits.acceleration
    ):
        raise TrajplanError(
            "the planned trajectory does not start and end in the requested states; no plan is returned"
        )
    ordinates = spline_spans(spline, _spline_knots(spline))  # once, for the hull and for the samples
    hull = limit_ratios(problem.limits, *hull_arrays(ordinates))
    if any(ratio > 1.0 + 1e-9 for ratio in hull.values()):
        worst = max(hull, key=lambda kind: hull[kind])
        raise TrajplanError(
            f"the planned trajectory exceeds its {worst} limit ({hull[worst]:.6g}); no plan is returned"
        )
    return sampled_limit_ratios(problem.limits, ordinates)


def _end_derivatives(spline: BSpline) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration (2, K) at both ends of a clamped quintic, straight from its control points
    (exact: the derivative of a clamped B-spline at an end depends on its three end control points only;
    evaluating near-equal points through the basis would add rounding amplified by 1/h²)."""
    t, c = np.asarray(spline.t, dtype=float), np.asarray(spline.c, dtype=float)
    first = 5 * (c[1] - c[0]) / (t[6] - t[1]), 5 * (c[2] - c[1]) / (t[7] - t[2])
    last = 5 * (c[-1] - c[-2]) / (t[-2] - t[-7]), 5 * (c[-2] - c[-3]) / (t[-3] - t[-8])
    velocity = np.stack([first[0], last[0]])
    acceleration = np.stack([4 * (first[1] - first[0]) / (t[6] - t[2]), 4 * (last[0] - last[1]) / (t[-3] - t[-7])])
    return velocity, acceleration


def _spline_knots(spline: BSpline) -> np.ndarray:
    """The distinct knots of a spline: its span boundaries [s]."""
    return np.unique(np.asarray(spline.t, dtype=float))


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
    return repaired(problem, candidate)
