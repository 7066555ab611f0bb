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
