"""A Pareto front from trajplan against NSGA-II's on the same path: `python bench/front.py [--waypoints 12]
[--weights 16] [--runs 5] [--population 40] [--generations 60] [--out docs/front.png]`.

One seeded tool path. trajplan: `PlanningService.plan_front` (the worker pool, and the shipped model's starts in
one forward pass with `warm_start` "model"; also the heuristic start), one warm-up front, then `--runs` timed ones
(median wall time of the whole call). NSGA-II: the peer of `trajplan bench` (`bench.peers.nsga2_front`, pymoo)
with `--population` × `--generations` evaluations, timed once. Prints the timings, NSGA-II's over trajplan's (model
start) and how many points of each front the other's dominates, and writes the duration-jerk plot of both fronts
(trajplan's with the model start; the heuristic start's front is printed, not drawn).
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
from trajplan.api.schemas import parse_front_request
from trajplan.bench.peers import nsga2_front
from trajplan.config import Settings
from trajplan.core.front import dominates, non_dominated
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.learn.dataset import tool_path
from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService


async def trajplan_fronts(body: dict[str, Any], runs: int, starts: list[str]) -> dict[str, tuple[float, dict]]:
    """{warm start: (median wall time of a front [s], the last front response)} through one PlanningService."""
    service = PlanningService(Settings(warm_start_model=True), Metrics())
    await service.start()
    out = {}
    try:
        for start in starts:
            request = parse_front_request(body | {"warm_start": start}).front_call()
            await service.plan_front(request)  # warm-up
            seconds = []
            for _ in range(runs):
                began = time.perf_counter()
                response = await service.plan_front(request)
                seconds.append(time.perf_counter() - began)
            out[start] = (statistics.median(seconds), response)
        print(f"# {service.settings.workers} SQP workers, model {service.model_version}")
    finally:
        await service.stop()
    return out


def nsga2_points(problem: PlanProblem, population: int, generations: int) -> tuple[float, list[tuple[float, float]]]:
    """(wall time [s], the feasible non-dominated (duration, jerk) points of NSGA-II's final front)."""
    began = time.perf_counter()
    members = nsga2_front(problem, population, generations)
    seconds = time.perf_counter() - began
    points = [(e.duration, e.jerk) for e in members if e.within_limits]
    return seconds, [points[i] for i in non_dominated(points)]


def dominated_count(points: list[tuple[float, float]], by: list[tuple[float, float]]) -> int:
    return sum(any(dominates(q, p) for q in by) for p in points)


def plot(fronts: dict[str, list[tuple[float, float]]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    styles: tuple[dict[str, Any], ...] = (
        {"marker": "o", "markersize": 6, "zorder": 3}, {"marker": "x", "markersize": 4, "zorder": 2}
    )
    for (label, points), style in zip(fronts.items(), styles, strict=False):
        durations, jerks = zip(*sorted(points), strict=True)
        axes.plot(durations, jerks, linestyle="-", linewidth=0.8, label=label, **style)
    axes.set_xlabel("duration T [s]")
    axes.set_ylabel("jerk J = Σₖ sqrt(∫ q⃛ₖ² dt / T)")
    axes.set_yscale("log")
    axes.set_title(title, fontsize=9)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--waypoints", type=int, default=12)
    parser.add_argument("--weights", type=int, default=16)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--population", type=int, default=40)
    parser.add_argument("--generations", type=int, default=60)
    parser.add_argument("--seed", type=int, default=14)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "front.png")
    args = parser.parse_args()

    profile = load_profile("kinova_gen3_6dof")
    path, motion = tool_path(profile, np.random.default_rng(args.seed), args.waypoints)
    weights = np.linspace(0.0, 0.95, args.weights).round(4).tolist()
    body = {"waypoints": path.tolist(), "jerk_weights": weights}
    print(f"# {args.waypoints}-waypoint {motion} tool path (seed {args.seed}), {args.weights} weights in [0, 0.95]")

    timed = asyncio.run(trajplan_fronts(body, args.runs, ["model", "heuristic"]))
    for start, (seconds, response) in timed.items():
        points = [(p["duration"], p["jerk"]) for p in response["front"]]
        print(f"trajplan front, {start} start: {1e3 * seconds:.1f} ms median of {args.runs} "
              f"({len(points)} of {args.weights} plans on the front)")

    problem = PlanProblem.create(profile, path, 0.5)
    nsga_s, nsga = nsga2_points(problem, args.population, args.generations)
    print(f"NSGA-II ({args.population} × {args.generations} evaluations): {nsga_s:.2f} s, {len(nsga)} feasible "
          "points on its front")
    model_s, model_response = timed["model"]
    ours = [(p["duration"], p["jerk"]) for p in model_response["front"]]
    print(f"NSGA-II / trajplan (model start) time: {nsga_s / model_s:.1f}×")
    print(f"trajplan front points dominated by NSGA-II's: {dominated_count(ours, nsga)} of {len(ours)}; "
          f"NSGA-II's dominated by trajplan's: {dominated_count(nsga, ours)} of {len(nsga)}")
    for name, points in (("trajplan (model start)", ours), ("NSGA-II", nsga)):
        durations = [d for d, _ in points]
        print(f"{name} front durations: {min(durations):.2f} to {max(durations):.2f} s")
    fronts = {
        f"trajplan /front, model start ({1e3 * model_s:.0f} ms)": ours,
        f"NSGA-II {args.population}×{args.generations} ({nsga_s:.1f} s)": nsga,
    }
    plot(fronts, args.out, f"{args.waypoints}-waypoint {motion} path, Kinova Gen3: time-jerk fronts")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
