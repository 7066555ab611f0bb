"""Evaluation of a stored model on the test split (issue 3, item 6).

- transformer-only joint-value error: the B-spline from the model's own coefficients and knot vector against the
  optimal (ground-truth) B-spline, both sampled at 201 instants of normalised time s ∈ [0, 1]; the error of a
  path is max over instants and joints of |q̂ − q| divided by the largest joint range max_k (max q_k − min q_k)
  of the ground truth, in %. Reported as median, p90 and worst (the paper: 5.26 % best, 23.47 % worst). It and
  the interval shape error (`interval_shape_error`) cover every prediction, usable by the planner or not; the
  heuristic start's shape error (`heuristic_shape_error`) is the yardstick a useful model must beat.
- per path length: planning time (total, inference included) and SQP iterations from the model start versus
  the heuristic start, the speed-up, and the objective gap of each to the best known optimum (the lowest of ground
  truth, heuristic + SQP, model + SQP); also the transformer alone (`refine=False`, time-scaled to the limits).
  The model start's time is what the
  service would spend: a prediction the planner cannot use (it leaves a position range; the planner falls back
  to the heuristic start) counts with its inference plus the heuristic plan.
Figures (PNG): joint error histogram with the best and worst case, planning-time boxplots per length group
(SQP / Transformer+SQP / Transformer, as the paper's Fig. 7) and iterations per length group.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.interpolate import BSpline

from trajplan.core.model import Normalisation, control_points
from trajplan.core.planner import plan, usable_intervals
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.spline import DEGREE, knot_vector, times_from_intervals
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_start
from trajplan.errors import TrajplanError
from trajplan.learn.dataset import Trajectory, load_dataset
from trajplan.runtime.model_store import ModelWarmStart, load_model, update_metrics

GROUPS = ((2, 5), (6, 11), (12, 23), (24, 35), (36, 48), (49, 64), (65, 96), (97, 128))
INFERENCE_BATCH = 32


def group_of(length: int) -> str:
    for low, high in GROUPS:
        if low <= length <= high:
            return f"{low}-{high}"
    return f"{length}"


def joint_error(truth: Trajectory, coefficients: np.ndarray, intervals: np.ndarray) -> float:
    """Transformer-only joint-value error [%] (module docstring) of a predicted spline."""
    s = np.linspace(0.0, 1.0, 201)
    true_times = times_from_intervals(truth.intervals)
    true = BSpline(knot_vector(true_times), truth.coefficients, DEGREE)(s * true_times[-1])
    times = times_from_intervals(intervals)
    predicted = BSpline(knot_vector(times), coefficients, DEGREE)(s * times[-1])
    scale = float(np.max(true.max(axis=0) - true.min(axis=0)))
    return 100.0 * float(np.max(np.abs(predicted - true))) / max(scale, 1e-9)


def interval_shape_error(truth: np.ndarray, predicted: np.ndarray) -> float:
    """Shape error of predicted intervals (I − 1,) [s] against the optimal ones: the standard deviation of
    log(ĥ_i / h_i) over the intervals. The planner time-scales every start, so a common factor does not count;
    `bench/warm_start_oracle.py` perturbs the optimum by exp(σ·N(0, 1)), i.e. a shape error of about σ."""
    return float(np.std(np.log(np.asarray(predicted) / np.asarray(truth))))


def _stats(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if array.size == 0:
        return {"n": 0}
    return {"n": int(array.size), "median": float(np.median(array)), "p90": float(np.percentile(array, 90)),
            "worst": float(array.max()), "best": float(array.min()), "mean": float(array.mean())}


@dataclass
class Predictions:
    """The model's output for each test path i: `intervals[i]` (I − 1,) [s] what the planner gets (None:
    unusable), `raw_intervals[i]` (I − 1,) [s] the model's time law, usable or not, `coefficients[i]` (n, K) [rad]
    its spline, `inference_ms[i]` its share of the batch's inference time [ms]."""

    intervals: list[np.ndarray | None]
    raw_intervals: list[np.ndarray]
    coefficients: list[np.ndarray | None]
    inference_ms: np.ndarray


def run_evaluation(
    data_dir: Path, model_dir: Path, out: Path, *, per_length: int | None = None, update_store: bool = False,
    threads: int = 1, progress: bool = True, solver: SolverSettings | None = None, split: str = "test",
) -> dict[str, Any]:
    """Evaluate the model in `model_dir` on `split` of the dataset in `data_dir` (at most `per_length` paths of
    each length); write OUT/rows.json, OUT/metrics.json and the figures; return the metrics."""
    from tqdm import tqdm

    torch.set_num_threads(threads)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_model(Path(model_dir))
    profile = load_profile(loaded.robot)
    test = _first_per_length(load_dataset(Path(data_dir), split), per_length)
    if not test:
        raise ValueError(f"{data_dir}: no {split} trajectories")
    problems = [t.problem(profile) for t in test]
    predictions = predict(ModelWarmStart(loaded, max_batch=INFERENCE_BATCH), test, problems, loaded.normalisation)
    cache = SqpSolver(solver or SolverSettings())
    rows = [evaluate_path(test[i], problems[i], cache, predictions, i)
            for i in tqdm(range(len(test)), desc="evaluate", disable=not progress)]
    summary = summarise(rows)
    metrics = {"model": str(model_dir), "version": loaded.version, "split": split, "paths": len(rows),
               "summary": summary}
    (out / "rows.json").write_text(json.dumps(rows, indent=1, default=float))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    plot(rows, test, predictions.coefficients, predictions.raw_intervals, out)
    if update_store:
        update_metrics(Path(model_dir), "evaluation", summary)
    return metrics


def _first_per_length(trajectories: list[Trajectory], per_length: int | None) -> list[Trajectory]:
    """The first `per_length` trajectories of each length, in order (all of them for None or 0)."""
    if not per_length:
        return trajectories
    counts: dict[int, int] = defaultdict(int)
    kept = []
    for t in trajectories:
        if counts[t.n_waypoints] < per_length:
            kept.append(t)
            counts[t.n_waypoints] += 1
    return kept


def predict(predictor: ModelWarmStart, test: Sequence[Trajectory], problems: Sequence[PlanProblem],
            normalisation: Normalisation) -> Predictions:
    """The model's predictions for every path, in batches of INFERENCE_BATCH paths of one length; a path's
    inference time is its batch's time (after a warm-up pass) divided by the batch size."""
    by_length: dict[int, list[int]] = defaultdict(list)
    for i, t in enumerate(test):
        by_length[t.n_waypoints].append(i)
    out = Predictions([None] * len(test), [np.empty(0)] * len(test), [None] * len(test), np.zeros(len(test)))
    for _, members in sorted(by_length.items()):
        for first in range(0, len(members), INFERENCE_BATCH):
            chunk = members[first : first + INFERENCE_BATCH]
            predictor.forward([problems[i] for i in chunk[:1]])  # warm-up
            tick = time.perf_counter()
            predicted = predictor.predict([problems[i] for i in chunk])
            per_request = (time.perf_counter() - tick) * 1e3 / len(chunk)
            raw, shares, duration = predictor.forward([problems[i] for i in chunk])
            for position, i in enumerate(chunk):
                out.intervals[i] = predicted[position]
                out.raw_intervals[i] = duration[position] * shares[position, : test[i].n_waypoints - 1]
                out.inference_ms[i] = per_request
                out.coefficients[i] = control_points(raw["coef"][position], test[i].waypoints, normalisation)
    return out


def evaluate_path(t: Trajectory, problem: PlanProblem, cache: SqpSolver, predictions: Predictions,
                  i: int) -> dict[str, Any]:
    """One row of rows.json: the path, the model's shape errors, the heuristic, model and model-alone plans and
    their objective gaps to the best known optimum."""
    inference_ms = float(predictions.inference_ms[i])
    row: dict[str, Any] = {"index": t.index, "waypoints": t.n_waypoints, "motion": t.motion,
                           "jerk_weight": t.jerk_weight, "truth_objective": t.objective, "inference_ms": inference_ms}
    row.update(_heuristic_plan(problem, cache))
    raw = predictions.raw_intervals[i]
    coefficients = predictions.coefficients[i]
    row["model_usable"] = predictions.intervals[i] is not None
    if usable_intervals(raw, t.n_waypoints) and coefficients is not None:
        row["joint_error_pct"] = joint_error(t, np.asarray(coefficients), raw)
        row["interval_shape_error"] = interval_shape_error(t.intervals, raw)
    row["heuristic_shape_error"] = interval_shape_error(t.intervals, heuristic_start(problem).intervals)
    row.update(_model_plans(problem, cache, predictions.intervals[i], inference_ms))
    row.update(_gaps(row, t.objective))
    return row


def _heuristic_plan(problem: PlanProblem, cache: SqpSolver) -> dict[str, Any]:
    """Planning time [ms], iterations, objective and status from the heuristic start (a TrajplanError is
    recorded with its message)."""
    try:
        heuristic = plan(problem, cache, split_pressed=False)  # to the dataset's one-span optimum, as its labels
    except TrajplanError as error:
        return {"heuristic_ms": np.nan, "heuristic_iterations": -1, "heuristic_objective": np.nan,
                "heuristic_status": f"error: {error}"}
    return {"heuristic_ms": heuristic.timings_ms["total"], "heuristic_iterations": heuristic.iterations,
            "heuristic_objective": heuristic.objective, "heuristic_status": heuristic.status}


def _model_plans(problem: PlanProblem, cache: SqpSolver, start: np.ndarray | None,
                 inference_ms: float) -> dict[str, Any]:
    """The same from the model start `start` (I − 1,) [s] (an unusable prediction, None, costs its inference
    and then plans from the heuristic start, as in the service), and of the model start alone, not refined."""
    row: dict[str, Any] = {}
    try:
        refined = plan(problem, cache, initial_intervals=start, warm_start="model", inference_ms=inference_ms,
                       split_pressed=False)
        row.update(model_ms=refined.timings_ms["total"], model_iterations=refined.iterations,
                   model_objective=refined.objective, model_status=refined.status,
                   model_fallback=refined.warm_start != "model")
    except TrajplanError as error:
        row.update(model_ms=np.nan, model_iterations=-1, model_objective=np.nan, model_status=f"error: {error}")
    if start is not None:
        try:
            alone = plan(problem, cache, initial_intervals=start, warm_start="model", refine=False,
                         inference_ms=inference_ms)
            if alone.warm_start == "model":
                row.update(alone_ms=alone.timings_ms["total"], alone_objective=alone.objective)
        except TrajplanError as error:
            row["alone_status"] = f"error: {error}"
    return row


def _gaps(row: dict[str, Any], truth_objective: float) -> dict[str, Any]:
    """The best known objective (ground truth, heuristic + SQP, model + SQP), each plan's gap to it [%] and the
    model start's speed-up over the heuristic start."""
    best = float(np.nanmin([truth_objective, row.get("heuristic_objective", np.nan),
                            row.get("model_objective", np.nan)]))
    out: dict[str, Any] = {"best_objective": best}
    for key in ("heuristic", "model", "alone"):
        if f"{key}_objective" in row:
            out[f"{key}_gap_pct"] = 100.0 * (row[f"{key}_objective"] - best) / best
    if "model_ms" in row and np.isfinite(row["model_ms"]) and np.isfinite(row["heuristic_ms"]):
        out["speedup"] = row["heuristic_ms"] / row["model_ms"]
    return out


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    def column(items: Sequence[dict[str, Any]], key: str) -> list[float]:
        return [float(r[key]) for r in items if key in r]

    out: dict[str, Any] = {
        "joint_error_pct": _stats(column(rows, "joint_error_pct")),
        "interval_shape_error": _stats(column(rows, "interval_shape_error")),
        "heuristic_shape_error": _stats(column(rows, "heuristic_shape_error")),
        "model_usable_fraction": float(np.mean([r["model_usable"] for r in rows])),
        "model_fallback_fraction": float(np.mean([r.get("model_fallback", True) for r in rows])),
        "speedup": _stats(column(rows, "speedup")),
        "by_length_group": {},
        "by_length": {},
    }
    for name, key_fn in (("by_length_group", lambda r: group_of(r["waypoints"])),
                         ("by_length", lambda r: str(r["waypoints"]))):
        groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in rows:
            groups[key_fn(r)].append(r)
        for key in sorted(groups, key=lambda k: int(k.split("-")[0])):
            items = groups[key]
            out[name][key] = {
                field: _stats(column(items, field)) for field in (
                    "heuristic_ms", "model_ms", "alone_ms", "inference_ms", "speedup", "heuristic_iterations",
                    "model_iterations", "heuristic_gap_pct", "model_gap_pct", "alone_gap_pct", "joint_error_pct",
                    "interval_shape_error", "heuristic_shape_error")
            }
    return out


def plot(rows: Sequence[dict[str, Any]], test: Sequence[Trajectory], coefficients: Sequence[np.ndarray | None],
         intervals: Sequence[np.ndarray], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    errors = [(r["joint_error_pct"], i) for i, r in enumerate(rows) if "joint_error_pct" in r]
    if errors:
        fig, axes = plt.subplots(1, 3, figsize=(15, 4))
        axes[0].hist([e for e, _ in errors], bins=30)
        axes[0].set_xlabel("transformer-only joint-value error [%]")
        axes[0].set_ylabel("test paths")
        for ax, (label, (_, i)) in zip(axes[1:], (("best case", min(errors)), ("worst case", max(errors))),
                                       strict=True):
            t = test[i]
            times = times_from_intervals(t.intervals)
            s = np.linspace(0, 1, 300)
            truth = BSpline(knot_vector(times), t.coefficients, DEGREE)(s * times[-1])
            ptimes = times_from_intervals(np.asarray(intervals[i]))
            pred = BSpline(knot_vector(ptimes), np.asarray(coefficients[i]), DEGREE)(s * ptimes[-1])
            for k in range(truth.shape[1]):
                line, = ax.plot(s, truth[:, k], lw=1.5)
                ax.plot(s, pred[:, k], ls="--", color=line.get_color(), lw=1.2)
            ax.set_title(f"{label}: {rows[i]['joint_error_pct']:.2f} % ({t.n_waypoints} waypoints)")
            ax.set_xlabel("normalised time t / T (solid: optimal, dashed: model)")
            ax.set_ylabel("joint value [rad]")
        fig.tight_layout()
        fig.savefig(out / "joint_error.png", dpi=110)
        plt.close(fig)
    groups = [f"{a}-{b}" for a, b in GROUPS]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    for offset, (key, label) in enumerate((("heuristic_ms", "SQP (heuristic start)"),
                                           ("model_ms", "Transformer+SQP"), ("alone_ms", "Transformer"))):
        data = [[r[key] for r in rows if group_of(r["waypoints"]) == g and key in r and np.isfinite(r[key])]
                for g in groups]
        positions = np.arange(len(groups)) * 4 + offset
        axes[0].boxplot([d or [np.nan] for d in data], positions=positions, widths=0.8, showfliers=True,
                        patch_artist=True, boxprops={"facecolor": f"C{offset}"})
        axes[0].plot([], [], color=f"C{offset}", lw=6, label=label)
    axes[0].set_xticks(np.arange(len(groups)) * 4 + 1, groups)
    axes[0].set_yscale("log")
    axes[0].set_xlabel("path length [waypoints]")
    axes[0].set_ylabel("planning time [ms], inference included")
    axes[0].legend()
    for offset, (key, label) in enumerate((("heuristic_iterations", "heuristic start"),
                                           ("model_iterations", "model start"))):
        data = [[r[key] for r in rows if group_of(r["waypoints"]) == g and r.get(key, -1) >= 0] for g in groups]
        axes[1].boxplot([d or [np.nan] for d in data], positions=np.arange(len(groups)) * 3 + offset, widths=0.8,
                        patch_artist=True, boxprops={"facecolor": f"C{offset}"})
        axes[1].plot([], [], color=f"C{offset}", lw=6, label=label)
    axes[1].set_xticks(np.arange(len(groups)) * 3 + 0.5, groups)
    axes[1].set_xlabel("path length [waypoints]")
    axes[1].set_ylabel("SQP iterations")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(out / "planning_time.png", dpi=110)
    plt.close(fig)
