"""`trajplan serve` as a real process: it reports its ports, serves, and on SIGTERM reports not ready, refuses new
requests, finishes the one in flight, and exits 0."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from service_harness import REQUEST, ServedProcess, long_request, metric_value, serve_process, wait_until


@pytest.fixture
def served() -> Iterator[ServedProcess]:
    env = {"TRAJPLAN_WORKERS": "1", "TRAJPLAN_GRACE_PERIOD_S": "30", "TRAJPLAN_WARM_START_MODEL": "false"}
    with serve_process(env) as served:
        yield served


def test_sigterm_drains_in_flight_requests_and_exits_zero(served: ServedProcess) -> None:
    process, url, lines = served.process, served.rest_url, served.lines
    assert httpx.get(f"{url}/readyz").status_code == 200
    assert httpx.post(f"{url}/plan", json=REQUEST, timeout=60).status_code == 200

    with ThreadPoolExecutor(max_workers=1) as executor:
        # 1,000 waypoints: about a second of SQP (stopped at its 10 s deadline at the latest) keeps it in flight past
        # the signal.
        held = executor.submit(httpx.post, f"{url}/plan", json=long_request(1000), timeout=60)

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
    assert len(response.json()["waypoint_times"]) == 1000
    assert process.wait(60) == 0, "".join(lines)
    log = "".join(lines)
    assert "Traceback" not in log, log
    with pytest.raises(httpx.ConnectError):
        httpx.get(f"{url}/livez")
