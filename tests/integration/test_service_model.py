"""The service with a model from a model store (a tiny untrained one: the wiring, not the model's quality, is
under test): readiness names it, its forward passes are batched, and a tampered model stops `trajplan serve`
with a non-zero exit (run as a process: a failed start logs a traceback, best kept out of the test process)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
import torch
from service_harness import REQUEST, RunningServer, metric_value, settings
from trajplan.core.model import DualEncoderTransformer, ModelConfig, Normalisation
from trajplan.core.robot import load_profile
from trajplan.runtime.model_store import WEIGHTS, save_model, set_default_version

ROBOT = "kinova_gen3_6dof"


@pytest.fixture
def store(tmp_path: Path) -> Path:
    torch.manual_seed(0)
    limits = load_profile(ROBOT).limits
    normalisation = Normalisation(
        value_mean=np.zeros(6), value_std=np.ones(6), step_std=np.full(6, 0.2),
        default_velocity=limits.velocity, default_acceleration=limits.acceleration, default_jerk=limits.jerk,
        coef_std=np.full(6, 0.05), log_duration_mean=1.0, log_duration_std=0.5,
    )
    model = DualEncoderTransformer(ModelConfig(max_waypoints=12, n_context_layers=1, n_source_layers=1))
    save_model(tmp_path, ROBOT, "tiny-1", model, normalisation, {"training": {}}, {"seed": 0})
    set_default_version(tmp_path, ROBOT, "tiny-1")
    return tmp_path


def test_model_from_the_store_serves_batched_warm_starts(store: Path) -> None:
    server = RunningServer(settings(warm_start_model=True, model_dir=store)).start()
    try:
        ready = httpx.get(f"{server.rest_url}/readyz").json()
        assert ready["status"] == "ready" and ready["model_version"] == "tiny-1"
        body = httpx.post(f"{server.rest_url}/plan", json=REQUEST, timeout=60).json()
        # An untrained model's start may be unusable: then the heuristic is used, and said so.
        assert body["warm_start"] in ("model", "heuristic")
        assert body["model_version"] == ("tiny-1" if body["warm_start"] == "model" else None)
        assert max(body["max_limit_ratio"].values()) <= 1 + 1e-9
        text = httpx.get(f"{server.rest_url}/metrics").text
        assert metric_value(text, "trajplan_inference_batch_size_count") == 1
        moving = REQUEST | {"start_state": {"velocity": [0.1] * 6}}
        body = httpx.post(f"{server.rest_url}/plan", json=moving, timeout=60).json()
        assert body["warm_start"] == "heuristic" and "start and end at rest" in body["warm_start_note"]
        text = httpx.get(f"{server.rest_url}/metrics").text
        assert metric_value(text, "trajplan_inference_batch_size_count") == 1  # no forward pass for it
        # fast mode from motion weighs the model's shape (one forward pass) against the heuristic's
        body = httpx.post(f"{server.rest_url}/plan", json=moving | {"refine": False}, timeout=60).json()
        assert body["warm_start"] in ("model", "heuristic") and body["iterations"] == 0
        assert body["warm_start_note"] is None or "start and end at rest" not in body["warm_start_note"]
        text = httpx.get(f"{server.rest_url}/metrics").text
        assert metric_value(text, "trajplan_inference_batch_size_count") == 2
        # a step of 5 rad on joint 0: over 16 times the store's step spread (0.2 · its velocity limit 1.40 rad/s)
        turned = REQUEST | {"waypoints": [[0.0] * 6, [5.0, 0.0, 0.0, 0.0, 0.0, 0.0]]}
        body = httpx.post(f"{server.rest_url}/plan", json=turned, timeout=60).json()
        assert body["warm_start"] == "heuristic"
        assert body["warm_start_note"].startswith("joint 0 (0-based) moves up to 5 rad between two waypoints")
        text = httpx.get(f"{server.rest_url}/metrics").text
        assert metric_value(text, "trajplan_inference_batch_size_count") == 2  # none for it
    finally:
        server.stop()


@pytest.mark.parametrize("min_waypoints", [0, 4])
def test_auto_takes_the_model_from_its_length(store: Path, min_waypoints: int) -> None:
    """`warm_start` omitted: the model's start (one forward pass each) for paths of at least
    `auto_model_min_waypoints` waypoints, the heuristic's (no forward pass, no note) below it or with 0; with
    `refine` false the model's at every length (but with 0)."""
    server = RunningServer(settings(warm_start_model=True, model_dir=store,
                                    auto_model_min_waypoints=min_waypoints)).start()
    try:
        rng = np.random.default_rng(1)
        passes = 0
        for n_waypoints in (3, 4, 8):
            waypoints = np.cumsum(rng.uniform(-0.2, 0.2, (n_waypoints, 6)), axis=0).round(6).tolist()
            body = httpx.post(f"{server.rest_url}/plan", json={"waypoints": waypoints}, timeout=60).json()
            takes_model = min_waypoints > 0 and n_waypoints >= min_waypoints
            passes += takes_model
            text = httpx.get(f"{server.rest_url}/metrics").text
            assert metric_value(text, "trajplan_inference_batch_size_count") == passes, n_waypoints
            if not takes_model:
                assert (body["warm_start"], body["warm_start_note"]) == ("heuristic", None)
            assert max(body["max_limit_ratio"].values()) <= 1 + 1e-9
            # unrefined (fast mode), "auto" takes the model at every length, unless it is off (0)
            fast = httpx.post(f"{server.rest_url}/plan", json={"waypoints": waypoints, "refine": False},
                              timeout=60).json()
            passes += min_waypoints > 0
            text = httpx.get(f"{server.rest_url}/metrics").text
            assert metric_value(text, "trajplan_inference_batch_size_count") == passes, (n_waypoints, "fast")
            assert fast["iterations"] == 0 and max(fast["max_limit_ratio"].values()) <= 1 + 1e-9
    finally:
        server.stop()


def test_tampered_model_stops_the_start(store: Path) -> None:
    weights = store / ROBOT / "tiny-1" / WEIGHTS
    weights.write_bytes(weights.read_bytes()[:-8] + b"\0" * 8)
    env = os.environ | {"TRAJPLAN_MODEL_DIR": str(store), "TRAJPLAN_WORKERS": "1"}
    command = [sys.executable, "-m", "trajplan.cli", "serve", "--http-port", "0", "--grpc-port", "0"]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    assert "checksum mismatch" in done.stderr
