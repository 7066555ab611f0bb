"""Fast mode (`refine: false`, issue 12 item 5): the answer is the better of the model's time-scaled start and the
heuristic's, so it is never infeasible where the heuristic start keeps the limits, and never worse than it."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core.evaluate import evaluate
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver, levelled_intervals
from trajplan.core.warm_start import heuristic_start, heuristic_time_law, time_scaled_starts
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

from tests.evaluator import check_response


@pytest.fixture(scope="module")
def gen3() -> RobotProfile:
    return load_profile("kinova_gen3_6dof")


@pytest.mark.parametrize("seed", range(10))
def test_fast_mode_takes_the_better_start(gen3: RobotProfile, seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(4, 24)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    heuristic = heuristic_start(problem)
    # a prediction of the kind a poor model makes: the heuristic's shape, each interval off by up to ×3 either way
    predicted = heuristic.intervals * np.exp(rng.uniform(-1.1, 1.1, heuristic.intervals.size))
    try:
        fast = plan(problem, SqpSolver(), initial_intervals=predicted, warm_start="model", model_version="m",
                    refine=False)
    except InfeasibleProblem:
        assert not heuristic.within_limits  # neither start keeps the position limits: only the SQP could
        return
    assert fast.iterations == 0
    if heuristic.within_limits:
        check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
        assert fast.objective <= heuristic.objective * (1 + 1e-12)
    assert fast.warm_start in ("model", "heuristic")
    assert (fast.model_version == "m") == (fast.warm_start == "model")


# Seeds whose perturbed optimum leaves a position range where the heuristic start keeps every limit (found by a
# sweep over seeds 900–1049; the others' perturbed optimum stays inside or the heuristic's leaves a range too)
_OUTSIDE_SEEDS = (908, 926, 948, 969, 978, 987)


@pytest.mark.parametrize("seed", _OUTSIDE_SEEDS)
def test_a_start_outside_a_position_range_is_blended_back_inside(gen3: RobotProfile, seed: int) -> None:
    """A given start of the kind a good model makes (the optimum's intervals, each off by up to ±25 %) whose
    curve leaves a position range, where the heuristic's keeps every limit: fast mode answers with a blend of
    the two shapes (`planner._best_blend`), inside every limit and better than the heuristic start (without the
    blend the answer would be the heuristic start itself)."""
    rng = np.random.default_rng(seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(8, 30)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    solver = SqpSolver()
    heuristic = heuristic_time_law(problem)
    optimum = plan(problem, solver, knots_per_interval=1)
    predicted = np.diff(optimum.waypoint_times) * np.exp(rng.uniform(-0.25, 0.25, problem.n_waypoints - 1))
    (given,) = time_scaled_starts(problem, [predicted])
    assert heuristic.within_limits and not given.within_limits
    assert given.ratios["position"] > 1.0
    fast = plan(problem, solver, initial_intervals=predicted, warm_start="model", model_version="m", refine=False)
    check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
    assert fast.warm_start == "model"
    assert fast.objective < heuristic.objective
    assert fast.objective >= optimum.objective * (1 - 1e-9)


# Seeds whose heuristic start leaves a position range on one span per interval (a sweep over 1100–1159 found 20;
# the split start brought 16 of them inside, these among them)
_SPLIT_SEEDS = (1103, 1106, 1116, 1130, 1143, 1157)


@pytest.mark.parametrize("seed", _SPLIT_SEEDS)
def test_a_start_outside_a_position_range_is_answered_on_more_knots(gen3: RobotProfile, seed: int) -> None:
    """Where no one-span time law keeps the position ranges, fast mode answers with the start the SQP's retry
    takes (`planner._split_start`): 2 spans in the intervals that left a range, the knots between waypoints pulled
    inside. The answer keeps every limit (checked by the independent evaluator) and still has no SQP iteration."""
    rng = np.random.default_rng(seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(8, 30)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    assert not heuristic_time_law(problem).within_limits
    fast = plan(problem, SqpSolver(), refine=False)
    check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
    assert fast.iterations == 0 and fast.status == "feasible" and fast.warm_start == "heuristic"
    assert len(fast.knots) - 2 * 5 > problem.n_waypoints  # knots between the waypoints


def test_levelling_lowers_slack_time_laws_inside_every_limit(gen3: RobotProfile) -> None:
    """`sqp.levelled_intervals` on the heuristic's time laws of seeded tool paths (the last four from motion):
    where it answers, the spline through the waypoints at its intervals, in the problem's end states (built and
    measured apart from the engine's kernel), keeps every limit
    and has the objective it reports (to 1e-6, as `test_warm_start`: two solves of the same interpolation), lower
    than the start's; it answers on most of them."""
    levelled = levelled_moving = 0
    limits = gen3.limits
    for seed in range(16):
        rng = np.random.default_rng(1200 + seed)
        path, _ = tool_path(gen3, rng, int(rng.integers(4, 40)))
        moving = {"start_state": {"velocity": (0.3 * limits.velocity * rng.uniform(-1, 1, 6)).tolist()}}
        problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)), **(moving if seed >= 12 else {}))
        start = heuristic_time_law(problem)
        if not start.within_limits:
            continue
        answer = levelled_intervals(problem, start.intervals)
        if answer is None:
            continue
        levelled += 1
        levelled_moving += not problem.at_rest
        intervals, ratios, objective = answer
        built = evaluate(problem, intervals)
        assert built.within_limits
        assert objective == pytest.approx(built.objective, rel=1e-6)
        for kind, ratio in ratios.items():
            assert ratio == pytest.approx(built.hull_ratio[kind], rel=1e-9, abs=1e-12), kind
        assert objective < start.objective
    assert levelled >= 7 and levelled_moving >= 1  # 9 of the 11 inside every limit, 2 of the 3 moving ones


def test_fast_mode_writes_its_answer_on_the_knots_asked_for(gen3: RobotProfile) -> None:
    """`knots_per_interval` with refine false: the same curve on that many spans per interval where the start
    keeps every limit; where it leaves a range, 1 refuses (no knot to bend it back) and 2 answers on 2 everywhere."""
    rng = np.random.default_rng(1201)
    path, _ = tool_path(gen3, rng, 12)
    problem = PlanProblem.create(gen3, path, 0.4)
    solver = SqpSolver()
    chosen = plan(problem, solver, refine=False)
    assert len(chosen.knots) == 12 + 2 * 5
    on_three = plan(problem, solver, refine=False, knots_per_interval=3)
    assert len(on_three.knots) == 3 * 11 + 1 + 2 * 5
    check_response(on_three.to_dict(), path, gen3, problem.jerk_weight)
    assert on_three.objective == pytest.approx(chosen.objective, rel=1e-9)
    np.testing.assert_allclose(on_three.waypoint_times, chosen.waypoint_times, rtol=1e-12)

    rng = np.random.default_rng(_SPLIT_SEEDS[0])
    path, _ = tool_path(gen3, rng, int(rng.integers(8, 30)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    with pytest.raises(InfeasibleProblem):
        plan(problem, solver, refine=False, knots_per_interval=1)
    on_two = plan(problem, solver, refine=False, knots_per_interval=2)
    assert len(on_two.knots) == 2 * (problem.n_waypoints - 1) + 1 + 2 * 5
    check_response(on_two.to_dict(), path, gen3, problem.jerk_weight)


def test_a_given_start_whose_split_stays_outside_falls_back_to_the_heuristic(gen3: RobotProfile) -> None:
    """Both starts leave a position range, the given one is chosen (the lower objective) and its split start does
    not come back inside: fast mode then answers from the heuristic's split (labelled so), as the SQP falls back
    to the heuristic's start. The perturbation (seed 2) was found by a sweep over split seeds and perturbations."""
    rng = np.random.default_rng(_SPLIT_SEEDS[0])
    path, _ = tool_path(gen3, rng, int(rng.integers(8, 30)))
    problem = PlanProblem.create(gen3, path, float(rng.uniform(0, 0.95)))
    solver = SqpSolver()
    optimum = plan(problem, solver)
    predicted = np.diff(optimum.waypoint_times) * np.exp(
        np.random.default_rng(2).uniform(-0.6, 0.6, problem.n_waypoints - 1)
    )
    (given,) = time_scaled_starts(problem, [predicted])
    assert not given.within_limits and given.objective < heuristic_time_law(problem).objective
    fast = plan(problem, solver, initial_intervals=predicted, warm_start="model", model_version="m", refine=False)
    check_response(fast.to_dict(), path, gen3, problem.jerk_weight)
    assert fast.warm_start == "heuristic" and fast.model_version is None
    assert len(fast.knots) - 2 * 5 > problem.n_waypoints


@pytest.mark.parametrize("seed", range(4))
def test_fast_mode_from_motion_takes_a_given_shape_and_is_never_worse(gen3: RobotProfile, seed: int) -> None:
    """From motion, a given interval shape (of the kind the model predicts for the path at rest: the rest-to-rest
    optimum, each interval off by up to ±25 %) is weighed against the heuristic's: the answer keeps every limit in
    the requested start state and is never worse than the heuristic's start."""
    rng = np.random.default_rng(1300 + seed)
    path, _ = tool_path(gen3, rng, int(rng.integers(6, 20)))
    weight = float(rng.uniform(0, 0.95))
    limits = gen3.limits
    state = {"velocity": (0.2 * limits.velocity * rng.uniform(-1, 1, 6)).tolist(),
             "acceleration": (0.2 * limits.acceleration * rng.uniform(-1, 1, 6)).tolist()}
    solver = SqpSolver()
    at_rest = plan(PlanProblem.create(gen3, path, weight), solver, knots_per_interval=1)
    predicted = np.diff(at_rest.waypoint_times) * np.exp(rng.uniform(-0.25, 0.25, len(path) - 1))
    moving = PlanProblem.create(gen3, path, weight, start_state=state)
    heuristic = heuristic_time_law(moving)
    fast = plan(moving, solver, initial_intervals=predicted, warm_start="model", model_version="m", refine=False)
    check_response(fast.to_dict(), path, gen3, weight, start_state=state)
    assert fast.warm_start == "model"  # measured: the given shape wins on these four paths
    if heuristic.within_limits:
        assert fast.objective <= heuristic.objective * (1 + 1e-9)
