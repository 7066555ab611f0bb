"""Seeded paths shared by the engine tests."""

from __future__ import annotations

import numpy as np
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import RobotProfile
from trajplan.learn.dataset import tool_path


def bench_tool_paths(profile: RobotProfile, n_waypoints: int, count: int) -> list[PlanProblem]:
    """`bench/core_solve.py`'s first `count` tool paths of `n_waypoints` and their jerk weights (seed 0)."""
    rng = np.random.default_rng(n_waypoints)
    problems = []
    for _ in range(count):
        waypoints = tool_path(profile, rng, n_waypoints)[0]
        problems.append(PlanProblem.create(profile, waypoints, float(rng.uniform(0, 0.95))))
    return problems
