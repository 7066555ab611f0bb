"""How much can a learned warm start speed up the SQP? `python bench/warm_start_oracle.py [--cases 10]`.

For tool paths (sampled as the dataset samples them), plans each case from the heuristic start, then again from
the optimum it found with every interval perturbed by exp(σ·N(0, 1)) (σ = 0: the optimum itself), as a model
with that shape error would start it (the planner time-scales any start optimally, so only shape error counts).
Prints the median total planning time, iterations, speed-up over the heuristic start and objective gap.
"""

from __future__ import annotations

import argparse

import numpy as np
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path

SIGMAS = (0.0, 0.05, 0.1, 0.2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--lengths", default="12,24,48")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    cache = SqpSolver()
    refiner = cache
    print("| I | start | total ms (median) | iterations (median) | speed-up over heuristic | objective gap |")
    print("|---|---|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(11 + n_waypoints)
        heuristic: list[tuple[float, int, float]] = []
        perturbed: dict[float, list[tuple[float, int, float]]] = {s: [] for s in SIGMAS}
        while len(heuristic) < args.cases:
            waypoints, _ = tool_path(profile, rng, n_waypoints)
            problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)))
            try:
                base = plan(problem, cache)
            except InfeasibleProblem:
                continue
            heuristic.append((base.timings_ms["total"], base.iterations, base.objective))
            optimum = np.diff(base.waypoint_times)
            for sigma in SIGMAS:
                start = optimum * np.exp(sigma * rng.normal(size=optimum.shape))
                result = plan(problem, refiner, initial_intervals=start, warm_start="model")
                perturbed[sigma].append((result.timings_ms["total"], result.iterations, result.objective))
        h = np.array(heuristic)
        print(f"| {n_waypoints} | heuristic | {np.median(h[:, 0]):.1f} | {np.median(h[:, 1]):.0f} | 1 | 0 |")
        for sigma, rows in perturbed.items():
            a = np.array(rows)
            print(f"| {n_waypoints} | optimum, σ = {sigma} | {np.median(a[:, 0]):.1f} | {np.median(a[:, 1]):.0f} | "
                  f"{np.median(h[:, 0] / a[:, 0]):.2f}× | {100 * np.median(a[:, 2] / h[:, 2] - 1):+.3f} % |",
                  flush=True)


if __name__ == "__main__":
    main()
