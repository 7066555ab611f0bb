"""The model store: round trip, checks that refuse tampered or mismatched models, and the predictor's fallbacks."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from trajplan.core.model import DualEncoderTransformer, ModelConfig, Normalisation
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import load_profile
from trajplan.errors import ModelError
from trajplan.runtime import model_store
from trajplan.runtime.model_store import (
    ModelWarmStart,
    load_model,
    resolve,
    save_model,
    set_default_version,
    write_checksums,
)

ROBOT = "kinova_gen3_6dof"
CONFIG = ModelConfig(max_waypoints=12, n_context_layers=1, n_source_layers=1)


def _norm() -> Normalisation:
    limits = load_profile(ROBOT).limits
    return Normalisation(
        value_mean=np.zeros(6), value_std=np.ones(6), step_std=np.full(6, 0.2),
        default_velocity=limits.velocity, default_acceleration=limits.acceleration, default_jerk=limits.jerk,
        coef_std=np.full(6, 0.05), log_duration_mean=1.0, log_duration_std=0.5,
    )


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with one transformer, saved once (its graph's export takes seconds)."""
    root = tmp_path_factory.mktemp("saved")
    torch.manual_seed(0)
    model = DualEncoderTransformer(CONFIG)
    save_model(root, ROBOT, "v1", model, _norm(), {"training": {"best_val_loss": 0.1}}, {"seed": 0})
    set_default_version(root, ROBOT, "v1")
    return root


@pytest.fixture
def store(saved: Path, tmp_path: Path) -> Path:
    """A copy of `saved` for one test to change."""
    shutil.copytree(saved, tmp_path, dirs_exist_ok=True)
    return tmp_path


def _problem(n: int, seed: int = 0, robot_profile: str = ROBOT) -> PlanProblem:
    rng = np.random.default_rng(seed)
    waypoints = np.clip(np.cumsum(rng.normal(scale=0.15, size=(n, 6)), axis=0), -1.5, 1.5)
    return PlanProblem.create(load_profile(robot_profile), waypoints, 0.5)


def test_round_trip_and_default(store: Path) -> None:
    directory = resolve(store, ROBOT)
    assert directory == store / ROBOT / "v1"
    assert sorted(p.name for p in directory.iterdir()) == sorted(
        (*model_store.FILES, model_store.GRAPH, model_store.CHECKSUMS))
    # every file readable by others: the Docker image runs the service as a user that did not write them
    assert all(p.stat().st_mode & 0o044 == 0o044 for p in directory.iterdir())
    loaded = load_model(directory, robot=ROBOT, dof=6)
    assert loaded.config == CONFIG and loaded.version == "v1" and not loaded.model.training
    torch.manual_seed(0)
    reference = DualEncoderTransformer(CONFIG).state_dict()
    for key, value in loaded.model.state_dict().items():
        torch.testing.assert_close(value, reference[key])


def test_predict_batched_and_fallbacks(store: Path) -> None:
    predictor = ModelWarmStart.from_store(store, ROBOT, dof=6)
    assert predictor.version == "v1" and predictor.max_waypoints == 12
    problems = [_problem(6), _problem(13), _problem(12, seed=1), _problem(9, seed=2)]
    out = predictor.predict(problems)
    assert out[1] is None  # longer than the model's maximum
    for problem, intervals in zip(problems, out, strict=True):
        if intervals is not None:
            assert intervals.shape == (problem.n_waypoints - 1,)
            assert np.all(intervals > 0) and np.all(np.isfinite(intervals))
    assert sum(x is not None for x in out) == 3
    # Batched (the torch module) and one-by-one (the ONNX graph) predictions agree.
    single = [predictor.predict([p])[0] for p in problems]
    for a, b in zip(out, single, strict=True):
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=1e-5)
    assert predictor.predict([]) == []


def test_a_joint_turned_beyond_the_training_steps_is_refused(store: Path) -> None:
    """A path that turns a joint between two waypoints by more than MAX_STEP_FEATURE of the training steps'
    spread lies outside the model's training: no prediction, and the reason names the joint."""
    loaded = load_model(resolve(store, ROBOT))
    spread = loaded.normalisation.step_std.copy()
    spread[5] = 1e-4  # as in the Gen3 datasets, whose tool paths never turn the last joint
    predictor = ModelWarmStart(replace(loaded, normalisation=replace(loaded.normalisation, step_std=spread)))
    waypoints = _problem(8).waypoints.copy()
    waypoints[:, 5] = 0.3
    held = PlanProblem.create(load_profile(ROBOT), waypoints, 0.5)
    assert predictor.untrained_motion(held) is None
    assert predictor.predict([held])[0] is not None
    waypoints[4:, 5] += 0.01  # one step of 0.01 rad: over 16 · 1e-4 · v = 0.002 rad
    turned = PlanProblem.create(load_profile(ROBOT), waypoints, 0.5)
    reason = predictor.untrained_motion(turned)
    assert reason is not None and reason.startswith("joint 5 (0-based) moves up to 0.01 rad between two waypoints")
    assert predictor.predict([turned]) == [None]


def test_lone_path_graph_matches_the_module(store: Path) -> None:
    """A lone path runs through the ONNX graph; every output agrees with the torch module's (GRAPH_TOLERANCE),
    at every length the model serves."""
    with_graph = ModelWarmStart.from_store(store, ROBOT)
    (store / ROBOT / "v1" / model_store.GRAPH).unlink()
    write_checksums(store / ROBOT / "v1")
    torch_only = ModelWarmStart.from_store(store, ROBOT)
    assert with_graph.loaded.graph is not None and torch_only.loaded.graph is None
    for n in range(2, CONFIG.max_waypoints + 1):
        problem = _problem(n, seed=n)
        graph_raw, graph_shares, graph_duration = with_graph.forward([problem])
        raw, shares, duration = torch_only.forward([problem])
        for key, value in raw.items():
            np.testing.assert_allclose(graph_raw[key][..., :n], value[..., :n], rtol=1e-5, atol=1e-5, err_msg=key)
        np.testing.assert_allclose(graph_shares[:, :n], shares[:, :n], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(graph_duration, duration, rtol=1e-5)


def test_tampered_or_missing_graph_refused(store: Path) -> None:
    path = store / ROBOT / "v1" / model_store.GRAPH
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="model.onnx checksum mismatch"):
        load_model(path.parent)
    path.unlink()
    with pytest.raises(ModelError, match="missing model.onnx"):
        load_model(path.parent)


def test_unusable_prediction_is_none(store: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    predictor = ModelWarmStart.from_store(store, ROBOT)
    real_forward = predictor.loaded.model.forward

    def broken(batch):  # type: ignore[no-untyped-def]
        out = real_forward(batch)
        out["log_duration"] = out["log_duration"] * float("nan")
        return out

    monkeypatch.setattr(predictor.loaded.model, "forward", broken)
    assert predictor.predict([_problem(6), _problem(7)]) == [None, None]  # a batch: the torch module


def test_other_robot_problem_is_none(store: Path) -> None:
    predictor = ModelWarmStart.from_store(store, ROBOT)
    problem = _problem(6)
    other = PlanProblem(robot="other_arm", waypoints=problem.waypoints, limits=problem.limits, jerk_weight=0.5)
    assert predictor.predict([other]) == [None]


def test_tampered_weights_refused(store: Path) -> None:
    path = store / ROBOT / "v1" / model_store.WEIGHTS
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="model.safetensors checksum mismatch"):
        load_model(path.parent)


def test_tampered_normalisation_refused(store: Path) -> None:
    path = store / ROBOT / "v1" / model_store.NORMALISATION
    values = json.loads(path.read_text())
    values["log_duration_std"] = 2.0
    path.write_text(json.dumps(values))
    with pytest.raises(ModelError, match="normalisation.json checksum mismatch"):
        load_model(path.parent)


def test_config_weights_mismatch_refused(store: Path) -> None:
    """A config edited (and checksums refreshed) so its model no longer matches the weights."""
    directory = store / ROBOT / "v1"
    config = json.loads((directory / model_store.CONFIG).read_text())
    config["model"]["ffn_dim"] = 64
    (directory / model_store.CONFIG).write_text(json.dumps(config))
    write_checksums(directory)
    with pytest.raises(ModelError, match="weights do not match config.*shape"):
        load_model(directory)


def test_missing_tensor_refused(store: Path) -> None:
    directory = store / ROBOT / "v1"
    tensors = load_file(str(directory / model_store.WEIGHTS))
    tensors.pop(next(iter(tensors)))
    save_file(tensors, str(directory / model_store.WEIGHTS))
    write_checksums(directory)
    with pytest.raises(ModelError, match="missing tensors"):
        load_model(directory)


def test_non_finite_weights_refused(store: Path) -> None:
    directory = store / ROBOT / "v1"
    tensors = load_file(str(directory / model_store.WEIGHTS))
    key = next(k for k, v in tensors.items() if v.is_floating_point())
    tensors[key] = tensors[key] * float("nan")
    save_file(tensors, str(directory / model_store.WEIGHTS))
    write_checksums(directory)
    with pytest.raises(ModelError, match="non-finite"):
        load_model(directory)


def test_pickle_weights_refused(store: Path) -> None:
    """A pickled checkpoint renamed to model.safetensors is never unpickled."""
    directory = store / ROBOT / "v1"
    torch.save(DualEncoderTransformer(CONFIG).state_dict(), directory / model_store.WEIGHTS)
    write_checksums(directory)
    with pytest.raises(ModelError, match="cannot read model.safetensors"):
        load_model(directory)


def test_wrong_robot_dof_and_missing_files(store: Path) -> None:
    directory = store / ROBOT / "v1"
    with pytest.raises(ModelError, match="trained for robot"):
        load_model(directory, robot="ur5")
    with pytest.raises(ModelError, match="7 joints|6 joints"):
        load_model(directory, dof=7)
    (directory / model_store.MANIFEST).unlink()
    with pytest.raises(ModelError, match="missing dataset_manifest.json"):
        load_model(directory)


def test_unknown_config_key_and_format(store: Path) -> None:
    directory = store / ROBOT / "v1"
    config = json.loads((directory / model_store.CONFIG).read_text())
    config["model"]["n_experts"] = 4
    (directory / model_store.CONFIG).write_text(json.dumps(config))
    write_checksums(directory)
    with pytest.raises(ModelError, match="unknown model config keys"):
        load_model(directory)
    config["format"] = 99
    (directory / model_store.CONFIG).write_text(json.dumps(config))
    write_checksums(directory)
    with pytest.raises(ModelError, match="format 99"):
        load_model(directory)


def test_resolve_errors(tmp_path: Path, store: Path) -> None:
    with pytest.raises(ModelError, match="no DEFAULT pointer"):
        resolve(tmp_path / "empty", ROBOT)
    with pytest.raises(ModelError, match="version 'v9' not found"):
        resolve(store, ROBOT, "v9")
    with pytest.raises(ModelError, match="no version"):
        set_default_version(store, ROBOT, "v9")
