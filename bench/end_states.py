"""What moving ends cost: `python bench/end_states.py [--cases 10] [--lengths 12,48] [--share 0.3]`.

In one process, per seeded tool path: plan it at rest, then with a start and an end state drawn within `share` of
the velocity and acceleration limits (kept only when the path's first and last waypoints allow them). Prints
median planning times, their ratio, iterations and how many of each planned (heuristic start + SQP).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.errors import InvalidRequest, TrajplanError
from trajplan.learn.dataset import tool_path


def _state(rng: np.random.Generator, profile: RobotProfile, share: float) -> dict[str, list[float]]:
    limits = profile.limits
    return {
        "velocity": (rng.uniform(-share, share, profile.dof) * limits.velocity).tolist(),
        "acceleration": (rng.uniform(-share, share, profile.dof) * limits.acceleration).tolist(),
    }


def _timed(problem: PlanProblem, solver: SqpSolver) -> tuple[float, int] | None:
    """Planning milliseconds and SQP iterations, None when the plan failed."""
    begin = time.perf_counter()
    try:
        result = plan(problem, solver)
    except TrajplanError:
        return None
    return (time.perf_counter() - begin) * 1e3, result.iterations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--lengths", default="12,48")
    parser.add_argument("--share", type=float, default=0.3, help="states within this share of the limits")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    solver = SqpSolver()
    print("| I | rest median ms | moving ends median ms | ratio | iterations rest / moving | planned rest / moving |")
    print("|---|---|---|---|---|---|")
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        rng = np.random.default_rng(200 + n_waypoints)
        rest, moving = [], []
        drawn = 0
        while drawn < args.cases:
            path, _ = tool_path(profile, rng, n_waypoints)
            weight = float(rng.uniform(0, 0.95))
            try:
                states = {name: _state(rng, profile, args.share) for name in ("start_state", "end_state")}
                moving_problem = PlanProblem.create(profile, path, weight, **states)
            except InvalidRequest:
                continue  # a drawn state the path's ends cannot take (e.g. too fast near a limit)
            drawn += 1
            rest.append(_timed(PlanProblem.create(profile, path, weight), solver))
            moving.append(_timed(moving_problem, solver))
        ok_rest = [r for r in rest if r is not None]
        ok_moving = [m for m in moving if m is not None]
        rest_ms = float(np.median([r[0] for r in ok_rest]))
        moving_ms = float(np.median([m[0] for m in ok_moving]))
        print(
            f"| {n_waypoints} | {rest_ms:.1f} | {moving_ms:.1f} | {moving_ms / rest_ms:.2f} | "
            f"{np.median([r[1] for r in ok_rest]):.0f} / {np.median([m[1] for m in ok_moving]):.0f} | "
            f"{len(ok_rest)}/{args.cases} / {len(ok_moving)}/{args.cases} |"
        )


if __name__ == "__main__":
    main()
