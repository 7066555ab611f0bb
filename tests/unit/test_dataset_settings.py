"""A stored dataset that is still growing continues with today's code: `generate` refuses a data dir whose stored
settings differ from the command's, so every solver option added or changed since must read as the stored value."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from trajplan.learn.dataset import GenerationSettings

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("dataset", ["gen3_v2", "gen3_v3"])
def test_a_stored_dataset_continues_with_the_same_ground_truth_engine(dataset: str) -> None:
    stored = GenerationSettings.from_dict(json.loads((ROOT / "data" / dataset / "settings.json").read_text()))
    assert stored.to_dict()["solver"] == GenerationSettings().to_dict()["solver"]
