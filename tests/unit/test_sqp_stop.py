"""The SQP's early stops. `SolverSettings.final_step_tolerance`: a full step in the fast phase ends the solve at or
next to the iterate where the next QP would have confirmed convergence, so it saves that QP and changes a plan's
objective by a few 1e-5 at most; a slow phase (each step gaining about what the last one did) is not mistaken for
it. `SolverSettings.stall_tolerance`: from the 10th iteration, a slow phase that gains little over five steps is
stopped ("stalled", the plan "feasible"), a few 1e-4 of the objective short of full convergence; a fast phase, or a
pause of a few small steps in one, is not. The plans are the one-span ones (`split_pressed=False`): the pressed
split's second solve, from an optimum, is a slow phase of its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from trajplan.core.paths import random_walk
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.learn.dataset import tool_path, unpack

ROOT = Path(__file__).resolve().parents[2]

NEVER_EARLY = SqpSolver(SolverSettings(final_step_tolerance=0.0, stall_tolerance=None))
NO_STALL = SqpSolver(SolverSettings(stall_tolerance=None))
DEFAULT = SqpSolver()


def _walks(profile: RobotProfile, n_waypoints: int, count: int, seed: int) -> list[PlanProblem]:
    rng = np.random.default_rng(seed)
    problems = []
    for _ in range(count):
        waypoints = random_walk(profile, n_waypoints, rng)
        problems.append(PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95))))
    return problems


@pytest.mark.parametrize("n_waypoints", [6, 12, 24])
def test_the_early_stop_ends_next_to_where_the_next_qp_would_have(gen3: RobotProfile, n_waypoints: int) -> None:
    saved = 0
    for problem in _walks(gen3, n_waypoints, 10, seed=n_waypoints + 7):
        confirmed = plan(problem, NEVER_EARLY, include_samples=False, split_pressed=False)
        early = plan(problem, NO_STALL, include_samples=False, split_pressed=False)
        assert early.objective == pytest.approx(confirmed.objective, rel=5e-5)
        assert early.solver_status == confirmed.solver_status
        # a fast phase: the stall stop changes nothing
        default = plan(problem, DEFAULT, include_samples=False, split_pressed=False)
        assert (default.iterations, default.objective) == (early.iterations, early.objective)
        assert early.iterations <= confirmed.iterations
        saved += confirmed.iterations - early.iterations
    assert saved >= 5  # about one QP per plan (measured: the median iterations fall by one at 6–48 waypoints)


def _seeded_tool_path(gen3: RobotProfile, seed: int, draws: int, jerk_weight: float) -> PlanProblem:
    """The `draws`-th 24-waypoint tool path and jerk weight drawn from `seed` (as `bench/core_solve.py` draws
    them), checked against the `jerk_weight` it is known by."""
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        waypoints = tool_path(gen3, rng, 24)[0]
        weight = float(rng.uniform(0, 0.95))
    problem = PlanProblem.create(gen3, waypoints, weight)
    assert problem.jerk_weight == pytest.approx(jerk_weight, abs=1e-4)
    return problem


def _slow_path(gen3: RobotProfile) -> PlanProblem:
    """A 24-waypoint tool path (λ = 0.60) that converges slowly, along its limits (60 iterations, measured at
    session 8; the walk that showed it before, seed 31, converges in 8 since the dense QP stopped cycling)."""
    return _seeded_tool_path(gen3, 224, 9, 0.6033)


def test_a_slow_phase_is_not_stopped_early(gen3: RobotProfile) -> None:
    problem = _slow_path(gen3)
    confirmed = plan(problem, NEVER_EARLY, include_samples=False, split_pressed=False)
    early = plan(problem, NO_STALL, include_samples=False, split_pressed=False)
    assert confirmed.iterations > 30
    assert early.objective == pytest.approx(confirmed.objective, rel=5e-5)


def test_a_slow_phase_that_gains_little_stalls(gen3: RobotProfile) -> None:
    """A 24-waypoint tool path at λ = 0.05, near time-optimal (seeded as `bench/core_solve.py` samples): 61
    iterations to full convergence, the last tens of them each gaining a few 1e-5; the stall stop ends it after
    about half, a few 1e-4 of the objective short (measured: 30 iterations, +0.038 %)."""
    problem = _seeded_tool_path(gen3, 924, 46, 0.0521)
    # its retry on 2 spans in 8 intervals has free knot positions: measured in the sparse QP, where it converges
    # (condensed since session 14, it reaches the iteration cap 0.017 % above that optimum, in a third of the time)
    sparse = {"condense_free_below": 64}
    no_stall, default = SqpSolver(SolverSettings(stall_tolerance=None, **sparse)), SqpSolver(SolverSettings(**sparse))
    converged = plan(problem, no_stall, include_samples=False, split_pressed=False)
    stalled = plan(problem, default, include_samples=False, split_pressed=False)
    assert converged.status == "optimal" and converged.iterations > 40
    assert stalled.solver_status == "stalled" and stalled.status == "feasible"
    assert stalled.iterations < 0.75 * converged.iterations
    assert converged.objective <= stalled.objective <= converged.objective * (1 + 1e-3)


def test_a_pause_in_a_fast_phase_is_no_stall(gen3: RobotProfile) -> None:
    """A 55-waypoint tool path of `data/gen3_v2` (index 3691, λ = 0.28) gains little for three steps around its
    10th iteration and then reaches its optimum at the 17th: a stall judged over three steps stopped it at the
    12th, 0.24 % above the dataset's optimum; over `_SLOW_STALL_ITERATIONS` it converges."""
    shard = ROOT / "data" / "gen3_v2" / "shards" / "shard_00073.npz"
    with np.load(shard) as arrays:
        (trajectory,) = [t for t in unpack(dict(arrays)) if t.index == 3691]
    result = plan(trajectory.problem(gen3), DEFAULT, include_samples=False, split_pressed=False)
    assert trajectory.n_waypoints == 55
    assert result.objective <= trajectory.objective * (1 + 1e-3)
