"""In-process planning: the core planner with one solver cache, in the calling thread. Used by the CLI, the
benchmark and each SQP worker process."""

from __future__ import annotations

import numpy as np

from trajplan.core.planner import PlanResult, plan
from trajplan.core.problem import PlanProblem
from trajplan.core.sqp import SolverCache


class LocalPlanner:
    """Plans validated problems in the calling thread; solvers are built on first use and kept."""

    def __init__(self, cache: SolverCache | None = None) -> None:
        self.cache = cache or SolverCache()

    def plan(
        self,
        problem: PlanProblem,
        *,
        refine: bool = True,
        sample_rate_hz: float | None = None,
        initial_intervals: np.ndarray | None = None,
        warm_start: str = "heuristic",
        model_version: str | None = None,
        inference_ms: float = 0.0,
    ) -> PlanResult:
        return plan(
            problem,
            self.cache,
            initial_intervals=initial_intervals,
            warm_start=warm_start,
            model_version=model_version,
            refine=refine,
            sample_rate_hz=sample_rate_hz,
            inference_ms=inference_ms,
        )
