"""Warm-start model inference per request when batched: `python bench/inference.py [--model DIR] [--batch 32]
[--lengths 6,12,24,48] [--threads 1] [--repeats 20] [--no-graph]`.

For each path length, `--batch` tool paths of that length (sampled as the dataset samples them) go through the
model in one batch. Prints the median over `--repeats` runs of the forward pass alone (featurisation included)
and of `ModelWarmStart.predict` (what the service's batcher calls: forward, time law, the position check of
every prediction), per batch and per request [ms]. Issue #3's target: ≤ 2 ms per 12-waypoint request at batch 32.
The model defaults to the store's DEFAULT version. At batch 1 the model's ONNX graph runs where it has one
(`--no-graph`: the torch module, to compare).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.learn.dataset import tool_path
from trajplan.runtime.model_store import SHIPPED_STORE, ModelWarmStart, load_model, resolve


def _median_ms(function: Callable[[], object], repeats: int) -> float:
    function()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, help="a model folder (default: the store's DEFAULT version)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lengths", default="6,12,24,48")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--no-graph", action="store_true", help="run the torch module even at batch 1")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    directory = args.model or resolve(SHIPPED_STORE, "kinova_gen3_6dof")
    loaded = load_model(directory)
    if args.no_graph:
        loaded = replace(loaded, graph=None)
    predictor = ModelWarmStart(loaded, max_batch=args.batch, threads=args.threads)
    profile = load_profile(predictor.robot)
    executor = "its ONNX graph" if args.batch == 1 and loaded.graph is not None else "torch"
    print(f"model {directory} ({predictor.loaded.config.architecture}) run by {executor}, batch {args.batch}, "
          f"{args.threads} thread(s), {platform.machine()} with {torch.get_num_threads()} torch threads in use")
    print("| I | forward ms / batch | forward ms / request | predict ms / batch | predict ms / request |")
    print("|---|---|---|---|---|")
    rng = np.random.default_rng(7)
    for n_waypoints in (int(x) for x in args.lengths.split(",")):
        problems: list[PlanProblem] = []
        while len(problems) < args.batch:
            path, _ = tool_path(profile, rng, n_waypoints)
            problems.append(PlanProblem.create(profile, path, float(rng.uniform(0.0, 0.95))))
        forward = _median_ms(lambda: predictor.forward(problems), args.repeats)  # noqa: B023
        predict = _median_ms(lambda: predictor.predict(problems), args.repeats)  # noqa: B023
        print(f"| {n_waypoints} | {forward:.1f} | {forward / args.batch:.2f} | {predict:.1f} | "
              f"{predict / args.batch:.2f} |", flush=True)


if __name__ == "__main__":
    main()
