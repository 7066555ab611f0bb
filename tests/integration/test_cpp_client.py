"""The C++ client (`clients/cpp`), built with CMake and run against a real server on port 0: its own de Boor
samples match the server's and scipy's BSpline (≤ 1e-9) at 1 kHz, its request reaches the server as sent, and
every failure is an exit status with the gRPC code and the server's message; the README's example runs as
written. A missing toolchain fails (CI installs it; `.ci/run`), it never skips."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from scipy.interpolate import BSpline
from service_harness import RunningServer, settings

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "clients" / "cpp"
BUILD = ROOT / "build" / "clients-cpp"  # ignored by git; a later run rebuilds only what changed
APT_PACKAGES = (
    "cmake g++ pkg-config libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler nlohmann-json3-dev"
)
TOLERANCE = 1e-9
SERIES = ("position", "velocity", "acceleration", "jerk")
REQUEST: dict[str, Any] = {
    "waypoints": [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.6, 0.3, -0.4, 0.5, 0.2, 1.0],
        [1.2, -0.2, 0.3, 1.0, -0.4, 2.0],
        [0.4, 0.5, 0.9, -0.3, 0.6, 0.5],
    ],
    "jerk_weight": 0.3,
    "limits": {"velocity": [1.0, 1.0, 1.2, 1.2, 1.5, 1.5]},
    "warm_start": "heuristic",
    "knots_per_interval": 2,
    "sample_rate_hz": 1000,
}


@pytest.fixture(scope="module")
def build_dir() -> Path:
    """Configures and builds clients/cpp into BUILD; fails with the install command when a tool is missing."""
    missing = [tool for tool in ("cmake", "c++", "pkg-config", "protoc", "grpc_cpp_plugin") if not shutil.which(tool)]
    if missing:
        pytest.fail(f"the C++ toolchain lacks {', '.join(missing)}: apt-get install {APT_PACKAGES} (as .ci/run does)")
    for command in (
        ["cmake", "-S", str(SOURCE), "-B", str(BUILD)],
        ["cmake", "--build", str(BUILD), "--parallel", str(os.cpu_count() or 2)],
    ):
        completed = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
        if completed.returncode != 0:
            pytest.fail(
                f"{' '.join(command)} failed (packages: {APT_PACKAGES}):\n"
                f"{completed.stdout[-3000:]}\n{completed.stderr[-3000:]}"
            )
    return BUILD


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings()).start()
    yield running
    running.stop()


def run_client(
    build_dir: Path, target: str, request: dict[str, Any], tmp_path: Path, *extra: str
) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "request.json"
    path.write_text(json.dumps(request))
    command = [str(build_dir / "trajplan_plan"), "--target", target, *extra, str(path)]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)


def max_difference(a: Any, b: Any) -> float:
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


def test_cpp_samples_match_the_server_and_scipy(
    build_dir: Path, server: RunningServer, rest: httpx.Client, tmp_path: Path
) -> None:
    completed = run_client(build_dir, server.grpc_target, REQUEST, tmp_path)
    assert completed.returncode == 0, completed.stderr
    output = json.loads(completed.stdout)
    response, mine = output["response"], output["samples"]
    theirs = response["samples"]
    assert response["status"] == "optimal" and response["degree"] == 5
    periods = response["duration"] * 1000
    assert abs(periods - round(periods)) <= 1e-9  # a sampled plan lasts whole periods: 1 kHz to T included
    assert len(mine["t"]) == round(periods) + 1
    assert mine["t"] == theirs["t"]
    spline = BSpline(np.array(response["knots"]), np.array(response["coefficients"]), 5)
    for order, name in enumerate(SERIES):
        assert max_difference(mine[name], theirs[name]) <= TOLERANCE, name
        assert max_difference(mine[name], spline(np.array(mine["t"]), order)) <= TOLERANCE, name
    # The request reached the server as sent: REST plans the same file to the same trajectory.
    over_rest = rest.post("/plan", json=REQUEST).json()
    assert over_rest["knots"] == response["knots"] and over_rest["coefficients"] == response["coefficients"]


@pytest.mark.parametrize(
    ("change", "field"),
    [({"jerk_weight": 1.0}, "jerk_weight"), ({"waypoints": [[0.0] * 6, [0.1] * 5]}, "waypoints[1]")],
)
def test_cpp_client_reports_invalid_argument(
    build_dir: Path, server: RunningServer, tmp_path: Path, change: dict[str, Any], field: str
) -> None:
    completed = run_client(build_dir, server.grpc_target, REQUEST | change, tmp_path)
    assert completed.returncode == 1 and completed.stdout == ""
    assert completed.stderr.startswith(f"trajplan_plan: INVALID_ARGUMENT: {field}: "), completed.stderr


@pytest.mark.parametrize(
    ("change", "named"),
    [({"jerk_wieght": 0.2}, "jerk_wieght"), ({"waypoints": [[0.0, "a"]]}, "waypoints[0].positions[1]")],
)
def test_cpp_client_refuses_a_request_file_the_proto_cannot_hold(
    build_dir: Path, server: RunningServer, tmp_path: Path, change: dict[str, Any], named: str
) -> None:
    completed = run_client(build_dir, server.grpc_target, REQUEST | change, tmp_path)
    assert completed.returncode == 2 and named in completed.stderr, completed.stderr


@pytest.mark.parametrize("arguments", [[], ["--deadline-ms", "0", "request.json"], ["a.json", "b.json"]])
def test_cpp_client_refuses_a_bad_command_line(build_dir: Path, arguments: list[str]) -> None:
    command = [str(build_dir / "trajplan_plan"), *arguments]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    assert completed.returncode == 2 and "usage: trajplan_plan" in completed.stderr, completed.stderr


def test_cpp_client_reports_deadline_and_unavailable(
    build_dir: Path, server: RunningServer, tmp_path: Path
) -> None:
    slow = REQUEST | {"waypoints": np.linspace(-1.0, 1.0, 60)[:, None].repeat(6, axis=1).tolist()}
    completed = run_client(build_dir, server.grpc_target, slow, tmp_path, "--deadline-ms", "1")
    assert completed.returncode == 1 and "DEADLINE_EXCEEDED" in completed.stderr, completed.stderr
    with socket.socket() as unused:  # bound, never listening: connections are refused
        unused.bind(("127.0.0.1", 0))
        target = f"127.0.0.1:{unused.getsockname()[1]}"
        completed = run_client(build_dir, target, REQUEST, tmp_path, "--deadline-ms", "5000")
    assert completed.returncode == 1 and "UNAVAILABLE" in completed.stderr, completed.stderr


def bspline_eval(build_dir: Path, data: dict[str, Any]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(build_dir / "bspline_eval")], input=json.dumps(data), capture_output=True, text=True, timeout=60,
        check=False,
    )


@pytest.mark.parametrize("degree", [0, 1, 2, 3, 5, 7])
def test_bspline_header_matches_scipy(build_dir: Path, degree: int) -> None:
    """Random clamped splines (uneven knots, interior knots repeated up to the degree) at random times, every
    knot and both ends: value and derivatives up to degree + 1 (zero above the degree)."""
    rng = np.random.default_rng(degree)
    interior = np.sort(rng.uniform(0.0, 2.0, 8))
    interior = np.concatenate([interior, np.repeat(interior[3], max(degree - 1, 0))])
    knots = np.concatenate([np.zeros(degree + 1), np.sort(interior), np.full(degree + 1, 2.0)])
    coefficients = rng.normal(size=(len(knots) - degree - 1, 3))
    times = np.concatenate([rng.uniform(0.0, 2.0, 50), knots])
    completed = bspline_eval(
        build_dir,
        {"degree": degree, "knots": knots.tolist(), "coefficients": coefficients.tolist(), "t": times.tolist(),
         "derivatives": degree + 1},
    )
    assert completed.returncode == 0, completed.stderr
    values = json.loads(completed.stdout)["values"]
    spline = BSpline(knots, coefficients, degree)
    for order, mine in enumerate(values):
        expected = spline(times, order)
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert max_difference(mine, expected) <= TOLERANCE * scale, f"derivative {order}"


def test_bspline_header_refuses_unclamped_knots(build_dir: Path) -> None:
    unclamped = {"degree": 2, "knots": [0, 0, 1, 2, 3, 3], "coefficients": [[0], [1], [2]], "t": [1], "derivatives": 0}
    completed = bspline_eval(build_dir, unclamped)
    assert completed.returncode == 2 and "clamped" in completed.stderr, completed.stderr


def test_cpp_client_takes_a_reply_over_grpcs_default_4_mb(
    build_dir: Path, server: RunningServer, tmp_path: Path
) -> None:
    """5 kHz over this ~6 s trajectory: ~31,000 samples, a reply of ~6 MB; the server bounds its replies
    (`max_samples`), so the client takes any size."""
    completed = run_client(build_dir, server.grpc_target, REQUEST | {"sample_rate_hz": 5000}, tmp_path)
    assert completed.returncode == 0, completed.stderr
    output = json.loads(completed.stdout)
    assert len(output["samples"]["t"]) > 25_000 and output["samples"]["t"] == output["response"]["samples"]["t"]
    assert max_difference(output["samples"]["jerk"], output["response"]["samples"]["jerk"]) <= TOLERANCE


def test_readme_cpp_example_runs(build_dir: Path, server: RunningServer) -> None:
    """The README's build-and-run block as written, against the test server."""
    readme = (ROOT / "README.md").read_text()
    block = next(b for b in re.findall(r"```bash\n(.*?)```", readme, flags=re.S) if "trajplan_plan" in b)
    script = block.replace("localhost:50051", server.grpc_target)
    completed = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=600, check=False
    )
    assert completed.returncode == 0, completed.stderr
    output = json.loads(completed.stdout.splitlines()[-1])
    assert output["response"]["status"] == "optimal"
    assert max_difference(output["samples"]["position"], output["response"]["samples"]["position"]) <= TOLERANCE
