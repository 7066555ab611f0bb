"""The shipped model's start against the heuristic start: `python bench/model_start.py [--cases 15]
[--lengths 12,24,48] [--model DIR]`.

In one process, per seeded tool path: plan from the heuristic start, then from the model's prediction (batch-1
inference timed and included). Prints median total times, the speed-up, iterations and the objective difference.
This is the measurement behind `warm_start: "auto"`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.learn.dataset import tool_path
from trajplan.runtime.model_store import SHIPPED_STORE, load_predictor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=15)
    parser.add_argument("--lengths", default="12,24,48")
    parser.add_argument("--model", type=Path, default=SHIPPED_STORE,
                        help="a model folder or a store (default: the shipped store's DEFAULT version)")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    predictor = load_predictor(args.model)
    solver = SqpSolver()
    print(f"# model {predictor.version}")
    print("| I | heuristic total ms | model total ms (inference included) | speed-up | iterations h / m "
          "| objective m/h − 1 |")
    print("|---|---|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(100 + n_waypoints)
        rows = []
        for _ in range(args.cases):
            path, _ = tool_path(profile, rng, n_waypoints)
            problem = PlanProblem.create(profile, path, float(rng.uniform(0, 0.95)))
            began = time.perf_counter()
            heuristic = plan(problem, solver)
            heuristic_s = time.perf_counter() - began
            began = time.perf_counter()
            (intervals,) = predictor.predict([problem])
            model = plan(problem, solver, initial_intervals=intervals, warm_start="model")
            model_s = time.perf_counter() - began
            rows.append((heuristic_s, model_s, heuristic.iterations, model.iterations,
                         model.objective / heuristic.objective - 1))
        a = np.array(rows)
        print(f"| {n_waypoints} | {1e3 * np.median(a[:, 0]):.1f} | {1e3 * np.median(a[:, 1]):.1f} | "
              f"{np.median(a[:, 0] / a[:, 1]):.2f}× | {np.median(a[:, 2]):.0f} / {np.median(a[:, 3]):.0f} | "
              f"{100 * np.median(a[:, 4]):+.3f} % |", flush=True)


if __name__ == "__main__":
    main()
