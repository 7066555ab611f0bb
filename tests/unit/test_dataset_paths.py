"""The dataset's sampled tool paths: the last joint, which IK to a tool position never turns, rolls only with
`roll_step`; a dataset made before `roll_step` existed keeps its settings (and resumes)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from trajplan.core.robot import load_profile
from trajplan.learn.dataset import MAX_JOINT_STEP, GenerationSettings, sample_path, tool_path

ROOT = Path(__file__).resolve().parents[2]


def _path(seed: int, roll_step: float) -> np.ndarray:
    path = sample_path(load_profile("kinova_gen3_6dof"), np.random.default_rng(seed), 24, "medium", roll_step)
    assert path is not None
    return path


def test_the_last_joint_rolls_only_with_roll_step() -> None:
    for seed in range(3):
        held, rolled = _path(seed, 0.0), _path(seed, 0.4)
        assert np.ptp(held[:, -1]) < 1e-9  # IK leaves it where it started
        np.testing.assert_array_equal(rolled[:, :-1], held[:, :-1])  # the tool path itself is the same
        steps = np.abs(np.diff(rolled[:, -1]))
        assert steps.max() > 1e-3 and steps.max() <= MAX_JOINT_STEP


def test_a_benchmark_tool_path_rolls_only_with_roll_step() -> None:
    """`tool_path` (the benchmarks' sampler) passes `roll_step` on: `bench/service_warm_start.py --roll-step`."""
    profile = load_profile("kinova_gen3_6dof")
    held, _ = tool_path(profile, np.random.default_rng(5), 16)
    rolled, _ = tool_path(profile, np.random.default_rng(5), 16, roll_step=0.4)
    assert np.ptp(held[:, -1]) < 1e-9
    assert np.abs(np.diff(rolled[:, -1])).max() > 1e-3


def test_settings_stored_before_roll_step_are_the_same() -> None:
    stored = json.loads((ROOT / "data" / "gen3_v2" / "settings.json").read_text())
    assert "roll_step" not in stored
    settings = GenerationSettings.from_dict(stored)
    assert settings.roll_step == 0.0
    assert settings.to_dict() == GenerationSettings.from_dict(settings.to_dict()).to_dict()
