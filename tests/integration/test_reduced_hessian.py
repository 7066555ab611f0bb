"""The sparse QP's banded reduced Hessian (`SolverSettings.reduced_hessian_up_to`, `sqp._banded_reduced_hessian`):
the condensed system's exact reduced Hessian, eigen-clipped as a whole and cut to a band whose dropped entries go
to the diagonal, is convex and no smaller than the clipped one; in the sparse QP it keeps the curvature that
clipping each span's block alone loses, so long paths converge in fewer iterations to the same optimum."""

from __future__ import annotations

import numpy as np
import pytest
from seeded_paths import bench_tool_paths
from trajplan.core import condensed_qp, sqp
from trajplan.core.planner import plan
from trajplan.core.robot import RobotProfile
from trajplan.core.spline import times_from_intervals
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_time_law

from tests.evaluator import check_response

SPARSE = {"condense_below": 0, "condense_free_below": 0}


@pytest.mark.parametrize("case", range(3))
def test_the_banded_hessian_is_convex_and_bounds_the_clipped_one(gen3: RobotProfile, case: int) -> None:
    problem = bench_tool_paths(gen3, 40, 3)[case]
    scaling = sqp._Scaling(problem)
    layout = sqp._Layout.create(problem.dof, np.ones(problem.n_waypoints - 1, dtype=np.int64))
    spans = np.diff(times_from_intervals(heuristic_time_law(problem).intervals))
    current = sqp._project(scaling, spans, np.array(problem.waypoints, dtype=float))
    system = sqp._CondensedSystem.create(scaling, layout, current, None)
    banded = sqp._banded_reduced_hessian(layout, system, layout.n_vars).toarray()
    banded = banded + np.triu(banded, 1).T
    columns = layout.u_columns
    on_u = banded[np.ix_(columns, columns)] - 1e-9 * np.eye(columns.size)
    clipped = condensed_qp.clipped(system.hessian, sqp._CLIP_FLOOR)
    scale = np.abs(clipped).max()
    assert np.abs(np.delete(np.delete(banded, columns, 0), columns, 1)).max() <= 1e-9  # knot states: no curvature
    assert np.linalg.eigvalsh(on_u).min() >= -1e-9 * scale
    assert np.linalg.eigvalsh(on_u - clipped).min() >= -1e-9 * scale
    far = np.abs(np.subtract.outer(np.arange(columns.size), np.arange(columns.size))) > sqp._REDUCED_BAND
    assert np.all(on_u[far] == 0.0)
    assert np.abs(clipped[far]).max() > 0.0  # there was something to cut


def test_the_reduced_hessian_takes_fewer_iterations_to_the_same_optimum(gen3: RobotProfile) -> None:
    """Six 40-waypoint tool paths in the sparse QP (measured: 99 → 56 iterations in all; one path 60 → 15)."""
    per_block = SqpSolver(SolverSettings(**SPARSE))
    reduced = SqpSolver(SolverSettings(reduced_hessian_up_to=400, **SPARSE))
    iterations = {"per_block": 0, "reduced": 0}
    for problem in bench_tool_paths(gen3, 40, 6):
        before = plan(problem, per_block, include_samples=False, knots_per_interval=1)
        after = plan(problem, reduced, include_samples=False, knots_per_interval=1)
        assert after.objective <= before.objective * (1 + 1e-5)
        check_response(after.to_dict(), problem.waypoints, gen3, problem.jerk_weight)
        iterations["per_block"] += before.iterations
        iterations["reduced"] += after.iterations
    assert iterations["reduced"] <= 0.75 * iterations["per_block"], iterations
