"""Long smooth paths: `python bench/long_path.py [--lengths 200,1000] [--deadline-s 2]`.

Every joint follows a sine over the path (the service tests' `long_request`), jerk_weight 0.5, heuristic start.
Prints the plan time to convergence (or the iteration cap), then again with a deadline, and the objective's gain
over the start.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import heuristic_start


def smooth_path(n_waypoints: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n_waypoints)
    return np.stack([0.8 * np.sin(2 * np.pi * (t + 0.1 * k)) for k in range(6)], axis=1).round(6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--lengths", default="200,1000")
    parser.add_argument("--deadline-s", type=float, default=2.0)
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        problem = PlanProblem.create(profile, smooth_path(n_waypoints), 0.5)
        start = heuristic_start(problem)
        for deadline_s in (None, args.deadline_s):
            began = time.perf_counter()
            deadline = None if deadline_s is None else time.monotonic() + deadline_s
            result = plan(problem, SqpSolver(), deadline=deadline)
            seconds = time.perf_counter() - began
            gain = 100 * (1 - result.objective / start.objective)
            label = "no deadline" if deadline_s is None else f"{deadline_s:g} s deadline"
            print(f"I = {n_waypoints}, {label}: {seconds:.2f} s, {result.iterations} iterations, {result.status} "
                  f"({result.solver_status}), objective {gain:.1f} % below the start", flush=True)


if __name__ == "__main__":
    main()
