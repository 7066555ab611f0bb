"""The README's examples run as written (the CLI pipe, the Python client against a real server)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.integration.service_harness import RunningServer, settings

README = Path(__file__).resolve().parents[2] / "README.md"


def code_blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README.read_text(), flags=re.S)


CLI_BLOCKS = [b for b in code_blocks("bash") if "| trajplan plan -" in b]


@pytest.mark.parametrize("block", CLI_BLOCKS, ids=[f"cli-{i}" for i in range(len(CLI_BLOCKS))])
def test_readme_cli_example_plans(block: str) -> None:
    completed = subprocess.run(["bash", "-c", block], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert response["status"] == "optimal" and response["degree"] == 5


def test_readme_has_cli_examples() -> None:
    assert len(CLI_BLOCKS) >= 4  # the plain plan, joint_trajectory samples, replanning from motion, tool poses


def test_readme_robots_example_lists_every_profile() -> None:
    block = next(b for b in code_blocks("bash") if "trajplan robots" in b)
    command = next(line.split("#")[0] for line in block.splitlines() if line.startswith("trajplan robots"))
    completed = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    names = {robot["name"] for robot in json.loads(completed.stdout)["robots"]}
    assert names >= {"kinova_gen3_6dof", "kinova_gen3_7dof", "franka_fr3", "ur5e"}


def test_readme_front_example_gives_a_front() -> None:
    block = next(b for b in code_blocks("bash") if "trajplan front -" in b)
    command = block.split("\ncurl")[0]  # the CLI line; the curl needs a running server
    completed = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert len(response["plans"]) == 5 and response["front"]
    durations = [point["duration"] for point in response["front"]]
    assert durations == sorted(durations)


def test_readme_poses_example_plans() -> None:
    block = next(b for b in code_blocks("bash") if '"poses"' in b)
    completed = subprocess.run(["bash", "-c", block], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert response["status"] == "optimal" and len(response["waypoints"]) == 3


def test_readme_python_client_example_runs() -> None:
    block = next(b for b in code_blocks("python") if "trajplan_client" in b)
    running = RunningServer(settings()).start()
    try:
        code = block.replace('"localhost:50051"', repr(running.grpc_target))
        code = code.replace('"http://localhost:8000"', repr(running.rest_url))
        completed = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
        )
    finally:
        running.stop()
    assert completed.returncode == 0, completed.stderr
    by_rest, by_grpc = (float(value) for value in completed.stdout.splitlines()[0].split())
    assert by_rest == by_grpc > 0
