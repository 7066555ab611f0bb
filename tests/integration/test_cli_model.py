"""`trajplan plan` with `"warm_start": "model"`: the model `serve` would load, its notes when it cannot serve a
request, and a clear refusal of a bad TRAJPLAN_MODEL_DIR (the installed package: test_install.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from dependencies import ROOT

DEFAULT = (ROOT / "model_store" / "kinova_gen3_6dof" / "DEFAULT").read_text().strip()


def _plan(payload: object, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "trajplan.cli", "plan", "-"], input=json.dumps(payload),
                          capture_output=True, text=True, timeout=240, check=False, env=env)


def _path(n_waypoints: int, leap: float = 0.0) -> list[list[float]]:
    """Every joint on a sine; with `leap` [rad] joint 0 (continuous) jumps by that much between two waypoints."""
    t = np.linspace(0.0, 1.0, n_waypoints)[:, None]
    path = 0.4 * np.sin(2 * np.pi * t + np.arange(6)) + 0.3 * t
    path[n_waypoints // 2 :, 0] += leap
    return path.round(6).tolist()


def test_model_start_notes_follow_the_service() -> None:
    """One run, four requests: the model's start, the heuristic asked for, a path longer than the model covers
    and one that turns a joint further between two waypoints than any training path did (the service's notes).
    The model is loaded once, for the first request that asks for it."""
    requests = [
        {"waypoints": _path(12), "warm_start": "model"},
        {"waypoints": _path(12), "warm_start": "heuristic"},
        {"waypoints": _path(130), "warm_start": "model"},
        # a leap of 6 rad (5.8 with the sine): over 16 times the training steps' spread of joint 0 (0.23 · 1.40 rad/s)
        {"waypoints": _path(12, leap=6.0), "warm_start": "model"},
    ]
    env = {k: v for k, v in os.environ.items() if k != "TRAJPLAN_MODEL_DIR"}
    completed = _plan(requests, env)
    assert completed.returncode == 0, completed.stderr
    model, heuristic, too_long, untrained = json.loads(completed.stdout)
    assert (model["warm_start"], model["model_version"], model["warm_start_note"]) == ("model", DEFAULT, None)
    assert model["timings_ms"]["inference"] > 0
    assert (heuristic["warm_start"], heuristic["model_version"], heuristic["warm_start_note"]) == (
        "heuristic", None, None
    )
    assert too_long["warm_start"] == "heuristic" and too_long["model_version"] is None
    assert "the model covers at most 128 waypoints" in too_long["warm_start_note"]
    assert untrained["warm_start"] == "heuristic" and untrained["model_version"] is None
    assert untrained["warm_start_note"].startswith("joint 0 (0-based) moves up to 5.8 rad between two waypoints")


def test_model_switched_off_keeps_the_note() -> None:
    env = {**os.environ, "TRAJPLAN_WARM_START_MODEL": "false"}
    completed = _plan({"waypoints": _path(6), "warm_start": "model"}, env)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert response["warm_start"] == "heuristic" and "no model is loaded" in response["warm_start_note"]


def test_a_bad_model_dir_is_refused_naming_the_setting(tmp_path: Path) -> None:
    env = {**os.environ, "TRAJPLAN_MODEL_DIR": str(tmp_path / "missing")}
    completed = _plan({"waypoints": _path(6), "warm_start": "model"}, env)
    assert completed.returncode == 2 and completed.stdout == ""
    assert completed.stderr.startswith("trajplan: invalid setting model_dir:") and "Traceback" not in completed.stderr


def test_a_broken_default_pointer_is_refused(tmp_path: Path) -> None:
    (tmp_path / "kinova_gen3_6dof").mkdir()
    (tmp_path / "kinova_gen3_6dof" / "DEFAULT").write_text("v9\n")
    env = {**os.environ, "TRAJPLAN_MODEL_DIR": str(tmp_path)}
    completed = _plan({"waypoints": _path(6), "warm_start": "model"}, env)
    assert completed.returncode == 2
    assert "cannot load the warm-start model" in completed.stderr and "v9" in completed.stderr
