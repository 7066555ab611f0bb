"""SQP solve times from the heuristic start: `python bench/core_solve.py [--cases N] [--lengths 12,48,200,1000]
[--paths tool|walk] [--knots-per-interval M] [--rounds R]`.

Prints, per path length, median and p90 of the SQP solve [ms] and of the whole plan [ms] (warm start, SQP, check),
iterations, how many cases converged, and the objective gain over the start. The engine builds nothing per path
length, so there is no build time to report.
Wall time in this process. With `--rounds R` every case is planned again in R − 1 more passes over them all, and
each case's fastest solve and plan count (the same plan each time): a single pass carries a shared machine's bursts
into the median. Seeded cases with λ uniform in [0, 0.95]: `tool` paths are sampled as the dataset
samples them (Cartesian tool paths in the Gen3's workspace, joints by IK); `walk` paths are the project's random
walk in joint space (`trajplan.core.paths.random_walk`: σ = 0.35 rad per joint and step, reflected at the limits).
"""

from __future__ import annotations

import argparse
import platform

import numpy as np
from trajplan.core.paths import random_walk
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_start
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path


def _path(profile: RobotProfile, n_waypoints: int, rng: np.random.Generator, kind: str) -> np.ndarray:
    if kind == "walk":
        return random_walk(profile, n_waypoints, rng)
    return tool_path(profile, rng, n_waypoints)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--lengths", default="12,48,200,1000")
    parser.add_argument("--knots-per-interval", type=int, default=None, help="default: the planner's choice")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paths", choices=("tool", "walk"), default="tool")
    parser.add_argument("--rounds", type=int, default=1, help="passes over the cases; each one's fastest counts")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    solver = SqpSolver()
    print(f"# {platform.machine()}, {args.paths} paths, {args.cases} cases per length, seed {args.seed}, "
          f"knots per interval: {args.knots_per_interval or 'auto (1, then 2 where it leaves a range)'}, "
          f"{args.rounds} round{'s: the fastest of each case' if args.rounds > 1 else ''}")
    print("| I | SQP median ms | SQP p90 ms | plan median ms | plan p90 ms | iterations median | converged"
          " | objective gain over start (median) |")
    print("|---|---|---|---|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(args.seed * 1000 + n_waypoints)
        sqp_ms, plan_ms, iterations, gains, converged, failed = [], [], [], [], 0, 0
        planned = []
        for _ in range(args.cases):
            waypoints = _path(profile, n_waypoints, rng, args.paths)
            problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)))
            initial = heuristic_start(problem)
            try:
                result = plan(problem, solver, knots_per_interval=args.knots_per_interval)
            except InfeasibleProblem:
                failed += 1
                continue
            planned.append(problem)
            sqp_ms.append(result.timings_ms["sqp"])
            plan_ms.append(result.timings_ms["total"])
            iterations.append(result.iterations)
            converged += result.status == "optimal"
            gains.append(1 - result.objective / initial.objective)
        for _ in range(args.rounds - 1):
            for case, problem in enumerate(planned):
                timings = plan(problem, solver, knots_per_interval=args.knots_per_interval).timings_ms
                sqp_ms[case] = min(sqp_ms[case], timings["sqp"])
                plan_ms[case] = min(plan_ms[case], timings["total"])
        if not sqp_ms:
            print(f"| {n_waypoints} | – | – | – | – | – | 0/{args.cases} ({failed} infeasible) | – |", flush=True)
            continue
        print(
            f"| {n_waypoints} | {np.median(sqp_ms):.2f} | {np.percentile(sqp_ms, 90):.1f} | "
            f"{np.median(plan_ms):.1f} | {np.percentile(plan_ms, 90):.1f} | {np.median(iterations):.0f} | "
            f"{converged}/{args.cases} ({failed} infeasible) | {100 * np.median(gains):.1f} % |",
            flush=True,
        )


if __name__ == "__main__":
    main()
