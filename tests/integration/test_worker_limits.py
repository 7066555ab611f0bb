"""The SQP worker pool's resource bounds inside a real server: a worker over its memory ceiling is recycled after
its job (the reply delivered first, a restart with reason "memory" counted, the next plan served by its
successor), and one long plan cannot occupy every worker (long plans get at most workers - 1 of them, short
plans queued behind a waiting long one go ahead).

A long plan is made long without relying on the solver's speed: its worker is stopped with SIGSTOP while it holds
the plan, which is a plan that runs for as long as the test wants, then continued with SIGCONT."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from service_harness import REQUEST, RunningServer, long_request, metric_value, settings, wait_until

# long when long_plan_waypoints is 10. 96 waypoints plan in about 55 ms, so plan A is still running when the test
# stops its worker; 24 (10 ms) once finished first, in a full run beside two benchmark processes
LONG = long_request(96) | {"timeout_ms": 60_000}


def plan(server: RunningServer, request: dict = REQUEST) -> httpx.Response:
    return httpx.post(f"{server.rest_url}/plan", json=request, timeout=90)


def restarts(server: RunningServer, reason: str) -> float:
    text = httpx.get(f"{server.rest_url}/metrics").text
    return metric_value(text, "trajplan_worker_restarts_total", {"reason": reason})


# ---------------------------------------------------------------------------------------------- memory ceiling


@pytest.fixture(scope="module")
def tiny_ceiling() -> Iterator[RunningServer]:
    running = RunningServer(settings(worker_max_rss_mb=1.0)).start()  # every real worker is over 1 MiB
    yield running
    running.stop()


def test_a_worker_over_its_memory_ceiling_is_recycled_after_its_job(tiny_ceiling: RunningServer) -> None:
    pool = tiny_ceiling.service.pool
    assert pool.max_rss_bytes == 2**20
    (first,) = pool.pids()
    response = plan(tiny_ceiling)
    assert response.status_code == 200, response.text  # the job finished and replied before the recycle
    wait_until(lambda: restarts(tiny_ceiling, "memory") == 1, what="the worker to be recycled for memory")
    assert restarts(tiny_ceiling, "crash") == 0 and restarts(tiny_ceiling, "deadline") == 0
    assert first not in pool.pids()
    response = plan(tiny_ceiling)  # waits in the queue for the successor, which plans it
    assert response.status_code == 200, response.text
    wait_until(lambda: restarts(tiny_ceiling, "memory") == 2, what="the successor to be recycled in turn")
    assert pool.restarts == 2


# ---------------------------------------------------------------------------------------------- fair share


@pytest.fixture(scope="module")
def two_workers() -> Iterator[RunningServer]:
    running = RunningServer(settings(workers=2, long_plan_waypoints=10)).start()
    yield running
    running.stop()


def test_short_plans_complete_while_a_long_plan_holds_a_worker(two_workers: RunningServer) -> None:
    """Long plan A holds one worker (stopped); long plan B must wait for the long lane (1 of 2 workers) instead
    of taking the other worker, so short plans sent meanwhile are served by it. Then A and B both finish."""
    pool = two_workers.service.pool
    assert pool.long_slots == 1
    with ThreadPoolExecutor(max_workers=2) as executor:
        first = executor.submit(plan, two_workers, LONG)
        wait_until(lambda: pool.busy_workers == 1, what="a worker to take long plan A")
        (held,) = pool.busy_pids()
        os.kill(held, signal.SIGSTOP)
        try:
            second = executor.submit(plan, two_workers, LONG)
            wait_until(lambda: pool.depth == 1, what="long plan B to wait for the long lane")
            for _ in range(3):
                response = plan(two_workers)
                assert response.status_code == 200, response.text
            assert not first.done() and not second.done()
            assert pool.depth == 1 and pool.running_long == 1 and pool.busy_pids() == [held]
        finally:
            os.kill(held, signal.SIGCONT)
        for future in (first, second):
            response = future.result(90)
            assert response.status_code == 200, response.text
    assert pool.depth == 0 and pool.running_long == 0
    # The default ceiling (2 GiB) recycled nothing here: every worker is the one that started.
    assert restarts(two_workers, "memory") == 0 and held in pool.pids()
    assert all(rss is not None and 0 < rss < 2 * 2**30 for rss in pool.worker_rss_bytes().values())


# ---------------------------------------------------------------------------------------------- many shapes


@pytest.fixture(scope="module")
def one_worker() -> Iterator[RunningServer]:
    running = RunningServer(settings(workers=1)).start()
    yield running
    running.stop()


def test_many_distinct_path_lengths_keep_worker_memory_flat(one_worker: RunningServer) -> None:
    """The engine keeps nothing per path length: 40 distinct lengths (the first engine cached a solver for each,
    +8 GB over 25..100 waypoints) leave the worker's resident memory within 100 MiB of where it was."""
    assert plan(one_worker, long_request(8)).status_code == 200
    (before,) = one_worker.service.pool.worker_rss_bytes().values()
    for length in range(10, 90, 2):
        assert plan(one_worker, long_request(length) | {"timeout_ms": 60_000}).status_code == 200
    (after,) = one_worker.service.pool.worker_rss_bytes().values()
    assert before is not None and after is not None
    assert after - before < 100 * 2**20, f"worker RSS grew from {before / 2**20:.0f} to {after / 2**20:.0f} MiB"
