"""End-to-end REST latency of `trajplan serve` (a script, not a test).

    python bench/service_latency.py [--requests 300] [--waypoints 12] [--rate 50 --duration 10]

Starts `trajplan serve` on free ports (settings from TRAJPLAN_* variables as usual), prints the time from launch
to /readyz 200, then the median / p90 / p99 latency of sequential plans over one keep-alive connection, and, with
--rate, of an open-loop load at that many requests per second.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
from trajplan.core.paths import random_walk
from trajplan.core.robot import DEFAULT_ROBOT, RobotProfile, load_profile

# Clients that care about latency disable Nagle's algorithm; without it, a request written as headers then body
# waits for the server's delayed ACK (40 ms on Linux).
NODELAY = [(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]
SERVING = re.compile(r"serving REST on (http://[\d.]+:\d+)")


def request(profile: RobotProfile, n_waypoints: int, seed: int) -> dict[str, Any]:
    """A plan request body: the project's random walk (`trajplan.core.paths.random_walk`) inside the profile's
    position limits, seeded, jerk_weight 0.5."""
    waypoints = random_walk(profile, n_waypoints, np.random.default_rng(seed))
    return {"waypoints": waypoints.round(6).tolist(), "jerk_weight": 0.5}


def percentiles(samples_ms: list[float]) -> str:
    p50, p90, p99 = np.percentile(samples_ms, [50, 90, 99])
    worst = max(samples_ms)
    return f"median {p50:.2f} ms, p90 {p90:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms (n={len(samples_ms)})"


async def open_loop(url: str, bodies: list[dict[str, Any]], rate: float, duration_s: float) -> tuple[list[float], int]:
    latencies: list[float] = []
    errors = 0
    transport = httpx.AsyncHTTPTransport(socket_options=NODELAY, limits=httpx.Limits(max_connections=200))
    async with httpx.AsyncClient(base_url=url, timeout=30, transport=transport) as client:

        async def one(body: dict[str, Any]) -> None:
            nonlocal errors
            start = time.perf_counter()
            try:
                response = await client.post("/plan", json=body)
                ok = response.status_code == 200
            except httpx.HTTPError:
                ok = False
            if ok:
                latencies.append((time.perf_counter() - start) * 1e3)
            else:
                errors += 1

        tasks = []
        begin = time.perf_counter()
        for i in range(int(rate * duration_s)):
            delay = begin + i / rate - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)  # pacing the load generator, not synchronisation
            tasks.append(asyncio.ensure_future(one(bodies[i % len(bodies)])))
        await asyncio.gather(*tasks)
    return latencies, errors


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--requests", type=int, default=300)
    parser.add_argument("--waypoints", type=int, default=12)
    parser.add_argument("--rate", type=float, default=0.0, help="also run an open-loop load at this rate [1/s]")
    parser.add_argument("--duration", type=float, default=10.0, help="open-loop duration [s]")
    args = parser.parse_args()

    launched = time.perf_counter()
    with served() as url:
        if url is None:
            print("server did not start", file=sys.stderr)
            return 1
        gen3 = load_profile(DEFAULT_ROBOT)
        bodies = [request(gen3, args.waypoints, seed) for seed in range(50)]
        ready_s, latencies, stages = _sequential(url, bodies, args.requests, launched)
        print(f"time to ready: {ready_s:.2f} s")
        print(f"{args.waypoints}-waypoint plan, sequential, REST end to end: {percentiles(latencies)}")
        print(f"  server timings_ms.total median {statistics.median(stages['total']):.2f} ms, "
              f"sqp median {statistics.median(stages['sqp']):.2f} ms")
        print("  server stages, median ms: " + ", ".join(f"{k} {statistics.median(v):.2f}" for k, v in stages.items()))
        if args.rate > 0:
            loaded, errors = asyncio.run(open_loop(url, bodies, args.rate, args.duration))
            print(f"open loop {args.rate:g} req/s for {args.duration:g} s: {percentiles(loaded)}, errors {errors}")
        print(json.dumps({"ready_s": ready_s, "p50_ms": float(np.percentile(latencies, 50)),
                          "p90_ms": float(np.percentile(latencies, 90)),
                          "p99_ms": float(np.percentile(latencies, 99))}))
        return 0


@contextlib.contextmanager
def served() -> Iterator[str | None]:
    """`trajplan serve` on free ports (settings from TRAJPLAN_* variables) for the block: its REST URL, or None
    when it did not start; stopped with SIGTERM (killed after 60 s) at the end."""
    process = subprocess.Popen(
        [sys.executable, "-m", "trajplan.cli", "serve", "--http-port", "0", "--grpc-port", "0"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=os.environ.copy(),
    )
    try:
        yield _announced_url(process)
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(60)
        except subprocess.TimeoutExpired:
            process.kill()


def _announced_url(process: subprocess.Popen[str]) -> str | None:
    """The REST URL `trajplan serve` announces on stderr (None if it exits or 120 s pass first); its error lines
    are echoed."""
    found: dict[str, str] = {}
    announced = threading.Event()

    def read() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            match = SERVING.search(line)
            if match:
                found["url"] = match.group(1)
                announced.set()
            if "ERROR" in line or "Traceback" in line:
                sys.stderr.write(line)
        announced.set()

    threading.Thread(target=read, daemon=True).start()
    announced.wait(120)
    return found.get("url")


def _sequential(url: str, bodies: list[dict[str, Any]], count: int,
                launched: float) -> tuple[float, list[float], dict[str, list[float]]]:
    """Wait for /readyz, warm up on 10 bodies, then `count` plans one after another over one connection: the
    time from `launched` (perf_counter [s]) to ready [s], each plan's latency [ms] and the server's timings_ms
    per stage."""
    latencies: list[float] = []
    stages: dict[str, list[float]] = {}
    with httpx.Client(base_url=url, timeout=30, transport=httpx.HTTPTransport(socket_options=NODELAY)) as client:
        while client.get("/readyz").status_code != 200:
            time.sleep(0.05)
        ready_s = time.perf_counter() - launched
        for body in bodies[:10]:  # warm-up: first requests of each connection and code path
            client.post("/plan", json=body).raise_for_status()
        for i in range(count):
            start = time.perf_counter()
            response = client.post("/plan", json=bodies[i % len(bodies)])
            latencies.append((time.perf_counter() - start) * 1e3)
            response.raise_for_status()
            for key, value in response.json()["timings_ms"].items():
                stages.setdefault(key, []).append(value)
    return ready_s, latencies, stages


if __name__ == "__main__":
    raise SystemExit(main())
