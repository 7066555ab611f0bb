"""A real overload: while a long plan holds the server's one admission slot, a plan is refused with 503 /
RESOURCE_EXHAUSTED and the server's retry delay (1 s); a client retrying waits that delay, not its own default,
and gets its plan once the long one is done.

A real server made to overload (not a stand-in server) because that is what a client meets: the long plan is
held in flight by its own deadline (3 s of a 400-waypoint SQP that needs about 9 s here), the test waits on the
server's in-flight gauge rather than sleeping."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from trajplan_client import Overloaded, PlanRequest, RetryPolicy
from trajplan_client.retry import NO_RETRY

from tests.integration.service_harness import long_request, metric_value, wait_until

REQUEST = PlanRequest(waypoints=[[0] * 6, [0.5] * 6], jerk_weight=0.5)
HOLD_MS = 3000.0
RETRY_AFTER_S = 1.0  # the server's TRAJPLAN_RETRY_AFTER_S (conftest)


def _metric(server, name: str, **labels: str) -> float:
    return metric_value(httpx.get(f"{server.rest_url}/metrics").text, name, labels)


def test_overload_is_retried_after_the_servers_retry_after(client, server) -> None:
    held_request = long_request(400) | {"timeout_ms": HOLD_MS}
    with ThreadPoolExecutor(max_workers=1) as executor:
        held = executor.submit(httpx.post, f"{server.rest_url}/plan", json=held_request, timeout=60)
        wait_until(lambda: _metric(server, "trajplan_inflight_requests") == 1, what="the long plan to be in flight")

        with pytest.raises(Overloaded) as refused:
            client("plan", REQUEST, retry=NO_RETRY)
        assert refused.value.retry_after_s == RETRY_AFTER_S
        assert refused.value.status in (503, "RESOURCE_EXHAUSTED")

        rejected = _metric(server, "trajplan_rejections_total", reason="overloaded")
        start = time.monotonic()
        # A default delay of 10 ms: a client that ignored Retry-After would spend its 10 attempts in 0.1 s.
        plan = client("plan", REQUEST, retry=RetryPolicy(max_attempts=10, default_delay_s=0.01))
        elapsed = time.monotonic() - start
        assert held.result(60).status_code == 200

    refusals = _metric(server, "trajplan_rejections_total", reason="overloaded") - rejected
    assert refusals >= 1, "the retrying client was never refused: the long plan was not in flight"
    assert elapsed >= refusals * RETRY_AFTER_S
    assert plan.status in ("optimal", "feasible")


def test_a_retry_wait_is_capped_by_the_policy() -> None:
    policy = RetryPolicy(max_attempts=3, default_delay_s=0.5, max_delay_s=2.0)
    assert policy.delay_s(1, Overloaded("full", retry_after_s=60)) == 2.0
    assert policy.delay_s(2, Overloaded("full")) == 0.5
    assert policy.delay_s(3, Overloaded("full", retry_after_s=1)) is None
    with pytest.raises(ValueError, match="max_attempts"):
        RetryPolicy(max_attempts=0)
