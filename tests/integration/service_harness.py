"""Real trajplan servers for the service tests: an `Application` on port 0 (REST and gRPC) in a background thread
with its own event loop, `trajplan serve` as a child process on free ports, plus real warm-start predictors built
from the heuristic, whose timing a test controls (the shipped model is loaded only where a test asks for it
with `warm_start_model=True`)."""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
import sys
import threading
from collections.abc import Coroutine, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from trajplan.config import Settings
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT
from trajplan.core.warm_start import heuristic_start
from trajplan.main import Application, bind_socket

T = TypeVar("T")

# The request the tests plan: 3 waypoints, a few milliseconds.
REQUEST: dict[str, Any] = {  # asks for the model start, so tests can hold requests in the model's forward pass
    "waypoints": [[0, 0, 0, 0, 0, 0], [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 2.0]],
    "jerk_weight": 0.5,
    "warm_start": "model",
}

TEST_SETTINGS: dict[str, Any] = {
    "host": "127.0.0.1",
    "http_port": 0,
    "grpc_port": 0,
    "workers": 1,
    "grace_period_s": 10.0,
    "worker_start_timeout_s": 60.0,
    "warm_start_model": False,  # the tests inject their predictor (or none), never the shipped model
}


def settings(**overrides: Any) -> Settings:
    return Settings(**(TEST_SETTINGS | overrides))


class HeuristicPredictor:
    """A real `IntervalPredictor`: the heuristic's intervals for each problem of the batch, computed together.
    Counts its forward passes; `gate` (when given) holds every pass until it is set, `entered` is set when a
    pass begins, so tests can hold requests inside inference without sleeping."""

    version = "heuristic-test-1"
    robot = DEFAULT_ROBOT
    max_waypoints = 48

    def __init__(self, gate: threading.Event | None = None) -> None:
        self.gate = gate
        self.entered = threading.Event()
        self.calls: list[int] = []

    def untrained_motion(self, problem: PlanProblem) -> str | None:
        return None

    def predict(self, problems: Sequence[PlanProblem]) -> list[np.ndarray | None]:
        self.calls.append(len(problems))
        self.entered.set()
        if self.gate is not None and not self.gate.wait(60):
            raise RuntimeError("test gate never opened")
        return [heuristic_start(p).intervals for p in problems]


class RunningServer:
    """An `Application` serving in a background thread; `rest_url` and `grpc_target` once started."""

    def __init__(self, settings: Settings, predictor: Any = None) -> None:
        self.application = Application(settings, predictor=predictor)
        self.loop: asyncio.AbstractEventLoop | None = None
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._thread_main, name="trajplan-test-server", daemon=True)
        self.error: BaseException | None = None

    @property
    def service(self) -> Any:
        return self.application.service

    @property
    def rest_url(self) -> str:
        return f"http://127.0.0.1:{self.application.http_port}"

    @property
    def grpc_target(self) -> str:
        return f"127.0.0.1:{self.application.grpc_port}"

    def start(self, timeout_s: float = 90.0) -> RunningServer:
        self._thread.start()
        if not self._started.wait(timeout_s) or not self.application.ready.is_set():
            raise RuntimeError(f"test server did not start: {self.error!r}")
        return self

    def stop(self, timeout_s: float = 30.0) -> None:
        if self.loop is not None and self._thread.is_alive() and not self.application.shutting_down:
            self.loop.call_soon_threadsafe(self.application.request_shutdown)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise RuntimeError("test server did not stop")

    def call(self, coroutine: Coroutine[Any, Any, T], timeout_s: float = 60.0) -> T:
        """Run `coroutine` on the server's event loop and return its result."""
        assert self.loop is not None
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout_s)

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # surfaced by start()
            self.error = exc
        finally:
            self._started.set()

    async def _main(self) -> None:
        self.loop = asyncio.get_running_loop()
        sock = bind_socket("127.0.0.1", 0)
        serving = asyncio.ensure_future(self.application.run(sock))
        ready = asyncio.ensure_future(self.application.ready.wait())
        await asyncio.wait({serving, ready}, return_when=asyncio.FIRST_COMPLETED)
        self._started.set()
        await serving
        ready.cancel()
        sock.close()


SERVING = re.compile(r"serving REST on (http://[\d.]+:\d+) and gRPC on ([\d.]+:\d+)")


@dataclass
class ServedProcess:
    """A running `trajplan serve` child process: its URLs once it said it serves, and its stderr lines so far."""

    process: subprocess.Popen[str]
    rest_url: str = ""
    grpc_target: str = ""
    lines: list[str] = field(default_factory=list)


@contextmanager
def serve_process(env: Mapping[str, str], start_timeout_s: float = 90.0) -> Iterator[ServedProcess]:
    """`trajplan serve --host 127.0.0.1` on free ports (0) with `env` added to the environment; yields once it
    logged the ports it serves on, kills it (if still running) on exit."""
    command = [sys.executable, "-m", "trajplan.cli", "serve", "--host", "127.0.0.1", "--http-port", "0",
               "--grpc-port", "0"]
    process = subprocess.Popen(command, env=os.environ | dict(env), stderr=subprocess.PIPE,
                               stdout=subprocess.DEVNULL, text=True)
    served = ServedProcess(process)
    started = threading.Event()

    def read() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            served.lines.append(line)
            match = SERVING.search(line)
            if match:
                served.rest_url, served.grpc_target = match.group(1), match.group(2)
                started.set()
        started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(start_timeout_s) and served.rest_url, "".join(served.lines)
        yield served
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(30)
        reader.join(10)


def metric_value(text: str, name: str, labels: dict[str, str] | None = None) -> float:
    """The value of one sample in Prometheus text (0 when absent)."""
    wanted = labels or {}
    for line in text.splitlines():
        if line.startswith("#"):
            continue
        match = re.match(r"^([a-zA-Z_:][\w:]*)(\{(.*)\})? (\S+)$", line)
        if match is None or match.group(1) != name:
            continue
        found = dict(re.findall(r'(\w+)="([^"]*)"', match.group(3) or ""))
        if all(found.get(k) == v for k, v in wanted.items()):
            return float(match.group(4))
    return 0.0


def wait_until(condition: Any, timeout_s: float = 30.0, what: str = "condition") -> None:
    """Block until `condition()` is true: for state that has no event to wait on (another process's state,
    a gauge). Checks often; fails the test after `timeout_s`."""
    import time

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        threading.Event().wait(0.01)


def long_request(n_waypoints: int = 24) -> dict[str, Any]:
    """A smooth path of `n_waypoints` through all six joints (longer paths hold a worker longer)."""
    t = np.linspace(0.0, 1.0, n_waypoints)
    rows = np.stack([0.8 * np.sin(2 * np.pi * (t + 0.1 * k)) for k in range(6)], axis=1)
    return {"waypoints": rows.round(6).tolist(), "jerk_weight": 0.5}
