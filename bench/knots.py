"""What more knots per waypoint interval buy: `python bench/knots.py [--cases 10] [--counts 1,2,4,8,16]`.

1. Rest-to-rest moves of one joint (2 waypoints, jerk_weight 0) against ruckig's jerk-limited time optimum with
   the same velocity, acceleration and jerk limits: duration ratio per knots_per_interval.
2. Tool paths (sampled as the dataset samples them), jerk_weight uniform in [0, 0.95]: median objective relative
   to one knot per interval, and median plan time, per knots_per_interval.
"""

from __future__ import annotations

import argparse

import numpy as np
import ruckig
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InfeasibleProblem
from trajplan.learn.dataset import tool_path


def ruckig_duration(profile: RobotProfile, joint: int, distance: float) -> float:
    """ruckig's time-optimal rest-to-rest duration [s] of one joint moving `distance` rad."""
    otg = ruckig.Ruckig(1)
    state = ruckig.InputParameter(1)
    state.current_position, state.target_position = [0.0], [distance]
    state.max_velocity = [float(profile.limits.velocity[joint])]
    state.max_acceleration = [float(profile.limits.acceleration[joint])]
    state.max_jerk = [float(profile.limits.jerk[joint])]
    trajectory = ruckig.Trajectory(1)
    otg.calculate(state, trajectory)
    return float(trajectory.duration)


def rest_to_rest(profile: RobotProfile, solver: SqpSolver, counts: list[int]) -> None:
    print("| move [rad] | ruckig s | " + " | ".join(f"m = {m}" for m in counts) + " |")
    print("|---|---|" + "---|" * len(counts))
    for distance in (0.3, 1.0, 3.0):
        waypoints = np.zeros((2, profile.dof))
        waypoints[1, 0] = distance
        problem = PlanProblem.create(profile, waypoints, 0.0)
        optimum = ruckig_duration(profile, 0, distance)
        ratios = [plan(problem, solver, knots_per_interval=m).duration / optimum for m in counts]
        print(f"| {distance} | {optimum:.3f} | " + " | ".join(f"{r:.3f}×" for r in ratios) + " |", flush=True)


def tool_paths(profile: RobotProfile, solver: SqpSolver, counts: list[int], cases: int, length: int) -> None:
    rng = np.random.default_rng(length)
    objectives: dict[int, list[float]] = {m: [] for m in counts}
    times: dict[int, list[float]] = {m: [] for m in counts}
    while len(objectives[counts[0]]) < cases:
        waypoints, _ = tool_path(profile, rng, length)
        problem = PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95)))
        try:
            results = {m: plan(problem, solver, knots_per_interval=m) for m in counts}
        except InfeasibleProblem:
            continue
        for m, result in results.items():
            objectives[m].append(result.objective / results[counts[0]].objective)
            times[m].append(result.timings_ms["total"])
    print(f"| I = {length}, m | objective / m = {counts[0]} (median, best) | plan ms (median) |")
    print("|---|---|---|")
    for m in counts:
        ratio = np.array(objectives[m])
        print(f"| {m} | {np.median(ratio):.4f} ({ratio.min():.4f}) | {np.median(times[m]):.1f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--counts", default="1,2,4,8,16")
    parser.add_argument("--lengths", default="12,48")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    solver = SqpSolver()
    counts = [int(x) for x in args.counts.split(",")]
    rest_to_rest(profile, solver, counts)
    for length in (int(x) for x in args.lengths.split(",")):
        tool_paths(profile, solver, [m for m in counts if m <= 4], args.cases, length)


if __name__ == "__main__":
    main()
