"""Settings: environment variables with the TRAJPLAN_ prefix, flags on top, unsafe values refused at start."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from pydantic import ValidationError
from trajplan.config import Settings, default_workers
from trajplan.core.robot import ROBOTS_DIR


def test_defaults_are_safe_for_a_two_core_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("TRAJPLAN_WORKERS", "TRAJPLAN_MODEL_DIR"):
        monkeypatch.delenv(name, raising=False)
    settings = Settings()
    assert settings.workers == default_workers() >= 2 and settings.max_batch_size == 32  # fair share: item 5
    assert settings.worker_max_rss_mb == 2048 and settings.long_plan_waypoints == 32
    assert settings.max_body_bytes == 4 * 1024 * 1024 and settings.model_dir is None
    assert settings.max_wait_ms == 0.0 and settings.auto_model_min_waypoints == 28


def test_environment_then_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TRAJPLAN_HTTP_PORT", "9000")
    monkeypatch.setenv("TRAJPLAN_QUEUE_SIZE", "17")
    settings = Settings.load(http_port=None, grpc_port=9001)
    assert settings.http_port == 9000 and settings.grpc_port == 9001
    assert settings.queue_size == 17
    assert Settings.load(http_port=8080).http_port == 8080


@pytest.mark.parametrize(
    "overrides",
    [
        {"workers": 0},
        {"worker_max_rss_mb": -1},
        {"long_plan_waypoints": 1},
        {"max_batch_size": 0},
        {"max_wait_ms": -1},
        {"queue_size": 0},
        {"http_port": 70000},
        {"http_port": 9000, "grpc_port": 9000},
        {"max_body_bytes": 10},
        {"model_dir": "/no/such/folder"},
        {"no_such_setting": 1},
    ],
)
def test_unsafe_values_are_refused(overrides: dict) -> None:
    with pytest.raises(ValidationError):
        Settings(**overrides)


def test_the_default_robot_is_a_profile_of_the_registry(tmp_path: Path) -> None:
    """default_robot (TRAJPLAN_DEFAULT_ROBOT) names a shipped profile or one of robots_dir, checked at start."""
    assert Settings(default_robot="ur5e").default_robot == "ur5e"
    with pytest.raises(ValidationError, match="default_robot 'no_such_robot' is no robot profile; known: franka_fr3"):
        Settings(default_robot="no_such_robot")
    operator = tmp_path / "my_arm"
    shutil.copytree(ROBOTS_DIR / "ur5e", operator)
    assert Settings(robots_dir=tmp_path, default_robot="my_arm").default_robot == "my_arm"
    with pytest.raises(ValidationError, match="default_robot"):
        Settings(default_robot="my_arm")  # not without its robots_dir
