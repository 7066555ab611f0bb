"""What the SQP's early stops save: `python bench/early_stop.py [--cases N] [--lengths 6,12,24,48] [--seed S]
[--stop final|stall|hessian|split|condense] [--kinds walk,tool] [--knots-per-interval M]`.

Plans every seeded case twice in this process, alternating which goes first. `--stop final` (the default): with
the final-step stop and with `final_step_tolerance=0` (the solve then ends only at a QP that predicts less than
`optimality_tolerance`, as before the early stop), neither stalling early (`stall_tolerance=None`). `--stop stall`:
with the default `SolverSettings` and with `stall_tolerance=None` (the slow phase runs to convergence).
`--stop hessian` (no stop: the same comparison for the sparse QP's Hessian): `reduced_hessian_up_to=400` (the
banded reduced Hessian) against the default (the span blocks clipped one by one); it acts from `condense_below`
spans on (tool paths of 200 waypoints, `--knots-per-interval 1` to compare one plan each). `--stop split` (no
stop either): the planner's pressed split (`plan(split_pressed=True)`, the default) against the one-span plans
(`split_pressed=False`); "ended sooner" then counts plans with fewer iterations. `--stop condense` (no stop
either): the default `condense_below` (200) against 100, its value up to session 14 (tool paths of 102–201
waypoints are where they differ). Prints, per
path kind and length, the median iterations, the median SQP and plan times [ms] of both, the total SQP time [ms]
(a stop that ends a few long solves shows there), how many solves ended sooner, and the relative objective
difference (early − full) / full. Cases are the
benchmark's (`bench/core_solve.py`): `walk` paths (`trajplan.core.paths.random_walk`) and `tool` paths (the
dataset's Cartesian tool paths), λ uniform in [0, 0.95]; a case either run answers `infeasible` is skipped. Process
time, so another process on the machine slows both runs alike.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from trajplan.core.paths import random_walk
from trajplan.core.planner import PlanResult, plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

# --stop: the "full" run's settings, the "early" run's, and whether the "full" run splits pressed plans (the
# "early" run always does, as the planner's default)
_COMPARISONS: dict[str, tuple[SolverSettings, SolverSettings, bool]] = {
    "final": (
        SolverSettings(final_step_tolerance=0.0, stall_tolerance=None), SolverSettings(stall_tolerance=None), True
    ),
    "stall": (SolverSettings(stall_tolerance=None), SolverSettings(), True),
    "hessian": (SolverSettings(), SolverSettings(reduced_hessian_up_to=400), True),
    "split": (SolverSettings(), SolverSettings(), False),
    "condense": (SolverSettings(condense_below=100), SolverSettings(), True),
}


def _timed(
    problem: PlanProblem, solver: SqpSolver, knots_per_interval: int | None, split_pressed: bool
) -> tuple[PlanResult, float]:
    began = time.process_time()
    result = plan(
        problem, solver, include_samples=False, knots_per_interval=knots_per_interval, split_pressed=split_pressed
    )
    return result, (time.process_time() - began) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--lengths", default="6,12,24,48")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stop", choices=tuple(_COMPARISONS), default="final")
    parser.add_argument("--kinds", default="walk,tool")
    parser.add_argument("--knots-per-interval", type=int, default=None, help="default: the planner's choice")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    full, early, full_splits = _COMPARISONS[args.stop]
    split = {"full": full_splits, "early": True}
    solvers = {"full": SqpSolver(full), "early": SqpSolver(early)}
    solvers["early"].warm_up()
    print(f"# --stop {args.stop}, {args.cases} cases per kind and length, seed {args.seed}, knots per interval "
          f"{args.knots_per_interval or 'auto'}; process time")
    print("| paths | I | iterations median, full → early | SQP median ms | plan median ms | SQP total ms "
          "| ended sooner | objective (early − full) / full: median, min, max |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in args.kinds.split(","):
        for n_waypoints in (int(x) for x in args.lengths.split(",")):
            rng = np.random.default_rng(args.seed * 1000 + n_waypoints)
            figures: dict[str, list[tuple[int, float, float, float]]] = {"full": [], "early": []}
            for case in range(args.cases):
                waypoints = random_walk(profile, n_waypoints, rng) if kind == "walk" else tool_path(
                    profile, rng, n_waypoints)[0]
                problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)))
                order = ("full", "early") if case % 2 else ("early", "full")
                try:
                    runs = {
                        name: _timed(problem, solvers[name], args.knots_per_interval, split[name]) for name in order
                    }
                except InfeasibleProblem:
                    continue
                for name, (result, plan_ms) in runs.items():
                    figures[name].append((result.iterations, result.timings_ms["sqp"], plan_ms, result.objective))
            converged, stopped = (np.array(figures[name]) for name in ("full", "early"))
            gap = (stopped[:, 3] - converged[:, 3]) / converged[:, 3]
            medians = [(np.median(converged[:, i]), np.median(stopped[:, i])) for i in range(3)]
            sooner = int(np.sum(stopped[:, 0] < converged[:, 0]))
            print(f"| {kind} | {n_waypoints} | {medians[0][0]:g} → {medians[0][1]:g} | "
                  f"{medians[1][0]:.2f} → {medians[1][1]:.2f} | {medians[2][0]:.2f} → {medians[2][1]:.2f} | "
                  f"{converged[:, 1].sum():.0f} → {stopped[:, 1].sum():.0f} | {sooner}/{len(gap)} | "
                  f"{np.median(gap):.1e}, {gap.min():.1e}, {gap.max():.1e} |", flush=True)


if __name__ == "__main__":
    main()
