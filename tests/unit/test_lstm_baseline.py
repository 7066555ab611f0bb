"""The LSTM baseline: the transformer's interface, stored and found by the benchmark (its padding test is
test_model's, parametrised over the architectures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from trajplan.bench.run import load_predictors
from trajplan.core.model import LSTMWarmStart, ModelConfig, build_model
from trajplan.runtime.model_store import (
    LSTM_POINTER,
    ModelWarmStart,
    load_model,
    resolve,
    save_model,
    set_default_version,
)

from tests.unit.test_model import _batch, _paths, norm  # noqa: F401  (fixture)
from tests.unit.test_model_store import ROBOT, _norm, _problem

LSTM = ModelConfig(architecture="lstm", max_waypoints=30)


def test_build_model_picks_the_architecture() -> None:
    assert isinstance(build_model(LSTM), LSTMWarmStart)
    assert not isinstance(build_model(ModelConfig(n_context_layers=1, n_source_layers=1)), LSTMWarmStart)
    with pytest.raises(ValueError, match="architecture"):
        ModelConfig.from_dict({**LSTM.to_dict(), "architecture": "gru"})


def test_lstm_outputs_have_the_transformers_shapes(norm) -> None:  # type: ignore[no-untyped-def]  # noqa: F811
    torch.manual_seed(0)
    model = LSTMWarmStart(LSTM).eval()
    with torch.no_grad():
        out = model(_batch(_paths([6, 11, 9]), norm))
    assert out["coef"].shape == (3, 6, 11)
    assert out["share_logits"].shape == (3, 6, 11)
    assert out["log_duration"].shape == (3, 6)


def test_lstm_round_trips_through_the_store_and_the_benchmark_finds_it(tmp_path: Path) -> None:
    torch.manual_seed(2)
    config = ModelConfig(architecture="lstm", max_waypoints=12)
    save_model(tmp_path, ROBOT, "v1-lstm", build_model(config), _norm(), {"training": {}}, {"seed": 0})
    set_default_version(tmp_path, ROBOT, "v1-lstm", pointer=LSTM_POINTER)
    loaded = load_model(resolve(tmp_path, ROBOT, pointer=LSTM_POINTER), robot=ROBOT)
    assert isinstance(loaded.model, LSTMWarmStart) and loaded.config == config
    intervals = ModelWarmStart(loaded).predict([_problem(8), _problem(20)])
    assert intervals[1] is None  # longer than the model's 12 waypoints
    assert intervals[0] is None or (intervals[0].shape == (7,) and np.all(intervals[0] > 0))
    found = load_predictors(tmp_path)
    assert set(found) == {"lstm"}  # no DEFAULT (transformer) pointer in this store
