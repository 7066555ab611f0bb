"""Robots by name only (issue 11): a request's robot string is looked up among the listed profiles, never used as a
path, and each real profile is loaded (and cached) once."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
from trajplan.core import robot
from trajplan.core.robot import DEFAULT_ROBOT, ROBOTS_DIR, RobotRegistry, load_profile, shipped_robots
from trajplan.errors import UnknownRobot

SHIPPED = ROBOTS_DIR / DEFAULT_ROBOT
SHIPPED_NAMES = sorted(spec.parent.name for spec in ROBOTS_DIR.glob("*/profile.json"))
_opened: list[str] = []


def _record_opens(event: str, args: tuple) -> None:
    if event == "open" and args and isinstance(args[0], (str, bytes, Path)):
        _opened.append(str(args[0]))


sys.addaudithook(_record_opens)  # audit hooks cannot be removed: it only appends to a list


@pytest.fixture
def operator_dir(tmp_path: Path) -> Path:
    shutil.copytree(SHIPPED, tmp_path / "gen3_copy")
    return tmp_path


ALIASES = ["/tmp", "./kinova_gen3_6dof", "kinova_gen3_6dof/", "..", "", "A" * 300, str(SHIPPED),
           "kinova_gen3_6dof/../kinova_gen3_6dof", "KINOVA_GEN3_6DOF", "kinova_gen3_6dof\x00"]


@pytest.mark.parametrize("name", ALIASES, ids=range(len(ALIASES)))
def test_anything_but_a_listed_name_is_an_unknown_robot(name: str, operator_dir: Path) -> None:
    folder = operator_dir / "gen3_copy"
    registry = RobotRegistry.scan(operator_dir)
    _opened.clear()
    for requested in (name, str(folder), str(folder) + "/"):
        with pytest.raises(UnknownRobot) as info:
            registry.load(requested)
        assert info.value.field == "robot"
        assert info.value.reason.startswith("unknown robot '")
        assert info.value.reason.endswith(f"known robots: {', '.join(sorted([*SHIPPED_NAMES, 'gen3_copy']))}")
        assert len(info.value.reason) < 200
    assert _opened == []  # nothing was opened, let alone a profile at a requested path


def test_one_cache_entry_per_real_profile(operator_dir: Path) -> None:
    registry = RobotRegistry.scan(operator_dir)
    first = registry.load("gen3_copy")
    entries = robot._load_folder.cache_info().currsize
    for name in ALIASES:
        with pytest.raises(UnknownRobot):
            registry.load(name)
    assert registry.load("gen3_copy") is first and robot._load_folder.cache_info().currsize == entries
    assert registry.load(DEFAULT_ROBOT) is load_profile(DEFAULT_ROBOT) is shipped_robots().load(DEFAULT_ROBOT)


def test_an_operator_profile_is_served_by_its_folder_name(operator_dir: Path) -> None:
    profile = RobotRegistry.scan(operator_dir).load("gen3_copy")
    assert profile.name == "gen3_copy" and profile.dof == 6
    assert shipped_robots().names == SHIPPED_NAMES  # the shipped list does not change


def test_an_operator_profile_may_not_shadow_a_shipped_one(tmp_path: Path) -> None:
    shutil.copytree(SHIPPED, tmp_path / DEFAULT_ROBOT)
    with pytest.raises(ValueError, match="is in both"):
        RobotRegistry.scan(tmp_path)


def test_a_request_string_is_not_a_name_unless_it_is_a_string() -> None:
    with pytest.raises(UnknownRobot):
        shipped_robots().load(["kinova_gen3_6dof"])
