"""`trajplan bench`: every method on the same held-out cases, judged by one evaluator; results, report, plots.

Cases are tool paths sampled as the dataset samples them (`learn.dataset.sample_path`, Cartesian waypoints in
the Gen3's workspace, joint values by the chosen robot's IK, so each robot gets the points it reaches) from a
seed the training data never used, with λ uniform in [0, 0.95) and the profile's limits. Planning time is the
wall time of one method on one case in this process, after each method's one-time set-up (model loading), which
is not counted.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from trajplan.bench import peers
from trajplan.bench.judge import Trajectory, judge
from trajplan.bench.records import Case, Row
from trajplan.bench.report import plot_all, write_report
from trajplan.core.planner import PlanResult, plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT, RobotProfile, load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.core.warm_start import IntervalPredictor
from trajplan.learn.dataset import tool_path

METHODS = ("sqp", "transformer+sqp", "transformer", "lstm+sqp", "nsga2", "iptp", "totg", "toppra", "ruckig")
LEARNED = {"transformer+sqp", "transformer", "lstm+sqp"}
PEERS: dict[str, Callable[[PlanProblem], Trajectory]] = {
    "nsga2": peers.nsga2_plan,
    "iptp": peers.iptp,
    "totg": peers.totg,
    "toppra": peers.toppra_plan,
    "ruckig": peers.ruckig_plan,
}
CASE_SEED = 20_261_213  # never used by dataset generation (whose seeds are small integers)


def make_cases(profile: RobotProfile, length: int, count: int, seed: int = CASE_SEED) -> list[Case]:
    """`count` held-out cases of `length` waypoints, the same for every method."""
    rng = np.random.default_rng([seed, length])
    cases: list[Case] = []
    while len(cases) < count:
        path, motion = tool_path(profile, rng, length)
        cases.append(Case(path, float(rng.uniform(0.0, 0.95)), motion))
    return cases


def _spline(result: PlanResult) -> Trajectory:
    return peers.spline_trajectory(BSpline(result.knots, result.coefficients, 5))


class Methods:
    """Holds each method's one-time resources and plans one problem: name → (trajectory, detail)."""

    def __init__(self, predictors: dict[str, IntervalPredictor]) -> None:
        self.cache = SqpSolver()
        self.predictors = predictors

    def available(self) -> list[str]:
        needs = {"transformer+sqp": "transformer", "transformer": "transformer", "lstm+sqp": "lstm"}
        return [m for m in METHODS if m not in LEARNED or needs[m] in self.predictors]

    def run(self, method: str, problem: PlanProblem) -> tuple[Trajectory, str]:
        if method == "sqp":
            result = plan(problem, self.cache)
            return _spline(result), f"{result.status}, {result.iterations} it"
        if method in LEARNED:
            name = "lstm" if method == "lstm+sqp" else "transformer"
            start = time.perf_counter()
            intervals = self.predictors[name].predict([problem])[0]
            inference_ms = (time.perf_counter() - start) * 1e3
            result = plan(
                problem, self.cache, initial_intervals=intervals, warm_start="model",
                refine=method != "transformer", inference_ms=inference_ms,
            )
            return _spline(result), f"{result.status}, {result.iterations} it, start {result.warm_start}"
        return PEERS[method](problem), ""


def run_benchmark(
    lengths: list[int], cases: int, out: Path, predictors: dict[str, IntervalPredictor] | None = None,
    methods: list[str] | None = None, progress: Callable[[str], None] | None = None, robot: str = DEFAULT_ROBOT,
) -> list[Row]:
    """Run on the profile `robot` (UnknownRobot for another name), write DIR/results.json, DIR/report.md and the
    PNG plots; return the rows. The learned methods run only where `predictors` holds a model for `robot`."""
    profile = load_profile(robot)
    predictors = {name: p for name, p in (predictors or {}).items() if p.robot == robot}
    runner = Methods(predictors)
    chosen = [m for m in (methods or METHODS) if m in runner.available()]
    skipped = [m for m in (methods or METHODS) if m not in chosen]
    out.mkdir(parents=True, exist_ok=True)
    rows: list[Row] = []
    samples: dict[str, Trajectory] = {}
    sample_case: Case | None = None
    for length in lengths:
        for index, case in enumerate(make_cases(profile, length, cases)):
            problem = PlanProblem.create(profile, case.waypoints, case.jerk_weight)
            for method in chosen:
                start = time.perf_counter()
                try:
                    trajectory, detail = runner.run(method, problem)
                except Exception as error:  # a peer that fails on a case is a result, recorded as such
                    rows.append(Row(method, length, index, (time.perf_counter() - start) * 1e3, float("nan"),
                                    float("nan"), float("nan"), False, {}, case.jerk_weight, float("nan"),
                                    f"failed: {error}"))
                    continue
                elapsed = (time.perf_counter() - start) * 1e3
                verdict = judge(trajectory, case.waypoints, problem.limits, case.jerk_weight)
                rows.append(Row(method, length, index, elapsed, verdict.objective, verdict.duration, verdict.jerk,
                                verdict.feasible, verdict.max_limit_ratio, case.jerk_weight,
                                verdict.waypoint_deviation, detail))
                if length == lengths[0] and index == 0:
                    samples[method] = trajectory
                    sample_case = case
            if progress:
                progress(f"{length} waypoints: case {index + 1}/{cases}")
    (out / "results.json").write_text(json.dumps([asdict(r) for r in rows], indent=1))
    write_report(rows, out / "report.md", lengths=lengths, cases=cases, skipped=skipped,
                 environment=_environment(), robot=robot)
    if sample_case is not None:
        plot_all(rows, out, samples, sample_case, profile)
    return rows


def load_predictors(store: Path, robot: str = DEFAULT_ROBOT) -> dict[str, IntervalPredictor]:
    """The learned warm starts found in the model store: "transformer" (the default version) and "lstm"."""
    from trajplan.errors import ModelError
    from trajplan.runtime.model_store import DEFAULT_POINTER, LSTM_POINTER, ModelWarmStart

    predictors: dict[str, IntervalPredictor] = {}
    for name, pointer in (("transformer", DEFAULT_POINTER), ("lstm", LSTM_POINTER)):
        try:
            predictors[name] = ModelWarmStart.from_store(store, robot, pointer=pointer)
        except ModelError as error:
            print(f"trajplan bench: no {name} warm start: {error}", file=sys.stderr)
    return predictors


def _environment() -> dict[str, Any]:
    import os

    return {"machine": platform.machine(), "processor": platform.processor(), "cpus": os.cpu_count(),
            "python": platform.python_version()}
