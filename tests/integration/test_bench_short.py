"""The short benchmark run of the contract, end to end through the command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def test_short_bench_run_writes_results_report_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    completed = subprocess.run(
        [sys.executable, "-m", "trajplan.cli", "bench", "--lengths", "6,12", "--cases", "2", "--out", str(out),
         "--model-store", str(tmp_path / "no_store")],
        capture_output=True, text=True, timeout=600, check=False,
    )
    assert completed.returncode == 0, completed.stderr
    rows = json.loads((out / "results.json").read_text())
    fields = {"method", "waypoints", "case", "planning_ms", "objective", "duration", "jerk", "feasible",
              "max_limit_ratio"}
    assert all(fields <= set(row) for row in rows)
    methods = {row["method"] for row in rows}
    assert {"sqp", "nsga2", "iptp", "totg", "toppra", "ruckig"} <= methods
    assert len(rows) == len(methods) * 2 * 2
    for row in rows:
        if row["method"] == "sqp":
            assert row["feasible"] and row["max_limit_ratio"]["jerk"] <= 1 + 1e-6
    report = (out / "report.md").read_text()
    assert "## 6 waypoints" in report and "## 12 waypoints" in report
    assert "Not run: transformer+sqp, transformer, lstm+sqp" in report
    for name in ("time_vs_length.png", "boxplot_time.png", "sample_trajectory.png"):
        assert (out / name).stat().st_size > 10_000


def test_bench_runs_on_another_robot_and_refuses_an_unknown_one(tmp_path: Path) -> None:
    out = tmp_path / "ur5e"
    command = [sys.executable, "-m", "trajplan.cli", "bench", "--lengths", "4", "--cases", "2", "--methods",
               "sqp,transformer+sqp", "--out", str(out)]
    completed = subprocess.run([*command, "--robot", "ur5e"], capture_output=True, text=True, timeout=300,
                               check=False)
    assert completed.returncode == 0, completed.stderr
    rows = json.loads((out / "results.json").read_text())
    assert [(row["method"], row["waypoints"]) for row in rows] == [("sqp", 4)] * 2
    assert all(row["feasible"] for row in rows)
    report = (out / "report.md").read_text()
    assert "`trajplan bench --robot ur5e" in report and "Not run: transformer+sqp" in report  # no UR5e model
    refused = subprocess.run([*command, "--robot", "ur10e"], capture_output=True, text=True, timeout=120,
                             check=False)
    assert refused.returncode == 2 and "unknown --robot 'ur10e'" in refused.stderr and "ur5e" in refused.stderr
