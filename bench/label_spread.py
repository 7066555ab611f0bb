"""How sharp is the label a model learns? `python bench/label_spread.py [--cases 20] [--lengths 12,24,48]`.

A dataset's label is the best of the plans from the heuristic start and perturbed copies of it
(`dataset.ground_truth`). If optima reached from different starts differed in shape while their objectives agreed,
no model could be scored below that spread. Per seeded tool path (sampled as the dataset samples them; λ uniform
in [0, 0.95)), this plans from the heuristic start and from `--starts` − 1 copies perturbed as the generator
perturbs them (intervals × exp(0.35·N(0, 1))), with the dataset's solver settings and no pressed split, and
compares every other converged plan within 0.1 % of the best objective with the best one: the shape error
std(log(intervals / best intervals)), as `trajplan.learn evaluate` scores a model.
"""

from __future__ import annotations

import argparse

import numpy as np
from trajplan.core.planner import PlanStatus, plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_time_law
from trajplan.errors import TrajplanError
from trajplan.learn.dataset import GenerationSettings, ground_truth_solver, tool_path

CLOSE = 1e-3  # plans within this of the best objective (relative) count as the same optimum


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--lengths", default="12,24,48")
    parser.add_argument("--starts", type=int, default=5)
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    solver = SqpSolver(SolverSettings(**ground_truth_solver()))
    sigma = GenerationSettings().perturb_sigma
    print("| I | paths | plans within 0.1 % of the best | their shape error to the best: median, p90, max |")
    print("|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(5000 + n_waypoints)
        errors, compared, paths = [], 0, 0
        for _ in range(args.cases):
            waypoints, _ = tool_path(profile, rng, n_waypoints)
            problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)))
            heuristic = heuristic_time_law(problem).intervals
            optima = []
            for number in range(args.starts):
                start = None if number == 0 else heuristic * np.exp(sigma * rng.normal(size=heuristic.shape))
                try:
                    result = plan(problem, solver, initial_intervals=start, split_pressed=False)
                except TrajplanError:
                    continue
                if result.status == PlanStatus.OPTIMAL:
                    optima.append((result.objective, np.diff(result.waypoint_times)))
            if len(optima) < 2:
                continue
            paths += 1
            optima.sort(key=lambda optimum: optimum[0])
            best_objective, best = optima[0]
            compared += len(optima) - 1
            errors += [float(np.std(np.log(intervals / best))) for objective, intervals in optima[1:]
                       if objective <= best_objective * (1 + CLOSE)]
        if not errors:
            print(f"| {n_waypoints} | {paths} | 0 of {compared} | – |", flush=True)
            continue
        print(f"| {n_waypoints} | {paths} | {len(errors)} of {compared} | {np.median(errors):.4f}, "
              f"{np.percentile(errors, 90):.4f}, {max(errors):.4f} |", flush=True)


if __name__ == "__main__":
    main()
