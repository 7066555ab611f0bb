"""`trajplan serve` as a real process: it reports its ports, serves, and on SIGTERM reports not ready, refuses new
requests, finishes the one in flight, and exits 0."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from service_harness import REQUEST, long_request, metric_value, wait_until

SERVING = re.compile(r"serving REST on http://([\d.]+):(\d+) and gRPC on [\d.]+:(\d+)")


@pytest.fixture
def served() -> Iterator[tuple[subprocess.Popen[str], str, list[str]]]:
    env = os.environ | {"TRAJPLAN_WORKERS": "1", "TRAJPLAN_GRACE_PERIOD_S": "30",
                        "TRAJPLAN_WARM_START_MODEL": "false"}
    command = [sys.executable, "-m", "trajplan.cli", "serve", "--host", "127.0.0.1", "--http-port", "0",
               "--grpc-port", "0"]
    process = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    lines: list[str] = []
    found: dict[str, str] = {}
    started = threading.Event()

    def read() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            lines.append(line)
            match = SERVING.search(line)
            if match:
                found["url"] = f"http://{match.group(1)}:{match.group(2)}"
                started.set()
        started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(90) and "url" in found, "".join(lines)
        yield process, found["url"], lines
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(30)
        reader.join(10)


def test_sigterm_drains_in_flight_requests_and_exits_zero(served) -> None:
    process, url, lines = served
    assert httpx.get(f"{url}/readyz").status_code == 200
    assert httpx.post(f"{url}/plan", json=REQUEST, timeout=60).status_code == 200

    with ThreadPoolExecutor(max_workers=1) as executor:
        # 400 waypoints: seconds of SQP (stopped at its 10 s deadline at the latest) keep it in flight past the signal.
        held = executor.submit(httpx.post, f"{url}/plan", json=long_request(400), timeout=60)

        def in_flight() -> bool:
            return metric_value(httpx.get(f"{url}/metrics").text, "trajplan_inflight_requests") == 1

        wait_until(in_flight, what="the long request to be in flight")
        process.send_signal(signal.SIGTERM)
        wait_until(lambda: any("shutting down" in line for line in lines), what="the drain to start")
        ready = httpx.get(f"{url}/readyz")
        assert ready.status_code == 503 and ready.json()["draining"] is True
        refused = httpx.post(f"{url}/plan", json=REQUEST, timeout=60)
        assert refused.status_code == 503
        response = held.result(60)

    assert response.status_code == 200, response.text
    assert len(response.json()["waypoint_times"]) == 400
    assert process.wait(60) == 0, "".join(lines)
    log = "".join(lines)
    assert "Traceback" not in log, log
    with pytest.raises(httpx.ConnectError):
        httpx.get(f"{url}/livez")
