"""Fast mode (`refine: false`) against the refined optimum: `python bench/fast_mode.py [--cases 20]
[--lengths 12,24,48] [--model DIR] [--start-share 0.3]`.

In one process, per seeded tool path: the fast answer (the better of the shipped model's time-scaled start, its
blends and the heuristic's, levelled; where that leaves a position range, its split onto 2 spans in the intervals
that left it; batch-1 inference timed and included) and the refined plan from the heuristic start. Prints the
median time of the fast answer, the median and p90 of its objective gap to the refined plan, how often the model's
start won, how many fast answers kept every limit (the others are `infeasible`: only the SQP finds them) and how
many of those are split starts; then the same figures over the one-span answers alone (the paths whose start keeps
the position ranges, where earlier code answered too). With `--start-share`, every path starts moving (velocity and
acceleration drawn within that share of the limits); the model's shape, predicted for the path at rest, is weighed
against the heuristic's, as the service does in fast mode.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InfeasibleProblem, InvalidRequest
from trajplan.learn.dataset import tool_path
from trajplan.runtime.model_store import SHIPPED_STORE, load_predictor


def _start_state(rng: np.random.Generator, profile: RobotProfile, share: float) -> dict[str, dict[str, list[float]]]:
    """A start state within `share` of the velocity and acceleration limits; none (at rest) for 0."""
    if share == 0.0:
        return {}
    limits = profile.limits
    return {"start_state": {"velocity": (rng.uniform(-share, share, profile.dof) * limits.velocity).tolist(),
                            "acceleration": (rng.uniform(-share, share, profile.dof) * limits.acceleration).tolist()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--lengths", default="12,24,48")
    parser.add_argument("--model", type=Path, default=SHIPPED_STORE,
                        help="a model folder or a store (default: the shipped store's DEFAULT version)")
    parser.add_argument("--start-share", type=float, default=0.0,
                        help="start moving, within this share of the limits (0: at rest)")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    predictor = load_predictor(args.model)
    solver = SqpSolver()
    print(f"# model {predictor.version}")
    print("| I | fast median ms (inference included) | gap median | gap p90 | model start won | answered | split "
          "| one span: median ms | gap median | gap p90 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(700 + n_waypoints)
        times, gaps, model_won, on_one_span = [], [], 0, []
        for _ in range(args.cases):
            path, _ = tool_path(profile, rng, n_waypoints)
            weight = float(rng.uniform(0, 0.95))
            try:
                problem = PlanProblem.create(profile, path, weight, **_start_state(rng, profile, args.start_share))
            except InvalidRequest:  # a drawn state the path's start cannot take (too fast near a limit)
                continue
            refined = plan(problem, solver)
            began = time.perf_counter()
            (intervals,) = predictor.predict([problem])
            try:
                fast = plan(problem, solver, initial_intervals=intervals, warm_start="model", refine=False)
            except InfeasibleProblem:
                continue
            times.append(time.perf_counter() - began)
            gaps.append(fast.objective / refined.objective - 1)
            model_won += fast.warm_start == "model"
            on_one_span.append(len(fast.knots) - 2 * 5 == n_waypoints)  # no knot between the waypoints
        one = np.array(on_one_span)
        one_times, one_gaps = np.array(times)[one], np.array(gaps)[one]
        print(f"| {n_waypoints} | {1e3 * np.median(times):.1f} | {100 * np.median(gaps):.2f} % | "
              f"{100 * np.percentile(gaps, 90):.2f} % | {model_won}/{len(gaps)} | {len(gaps)}/{args.cases} | "
              f"{int((~one).sum())} | {1e3 * np.median(one_times):.1f} | {100 * np.median(one_gaps):.2f} % | "
              f"{100 * np.percentile(one_gaps, 90):.2f} % |", flush=True)


if __name__ == "__main__":
    main()
