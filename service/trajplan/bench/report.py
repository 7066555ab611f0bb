"""report.md and PNG plots of a benchmark run."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from trajplan.bench.judge import Trajectory, derivatives
from trajplan.bench.records import Case, Row
from trajplan.core.robot import DEFAULT_ROBOT, RobotProfile


def _reference(methods: Sequence[str]) -> str:
    return "transformer+sqp" if "transformer+sqp" in methods else "sqp"


def _by(rows: Sequence[Row], method: str, length: int) -> list[Row]:
    return [r for r in rows if r.method == method and r.waypoints == length]


def summary_table(rows: Sequence[Row], length: int) -> tuple[list[str], list[dict[str, Any]]]:
    """Per method at one path length: medians, spread, feasibility, and the reference's gains over it."""
    methods = list(dict.fromkeys(r.method for r in rows))
    reference = _reference(methods)
    ref = {r.case: r for r in _by(rows, reference, length)}
    table = []
    for method in methods:
        group = _by(rows, method, length)
        if not group:
            continue
        times = np.array([r.planning_ms for r in group])
        objectives = np.array([r.objective for r in group])
        speedups = [r.planning_ms / ref[r.case].planning_ms for r in group if r.case in ref]
        gains = [(r.objective - ref[r.case].objective) / r.objective for r in group
                 if r.case in ref and np.isfinite(r.objective) and r.objective > 0
                 and np.isfinite(ref[r.case].objective)]
        table.append({
            "method": method,
            "median_ms": float(np.median(times)),
            "p10_ms": float(np.percentile(times, 10)),
            "p90_ms": float(np.percentile(times, 90)),
            "median_objective": float(np.nanmedian(objectives)) if np.isfinite(objectives).any() else float("nan"),
            "median_duration": float(np.nanmedian([r.duration for r in group]))
            if any(np.isfinite(r.duration) for r in group) else float("nan"),
            "feasible": sum(r.feasible for r in group) / len(group),
            "failed": sum(r.detail.startswith("failed") for r in group),
            "speedup": float(np.median(speedups)) if speedups else float("nan"),
            "gain": float(np.median(gains)) if gains else float("nan"),
            "worst_jerk_ratio": max((r.max_limit_ratio.get("jerk", float("nan")) for r in group), default=float("nan")),
        })
    return methods, table


def write_report(
    rows: Sequence[Row], path: Path, *, lengths: Sequence[int], cases: int, skipped: Sequence[str],
    environment: dict[str, Any], robot: str = DEFAULT_ROBOT,
) -> None:
    methods = list(dict.fromkeys(r.method for r in rows))
    reference = _reference(methods)
    lines = [
        "# trajplan against its peers",
        "",
        f"Command: `trajplan bench --robot {robot} --lengths {','.join(map(str, lengths))} --cases {cases} "
        "--out DIR`  ",
        f"Machine: {environment}  ",
        f"Every method plans the same held-out cases ({robot}: tool paths in the Gen3's workspace, λ uniform in "
        "[0, 0.95)) and is judged by the same evaluator: samples at ≥ 1 kHz, J = Σ sqrt(∫ q⃛² dt / T) (jerk "
        "differentiated numerically where a method does not define it), objective λ·J + (1 − λ)·T, feasible = "
        "every position, velocity, acceleration and jerk limit held at every sample (ratio ≤ 1 + 1e-6). Planning "
        "time: wall time per case in one process, one-time set-up (model loading) excluded.",
        "",
        f"`speed-up` = median over cases of (method's time / {reference}'s time); `gain` = median over cases of "
        f"(method's objective − {reference}'s) / method's objective: what {reference} saves against that method.",
        "Peers without a jerk limit (IPTP, TOTG, toppra) have acceleration steps; their numerically differentiated "
        "jerk spikes at every step, which dominates their J and objective: read their duration T beside it.",
        "",
    ]
    if skipped:
        lines += [f"Not run: {', '.join(skipped)} (no trained model in the model store for them).", ""]
    for length in lengths:
        _, table = summary_table(rows, length)
        lines += [
            f"## {length} waypoints",
            "",
            "| method | median ms | p10–p90 ms | median objective | median T s | feasible | worst jerk / limit "
            "| speed-up | gain |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t in table:
            failed = f" ({t['failed']} failed)" if t["failed"] else ""
            lines.append(
                f"| {t['method']} | {t['median_ms']:.1f} | {t['p10_ms']:.1f}–{t['p90_ms']:.1f} | "
                f"{t['median_objective']:.3f} | {t['median_duration']:.2f} | {100 * t['feasible']:.0f} %{failed} | "
                f"{t['worst_jerk_ratio']:.2f} | "
                f"{t['speedup']:.2f}× | {100 * t['gain']:.1f} % |"
            )
        lines.append("")
    lines += ["## Headline", ""]
    for method in methods:
        if method == reference:
            continue
        speedups = [t["speedup"] for length in lengths for t in summary_table(rows, length)[1] if t["method"] == method]
        gains = [t["gain"] for length in lengths for t in summary_table(rows, length)[1] if t["method"] == method]
        if speedups:
            lines.append(
                f"- {reference} vs {method}: time ratio {min(speedups):.2f}×–{max(speedups):.2f}× across lengths "
                f"(> 1: {reference} faster), objective gain {100 * min(gains):.1f} % to {100 * max(gains):.1f} %"
            )
    lines += ["", "Plots: `time_vs_length.png`, `boxplot_time.png`, `sample_trajectory.png`.", ""]
    path.write_text("\n".join(lines))


def plot_all(
    rows: Sequence[Row], out: Path, samples: dict[str, Trajectory], case: Case, profile: RobotProfile
) -> None:
    """OUT/time_vs_length.png, OUT/boxplot_time.png and OUT/sample_trajectory.png (`samples`: each method's
    trajectory for `case`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r.method for r in rows))
    lengths = sorted({r.waypoints for r in rows})
    _save(plt, _time_against_length(plt, rows, methods, lengths), out / "time_vs_length.png", dpi=120)
    _save(plt, _time_boxplots(plt, rows, methods, lengths), out / "boxplot_time.png", dpi=120)
    _save(plt, _sample_trajectories(plt, methods, samples, case, profile), out / "sample_trajectory.png", dpi=110)


def _save(plt: Any, fig: Any, path: Path, dpi: int) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _time_against_length(plt: Any, rows: Sequence[Row], methods: list[str], lengths: list[int]) -> Any:
    fig, ax = plt.subplots(figsize=(8, 5))
    for method in methods:
        medians = [np.median([r.planning_ms for r in _by(rows, method, n)]) for n in lengths]
        ax.plot(lengths, medians, marker="o", label=method)
    ax.set(xlabel="waypoints", ylabel="planning time [ms] (median)", yscale="log", xticks=lengths,
           title="Planning time against path length")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _time_boxplots(plt: Any, rows: Sequence[Row], methods: list[str], lengths: list[int]) -> Any:
    fig, axes = plt.subplots(1, len(lengths), figsize=(4 * len(lengths), 4.5), squeeze=False)
    for ax, length in zip(axes[0], lengths, strict=True):
        data = [[r.planning_ms for r in _by(rows, m, length)] for m in methods]
        ax.boxplot(data, tick_labels=methods)
        ax.set(yscale="log", title=f"{length} waypoints", ylabel="planning time [ms]")
        ax.tick_params(axis="x", rotation=70, labelsize=7)
    return fig


def _limit_shares(trajectory: Trajectory, t: np.ndarray, profile: RobotProfile) -> list[np.ndarray]:
    """Position (bounded joints, −1 and 1 at the range's ends), velocity, acceleration and jerk of `trajectory`
    at times t (N,) [s], each divided by its limit: four arrays (N, K)."""
    limits = profile.limits
    values = derivatives(trajectory, t)
    bounded = limits.bounded
    centre = (limits.position_upper[bounded] + limits.position_lower[bounded]) / 2
    half = (limits.position_upper[bounded] - limits.position_lower[bounded]) / 2
    return [
        (values[0][:, bounded] - centre) / half,
        values[1] / limits.velocity,
        values[2] / limits.acceleration,
        values[3] / limits.jerk,
    ]


def _sample_trajectories(plt: Any, methods: list[str], samples: dict[str, Trajectory], case: Case,
                         profile: RobotProfile) -> Any:
    shown = [m for m in (_reference(methods), "toppra", "ruckig") if m in samples]
    labels = ("position (bounded joints)", "velocity", "acceleration", "jerk")
    fig, axes = plt.subplots(4, len(shown), figsize=(5 * len(shown), 10), squeeze=False, sharey="row")
    for column, method in enumerate(shown):
        trajectory = samples[method]
        t = np.linspace(0.0, trajectory.duration, max(2000, int(trajectory.duration * 1000)))
        for row, shares in enumerate(_limit_shares(trajectory, t, profile)):
            ax = axes[row][column]
            ax.plot(t, shares, linewidth=0.8)
            ax.axhline(1.0, color="k", linestyle="--", linewidth=0.8)
            ax.axhline(-1.0, color="k", linestyle="--", linewidth=0.8)
            ax.set_ylim(-2.5, 2.5)
            if row == 0:
                ax.set_title(f"{method} (T = {trajectory.duration:.2f} s)")
            if column == 0:
                ax.set_ylabel(f"{labels[row]} / limit")
        axes[3][column].set_xlabel("t [s]")
    fig.suptitle(f"One {len(case.waypoints)}-waypoint case, λ = {case.jerk_weight:.2f} (values clipped at ±2.5)")
    return fig
