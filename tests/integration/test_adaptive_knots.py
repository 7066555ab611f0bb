"""Spans per waypoint interval that differ between intervals: the knot bookkeeping (`spline.waypoint_knots`,
`evaluate.refined_knots`, `evaluate.interval_position_ratios`), the SQP on such a layout, and the planner's retry
that splits only the intervals where one span per interval left a position range."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from trajplan.core import planner, sqp
from trajplan.core.evaluate import evaluate, evaluate_knots, interval_position_ratios, refined_knots
from trajplan.core.paths import random_walk
from trajplan.core.planner import PlanResult, plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.spline import times_from_intervals, waypoint_knots
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_start
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


@pytest.fixture(scope="module")
def solver() -> SqpSolver:
    return SqpSolver()


def test_waypoint_knots_count_the_spans_before_each_waypoint() -> None:
    assert waypoint_knots(np.array([1, 2, 1, 3])).tolist() == [0, 1, 3, 4, 7]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, 4), min_size=1, max_size=6), st.integers(0, 2**16))
def test_refined_knots_write_the_same_curve(gen3: RobotProfile, counts: list[int], seed: int) -> None:
    """Any spans per interval: the spline through the refined knots is the original curve, every waypoint at its
    knot and its time."""
    rng = np.random.default_rng(seed)
    waypoints = random_walk(gen3, len(counts) + 1, rng)
    problem = PlanProblem.create(gen3, waypoints, 0.5)
    coarse = evaluate(problem, rng.uniform(0.3, 1.5, len(counts)))
    spans_per_interval = np.array(counts)
    knot_times, positions = refined_knots(coarse, waypoints, spans_per_interval)
    assert knot_times.shape == (sum(counts) + 1,) and np.all(np.diff(knot_times) > 0)
    at_waypoint = waypoint_knots(spans_per_interval)
    assert np.array_equal(knot_times[at_waypoint], coarse.times)
    assert np.array_equal(positions[at_waypoint], waypoints)
    fine = evaluate_knots(problem, knot_times, positions, spans_per_interval)
    grid = np.linspace(0.0, coarse.duration, 400)
    assert np.max(np.abs(fine.spline(grid) - coarse.spline(grid))) <= 1e-8
    assert np.array_equal(fine.times, coarse.times)
    assert fine.objective == pytest.approx(coarse.objective, rel=1e-8)


def test_interval_position_ratios_locate_the_hull_maximum(gen3: RobotProfile) -> None:
    """Per interval, the raw Bézier hull of position over the interval's spans; their maximum is the evaluation's
    position ratio."""
    waypoints = random_walk(gen3, 9, np.random.default_rng(4))
    problem = PlanProblem.create(gen3, waypoints, 0.3)
    coarse = heuristic_start(problem)
    counts = np.array([1, 3, 1, 2, 1, 1, 2, 1])
    fine = evaluate_knots(problem, *refined_knots(coarse, waypoints, counts), counts)
    ratios = interval_position_ratios(problem, fine)
    assert ratios.shape == (8,)
    assert float(ratios.max()) == pytest.approx(fine.hull_ratio["position"], rel=1e-12)
    bounded = gen3.limits.bounded
    lower, upper = gen3.limits.position_lower[bounded], gen3.limits.position_upper[bounded]
    for interval in range(8):  # the curve itself never exceeds its hull
        times = np.linspace(fine.times[interval], fine.times[interval + 1], 200)
        on_curve = np.abs(fine.spline(times)[:, bounded] - (upper + lower) / 2) / ((upper - lower) / 2)
        assert on_curve.max() <= ratios[interval] + 1e-12


def test_next_spans_split_where_the_range_was_left_then_everywhere(gen3: RobotProfile) -> None:
    """After one span everywhere: 2 spans in each interval whose hull left a range and one neighbour on each
    side; after that, 2 everywhere; then no further attempt. A trajectory inside every range: 2 everywhere."""
    waypoints = random_walk(gen3, 9, np.random.default_rng(4))
    problem = PlanProblem.create(gen3, waypoints, 0.3)
    reached = heuristic_start(problem)
    ones = np.ones(8, dtype=np.int64)
    assert reached.hull_ratio["position"] <= 1.0
    assert planner._next_spans_per_interval(problem, reached, ones).tolist() == [2] * 8
    # joint 1's upper limit between its curve's highest and second-highest interval: that interval leaves it
    joint = 1
    peaks = np.array([
        reached.spline(np.linspace(reached.times[i], reached.times[i + 1], 400))[:, joint].max() for i in range(8)
    ])
    top, second = np.sort(peaks)[-1], np.sort(peaks)[-2]
    upper = gen3.limits.position_upper.copy()
    upper[joint] = (top + second) / 2
    limits = dataclasses.replace(gen3.limits, position_upper=upper)
    tight = PlanProblem(problem.robot, waypoints, limits, 0.3)
    outside = interval_position_ratios(tight, reached) > 1.0 + 1e-9
    assert outside[int(np.argmax(peaks))]
    split = planner._next_spans_per_interval(tight, reached, ones)
    assert split is not None
    near = np.zeros(8, dtype=bool)
    for interval in np.flatnonzero(outside):
        near[max(interval - 1, 0) : interval + 2] = True
    assert np.array_equal(split, np.where(near, 2, 1))
    assert planner._next_spans_per_interval(tight, reached, split).tolist() == [2] * 8
    assert planner._next_spans_per_interval(tight, reached, np.full(8, 2)) is None


def test_retry_splits_only_the_intervals_that_left_a_range(gen3: RobotProfile, solver: SqpSolver) -> None:
    """A 12-waypoint tool path whose one-span curve leaves a position range (found in a seeded sweep): the plan
    has 2 spans in some intervals and 1 in the others, passes the independent evaluator, and is no worse than
    the plan with 2 spans everywhere beyond 1 %."""
    rng = np.random.default_rng(19)
    for _ in range(2):
        waypoints = tool_path(gen3, rng, 12)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    single = solver.solve(problem, *_single_span_start(problem), np.ones(11, dtype=np.int64))
    reached = evaluate_knots(problem, times_from_intervals(single.spans), single.knot_positions, np.ones(11))
    assert reached.hull_ratio["position"] > 1.0 + 1e-9  # one span per interval cannot keep this path inside
    result = plan(problem, solver)
    spans = len(result.knots) - 11
    assert 11 < spans < 22  # split in some intervals only
    check_response(result.to_dict(), waypoints, gen3, jerk_weight)
    everywhere = plan(problem, solver, knots_per_interval=2)
    assert result.objective <= everywhere.objective * 1.01


def _single_span_start(problem: PlanProblem) -> tuple[np.ndarray, np.ndarray]:
    start = heuristic_start(problem)
    return start.intervals, problem.waypoints


def test_the_layout_frees_every_knot_that_is_no_waypoint() -> None:
    layout = sqp._Layout.create(2, np.array([1, 3, 2]))
    assert layout.n_spans == 6 and layout.free_knots.tolist() == [2, 3, 5]
    # spans, inner-knot velocities and accelerations (5 knots × 2 joints each), then the free positions
    assert layout.n_vars == 6 + 2 * 5 * 2 + 3 * 2
    positions = layout.local[:, :, [0, 3]]  # each span's p0 and p1 variable, −1 where a waypoint fixes it
    assert (positions[:, 0, 0] >= 0).tolist() == [False, False, True, True, False, True]
    assert (positions[:, 0, 1] >= 0).tolist() == [False, True, True, False, True, False]


def test_the_solver_refuses_spans_that_do_not_match_the_counts(gen3: RobotProfile, solver: SqpSolver) -> None:
    waypoints = random_walk(gen3, 3, np.random.default_rng(0))
    problem = PlanProblem.create(gen3, waypoints, 0.5)
    with pytest.raises(ValueError, match="3 spans for 4"):
        solver.solve(problem, np.ones(3), np.zeros((4, 6)), np.array([1, 3]))


def _leaving_path(gen3: RobotProfile) -> tuple[PlanProblem, np.ndarray, np.ndarray, np.ndarray]:
    """The 12-waypoint tool path above whose one-span curve leaves a position range, and its retry's start as
    the planner makes it: spans (S,), knot positions (S + 1, K) pulled inside the ranges, spans per interval."""
    rng = np.random.default_rng(19)
    for _ in range(2):
        waypoints = tool_path(gen3, rng, 12)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    problem = PlanProblem.create(gen3, waypoints, jerk_weight)
    start = heuristic_start(problem)
    counts = planner._next_spans_per_interval(problem, start, np.ones(11, dtype=np.int64))
    assert counts is not None and counts.max() > 1
    knot_times, positions = refined_knots(start, waypoints, counts)
    return problem, np.diff(knot_times), planner._inside_ranges(problem, positions, counts), counts


def _held_solve(solver: SqpSolver, problem: PlanProblem, spans: np.ndarray, positions: np.ndarray) -> sqp.SqpOutcome:
    """The one-span solve of the problem whose waypoints are all the knots: the spline with every knot held."""
    through_knots = dataclasses.replace(problem, waypoints=positions)
    return solver.solve(through_knots, spans, positions, np.ones(len(spans), dtype=np.int64))


def test_least_jerk_positions_keep_the_limits_and_lower_each_joints_jerk(
    gen3: RobotProfile, solver: SqpSolver
) -> None:
    """At the spans of a held solve: the free knots move, the waypoints do not; every limit still holds; no joint's
    jerk energy rises; and no small move of one free position that keeps the limits lowers a joint's energy further
    (checked on the projected spline, not on the QP's matrices)."""
    problem, spans, positions, counts = _leaving_path(gen3)
    held = _held_solve(solver, problem, spans, positions)
    scaling = sqp._Scaling.of(problem)
    before = sqp._project(scaling, held.spans, held.knot_positions)
    assert sqp._inside(before)
    free = sqp._Layout.create(problem.dof, counts).free_knots
    moved = sqp._least_jerk_positions(scaling, before, free)
    at_waypoint = waypoint_knots(counts)
    assert np.array_equal(moved[at_waypoint], held.knot_positions[at_waypoint])
    assert np.abs(moved[free] - before.positions[free]).max() > 1e-3
    after = sqp._project(scaling, held.spans, moved)
    assert after.violation <= 1e-5
    energy, rounding = after.energy.sum(axis=0), 1e-9 * float(before.energy.sum(axis=0).max())
    assert np.all(energy <= before.energy.sum(axis=0) + rounding)
    for knot in free:
        for joint in range(problem.dof):
            for delta in (-1e-4, 1e-4):
                nudged = moved.copy()
                nudged[knot, joint] += delta
                trial = sqp._project(scaling, held.spans, nudged)
                if trial.violation <= after.violation:
                    assert trial.energy[:, joint].sum() >= energy[joint] - rounding


def test_alternation_is_no_worse_than_holding_the_knots(gen3: RobotProfile, solver: SqpSolver) -> None:
    """`alternate`: the solve starts as the held one and keeps only rounds that lower it; the waypoints stay, the
    result keeps every limit, and it never claims convergence."""
    problem, spans, positions, counts = _leaving_path(gen3)
    held = _held_solve(solver, problem, spans, positions)
    alternated = solver.solve(problem, spans, positions, counts, alternate=True)
    scaling = sqp._Scaling.of(problem)
    held_objective = sqp._project(scaling, held.spans, held.knot_positions).objective
    reached = sqp._project(scaling, alternated.spans, alternated.knot_positions)
    assert sqp._inside(reached)
    assert reached.objective < held_objective * (1 - 1e-4)
    at_waypoint = waypoint_knots(counts)
    assert np.array_equal(alternated.knot_positions[at_waypoint], problem.waypoints)
    assert not alternated.converged
    assert alternated.iterations > held.iterations


def test_alternation_honours_the_deadline(gen3: RobotProfile, solver: SqpSolver) -> None:
    """A deadline already past: no iteration and no round; the start comes back, marked "deadline"."""
    problem, spans, positions, counts = _leaving_path(gen3)
    outcome = solver.solve(problem, spans, positions, counts, deadline=time.monotonic() - 1.0, alternate=True)
    assert outcome.return_status == sqp.SolverStatus.DEADLINE and outcome.iterations == 0
    assert np.array_equal(outcome.knot_positions, positions)


class _RecordingSolver(SqpSolver):
    """The real solver, recording each solve's spans per interval and `alternate`."""

    def __init__(self, settings: sqp.SolverSettings) -> None:
        super().__init__(settings)
        self.calls: list[tuple[np.ndarray, bool]] = []
        self.bring_back: list[bool] = []

    def solve(
        self, problem: PlanProblem, spans: np.ndarray, knot_positions: np.ndarray, spans_per_interval: np.ndarray,
        deadline: float | None = None, alternate: bool = False, bring_back: bool = True,
    ) -> sqp.SqpOutcome:
        self.calls.append((np.asarray(spans_per_interval), alternate))
        self.bring_back.append(bring_back)
        return super().solve(problem, spans, knot_positions, spans_per_interval, deadline, alternate, bring_back)


@pytest.mark.parametrize("alternate_from", [2, 0])
def test_a_retry_on_enough_spans_alternates(gen3: RobotProfile, alternate_from: int) -> None:
    """The planner's retry after a range was left refines the knots between waypoints by alternation on splines of
    at least `alternate_from` spans (0: never), and the plan passes the independent evaluator either way."""
    problem, _, _, _ = _leaving_path(gen3)
    recording = _RecordingSolver(sqp.SolverSettings(alternate_from=alternate_from))
    result = plan(problem, recording)
    check_response(result.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
    (first_counts, first_alternates), *retries = recording.calls
    assert np.all(first_counts == 1) and not first_alternates
    assert retries and retries[0][0].sum() > len(first_counts)
    assert all(alternates == (alternate_from > 0) for _, alternates in retries)


def test_explicit_knots_on_enough_spans_alternate(gen3: RobotProfile) -> None:
    """`knots_per_interval` 2 on a 12-waypoint path with `alternate_from=2`: the one solve alternates, and the plan
    passes the independent evaluator."""
    problem, _, _, _ = _leaving_path(gen3)
    recording = _RecordingSolver(sqp.SolverSettings(alternate_from=2))
    result = plan(problem, recording, knots_per_interval=2)
    check_response(result.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
    assert [(counts.tolist(), alternates) for counts, alternates in recording.calls] == [([2] * 11, True)]


def _checked_bench_plan(gen3: RobotProfile, n_waypoints: int, case: int) -> tuple[PlanResult, _RecordingSolver]:
    """`bench/core_solve.py`'s seeded tool path `case` of `n_waypoints` planned with the planner's choice of knots,
    the answer checked by the independent evaluator; and the solves it made."""
    rng = np.random.default_rng(n_waypoints)
    for _ in range(case + 1):
        waypoints = tool_path(gen3, rng, n_waypoints)[0]
        jerk_weight = float(rng.uniform(0, 0.95))
    recording = _RecordingSolver(sqp.SolverSettings())
    result = plan(PlanProblem.create(gen3, waypoints, jerk_weight), recording)
    check_response(result.to_dict(), waypoints, gen3, jerk_weight)
    return result, recording


def test_a_200_waypoint_retry_alternates_by_default(gen3: RobotProfile) -> None:
    """A seeded 200-waypoint tool path whose one-span plan leaves a range (`bench/core_solve.py`'s case 16): its
    retry has more than 200 spans, so by default it alternates, and the plan passes the independent evaluator."""
    result, recording = _checked_bench_plan(gen3, 200, 16)
    (first_counts, _), *retries = recording.calls
    assert np.all(first_counts == 1) and retries
    assert all(counts.sum() >= 201 and alternates for counts, alternates in retries)
    assert len(result.knots) == retries[0][0].sum() + 2 * 5 + 1  # the retry's plan (clamped quintic knots)


def test_a_retry_that_ends_outside_a_range_moves_its_knots_back_inside(gen3: RobotProfile) -> None:
    """A seeded 1,000-waypoint tool path (`bench/core_solve.py --lengths 1000`'s case 18, waypoints 0.02 rad from
    joint limits) whose alternated retries each ended 0.3 % outside a position range with every knot held: it was
    refused as infeasible, though 3 knots an interval plan it. On the last retry (2 spans everywhere) the
    least-jerk move brings the held solve's curve back inside, and the plan passes the independent evaluator; the
    first retry does not move back (the retry on 2 everywhere that follows it planned seeded paths 10–11 % lower)."""
    _, recording = _checked_bench_plan(gen3, 1000, 18)
    assert [(int(counts.sum()), alternates) for counts, alternates in recording.calls] == [
        (999, False), (1291, True), (1998, True)
    ]
    assert recording.bring_back == [False, False, True]


@pytest.mark.parametrize("window", [slice(60, 90), slice(0, 12), slice(-12, None)])
def test_a_least_jerk_step_takes_only_the_knots_its_free_knots_reach(
    gen3: RobotProfile, monkeypatch: pytest.MonkeyPatch, window: slice
) -> None:
    """`_least_jerk_step` on the spans and knots within `_RESPONSE_REACH` of its free knots (a random walk of 150
    waypoints on 2 spans an interval: 298 spans, the knots between waypoints moved off the start's curve by up to
    0.02 rad; a window of free knots in the middle and at each end) moves the knots as the same step over the whole
    path does, to 1e-12 of the largest move, and moves them."""
    rng = np.random.default_rng(5)
    waypoints = random_walk(gen3, 150, rng)
    problem = PlanProblem.create(gen3, waypoints, 0.4)
    counts = np.full(149, 2, dtype=np.int64)
    knot_times, positions = refined_knots(heuristic_start(problem), waypoints, counts)
    all_free = sqp._Layout.create(problem.dof, counts).free_knots
    positions[all_free] += rng.uniform(-0.02, 0.02, size=(all_free.size, problem.dof))
    scaling = sqp._Scaling.of(problem)
    iterate = sqp._project(scaling, np.diff(knot_times), positions)
    free = all_free[window]
    if window.start == 60:  # the middle window: the path is cut on both sides
        assert free.min() > sqp._RESPONSE_REACH and free.max() + sqp._RESPONSE_REACH < iterate.spans.size
    local = sqp._least_jerk_step(scaling, iterate, free)
    monkeypatch.setattr(sqp, "_RESPONSE_REACH", iterate.spans.size)
    whole = sqp._least_jerk_step(scaling, iterate, free)
    assert np.abs(whole).max() > 1e-3
    assert np.abs(local - whole).max() <= 1e-12 * np.abs(whole).max()


def test_the_least_jerk_move_brings_a_knot_outside_its_range_back_inside(gen3: RobotProfile) -> None:
    """What the last retry's `bring_back` relies on (`sqp._least_jerk_positions`): a 12-waypoint random walk on 2 spans
    an interval, every limit kept, with the in-between knot nearest a finite joint limit pushed 5 mrad past it; at
    the same spans the move brings that row back to its bound (the rows are linear in the positions there) and
    keeps every other limit."""
    problem = PlanProblem.create(gen3, random_walk(gen3, 12, np.random.default_rng(0)), 0.3)
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.full(problem.n_waypoints - 1, 2))
    waypoints = np.array(problem.waypoints, dtype=float)
    spans = np.repeat(np.asarray(heuristic_start(problem).intervals, dtype=float) * 0.75, 2)  # slower: inside
    positions = np.empty((2 * problem.n_waypoints - 1, problem.dof))
    positions[::2], positions[1::2] = waypoints, 0.5 * (waypoints[:-1] + waypoints[1:])
    assert sqp._inside(sqp._project(scaling, spans, positions))
    finite = np.isfinite(scaling.joint_lower) & np.isfinite(scaling.joint_upper)  # not the continuous joints
    lower, upper = np.where(finite, scaling.joint_lower, -1.0), np.where(finite, scaling.joint_upper, 1.0)
    centre, half_range = 0.5 * (lower + upper), 0.5 * (upper - lower)
    free = layout.free_knots
    nearness = np.where(finite, np.abs(positions[free] - centre) / half_range, -1.0)
    slot, joint = np.unravel_index(np.argmax(nearness), nearness.shape)
    knot = free[slot]
    side = np.sign(positions[knot, joint] - centre[joint])
    positions[knot, joint] = centre[joint] + side * (half_range[joint] + 0.005)
    outside = sqp._project(scaling, spans, positions)
    assert outside.maxima[0] > 1.0 + 1e-4 and outside.maxima[1:].max() < 1.0
    moved = sqp._least_jerk_positions(scaling, outside, free)
    assert sqp._inside(sqp._project(scaling, spans, moved))
    assert side * (moved[knot, joint] - positions[knot, joint]) < -0.005  # the knot itself moved back
