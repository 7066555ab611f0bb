"""A tiny end-to-end run of the learned warm start: generate → train → save → load → plan with the model start."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from trajplan.core.model import ModelConfig
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.core.sqp import SqpSolver
from trajplan.learn.dataset import (
    GenerationSettings,
    generate,
    ground_truth_solver,
    load_dataset,
    shard_path,
    verified_feasible,
)
from trajplan.learn.model_evaluation import run_evaluation
from trajplan.learn.train import COEF_STD_FLOOR, STEP_STD_FLOOR, TrainSettings, run_training
from trajplan.runtime.model_store import ModelWarmStart, load_model

ROBOT = "kinova_gen3_6dof"
TINY = ModelConfig(max_waypoints=8, n_context_layers=1, n_source_layers=1)


def test_generate_train_store_plan(tmp_path: Path) -> None:
    data = tmp_path / "data"
    settings = GenerationSettings(count=6, shard_size=3, lengths=(6, 7, 8), seed=3)
    manifest = generate(data, settings, workers=1, progress=False)
    assert manifest["counts"]["total"] == 6
    assert sum(manifest["counts"][s] for s in ("train", "val", "test")) == 6
    assert manifest["solver_settings"] == ground_truth_solver() and manifest["seed"] == 3
    assert manifest["solver_settings"]["stall_tolerance"] is None  # the ground truth converges fully
    profile = load_profile(ROBOT)
    trajectories = load_dataset(data)
    for t in trajectories:
        assert 6 <= t.n_waypoints <= 8 and 0 <= t.jerk_weight < 1
        assert t.coefficients.shape == (t.n_waypoints + 4, 6)
        assert verified_feasible(t.problem(profile), t.intervals)
        np.testing.assert_allclose(t.intervals.sum(), t.duration, rtol=1e-9)

    # Resume: a lost shard is made again, identical (timings aside).
    shard_path(data, 1).unlink()
    again = generate(data, settings, workers=1, progress=False)
    assert again["content_hash"] == manifest["content_hash"]

    store, run = tmp_path / "store", tmp_path / "run"
    train = TrainSettings(epochs=2, batch_size=4)
    summary = run_training(data, run, variants=("dual", "source_only", "lstm"), settings=train, model_config=TINY,
                           device="cpu", store=store, version="tiny", set_default=True, progress=False)
    assert (run / "loss_curves.png").stat().st_size > 0
    assert all(len(summary[v]["epochs"]) == 2 for v in ("dual", "source_only", "lstm"))
    assert (store / ROBOT / "LSTM").read_text().strip() == "tiny-lstm"
    # Resuming a finished run with more epochs continues from the checkpoint.
    more = run_training(data, run, variants=("dual",), settings=TrainSettings(epochs=3, batch_size=4),
                        model_config=TINY, device="cpu", progress=False)
    assert [e["epoch"] for e in more["dual"]["epochs"]] == [1, 2, 3]
    assert summary["dual"]["epochs"][0] == more["dual"]["epochs"][0]

    predictor = ModelWarmStart.from_store(store, ROBOT, dof=6)
    assert predictor.version == "tiny"
    stored = json.loads((store / ROBOT / "tiny" / "dataset_manifest.json").read_text())
    assert [d["content_hash"] for d in stored["datasets"]] == [manifest["content_hash"]]

    problems = [t.problem(profile) for t in trajectories]
    rng = np.random.default_rng(0)
    too_long = PlanProblem.create(profile, np.cumsum(rng.normal(scale=0.05, size=(9, 6)), axis=0), 0.5)
    predictions = predictor.predict([*problems, too_long])
    assert predictions[-1] is None  # 9 > max_waypoints: the caller falls back to the heuristic
    assert all(p is not None and p.shape == (t.n_waypoints - 1,) and np.all(p > 0)
               for p, t in zip(predictions[:-1], trajectories, strict=True))
    cache = SqpSolver()
    for problem, intervals in zip([*problems, too_long], predictions, strict=True):
        result = plan(problem, cache, initial_intervals=intervals, warm_start="model",
                      model_version=predictor.version)
        if intervals is None:
            assert result.warm_start == "heuristic"
        else:  # a usable start is refined, inside the position ranges or not
            assert result.warm_start == "model"
        assert result.model_version == ("tiny" if result.warm_start == "model" else None)
        assert all(v <= 1 + 1e-6 for v in result.max_limit_ratio.values())
        if result.warm_start == "model":
            alone = plan(problem, cache, initial_intervals=intervals, warm_start="model", refine=False)
            assert alone.iterations == 0 and all(v <= 1 + 1e-6 for v in alone.max_limit_ratio.values())

    # The evaluation command's figures, on the tiny model (train split: 6 paths may hold no test path).
    metrics = run_evaluation(data, store / ROBOT / "tiny", tmp_path / "eval", split="train", update_store=True,
                             progress=False)
    rows = json.loads((tmp_path / "eval" / "rows.json").read_text())
    assert metrics["paths"] == len(rows) == sum(t.split == "train" for t in trajectories)
    for row in rows:
        # every prediction is scored, usable or not; every path has a model-start time (fallbacks included)
        assert row["joint_error_pct"] >= 0 and row["interval_shape_error"] >= 0 and row["heuristic_shape_error"] >= 0
        assert np.isfinite(row["model_ms"]) and row["model_usable"] and isinstance(row["model_fallback"], bool)
        assert row["best_objective"] <= row["heuristic_objective"] + 1e-9
    assert metrics["summary"]["speedup"]["n"] == len(rows)
    assert (tmp_path / "eval" / "planning_time.png").stat().st_size > 0
    stored_metrics = json.loads((store / ROBOT / "tiny" / "metrics.json").read_text())
    assert stored_metrics["evaluation"]["joint_error_pct"]["n"] == len(rows)


def test_a_stored_model_trained_on_with_a_growing_dataset(tmp_path: Path) -> None:
    """`init_from` starts from the stored weights and normalisation; a dataset without its manifest (generation
    still running) is trained on as it stands; the new model serves the longest training path."""
    first, growing = tmp_path / "first", tmp_path / "growing"
    generate(first, GenerationSettings(count=4, shard_size=2, lengths=(5, 6), seed=1), workers=1, progress=False)
    generate(growing, GenerationSettings(count=6, shard_size=2, lengths=(9, 10), seed=2), workers=1, progress=False)
    (growing / "manifest.json").unlink()
    shard_path(growing, 2).unlink()
    store = tmp_path / "store"
    run_training(first, tmp_path / "run_a", variants=("dual",), settings=TrainSettings(epochs=1, batch_size=2),
                 model_config=TINY, device="cpu", store=store, version="base", progress=False)
    base = load_model(store / ROBOT / "base")

    run_training([first, growing], tmp_path / "run_b", variants=("dual",), settings=TrainSettings(epochs=0),
                 device="cpu", store=store, version="longer", init_from="base", progress=False)
    longer = load_model(store / ROBOT / "longer")
    trained_on = [t for d in (first, growing) for t in load_dataset(d, "train")]
    assert longer.config == replace(base.config, max_waypoints=max(t.n_waypoints for t in trained_on))
    assert longer.normalisation.to_dict() == base.normalisation.to_dict()
    for name, weights in base.model.state_dict().items():  # no epoch ran: the starting weights, exported
        assert torch.equal(weights, longer.model.state_dict()[name]), name
    datasets = json.loads((store / ROBOT / "longer" / "dataset_manifest.json").read_text())["datasets"]
    assert [d["complete"] for d in datasets] == [True, False]
    assert datasets[1]["counts"]["total"] == 4 and datasets[1]["settings"]["count"] == 6

    run_training(first, tmp_path / "run_d", variants=("dual",), settings=TrainSettings(epochs=0), device="cpu",
                 store=store, version="no_dropout", init_from="base", progress=False,
                 model_fields={"dropout": 0.0, "d_model": 64})
    # of the model fields only dropout (no weights) applies to a model trained on; its architecture is kept
    trained = load_model(store / ROBOT / "no_dropout").config
    assert replace(trained, max_waypoints=base.config.max_waypoints) == replace(base.config, dropout=0.0)

    # a dataset whose last joint rolls: refitting the spread of the joint `base` never saw move
    rolling = tmp_path / "rolling"
    generate(rolling, GenerationSettings(count=4, shard_size=2, lengths=(5, 6), seed=3, roll_step=0.4), workers=1,
             progress=False)
    assert base.normalisation.step_std[-1] == STEP_STD_FLOOR  # IK never turned it in `first`
    assert base.normalisation.coef_std[-1] == COEF_STD_FLOOR
    run_training([first, rolling], tmp_path / "run_e", variants=("dual",), settings=TrainSettings(epochs=0),
                 device="cpu", store=store, version="refit", init_from="base", refit_unseen_steps=True,
                 progress=False)
    refit = load_model(store / ROBOT / "refit")
    assert refit.normalisation.step_std[-1] > 10 * STEP_STD_FLOOR
    assert refit.normalisation.coef_std[-1] > 10 * COEF_STD_FLOOR  # its coefficient targets: the usual size too
    np.testing.assert_array_equal(refit.normalisation.step_std[:-1], base.normalisation.step_std[:-1])
    np.testing.assert_array_equal(refit.normalisation.coef_std[:-1], base.normalisation.coef_std[:-1])
    for name, weights in base.model.state_dict().items():
        assert torch.equal(weights, refit.model.state_dict()[name]), name
    with pytest.raises(ValueError, match="give init_from"):
        run_training(first, tmp_path / "run_f", variants=("dual",), settings=TrainSettings(epochs=0),
                     model_config=TINY, device="cpu", refit_unseen_steps=True, progress=False)

    with pytest.raises(ValueError, match="none of the variants"):
        run_training(first, tmp_path / "run_c", variants=("source_only",), settings=TrainSettings(epochs=0),
                     device="cpu", store=store, version="x", init_from="base", progress=False)
