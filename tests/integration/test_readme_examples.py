"""The README's examples run as written (the CLI pipe, the gRPC client against a real server)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from tests.integration.service_harness import RunningServer, settings

README = Path(__file__).resolve().parents[2] / "README.md"


def code_blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_cli_example_plans() -> None:
    block = next(b for b in code_blocks("bash") if "trajplan plan -" in b)
    completed = subprocess.run(["bash", "-c", block], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert response["status"] == "optimal" and response["degree"] == 5


def test_readme_poses_example_plans() -> None:
    block = next(b for b in code_blocks("bash") if '"poses"' in b)
    completed = subprocess.run(["bash", "-c", block], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    response = json.loads(completed.stdout)
    assert response["status"] == "optimal" and len(response["waypoints"]) == 3


def test_readme_grpc_client_example_runs() -> None:
    block = next(b for b in code_blocks("python") if "PlannerStub" in b)
    running = RunningServer(settings()).start()
    try:
        code = block.replace('"localhost:50051"', repr(running.grpc_target))
        completed = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
        )
    finally:
        running.stop()
    assert completed.returncode == 0, completed.stderr
    assert float(completed.stdout) > 0
