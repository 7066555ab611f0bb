"""Open-loop load: requests start at fixed intended times whatever the server does; latency counts from then.

A closed-loop client (send, wait, send) slows down with the server and so never sees the queue it would have
built ("coordinated omission"). Here request i is due at `start + i / rate`; it is launched at that instant
without waiting for earlier ones, and its latency is `done - intended`, so time spent waiting behind a slow
server (or behind a late client) is counted. Each run is bounded: `count` requests, each cut off after
`timeout_s`, so a run ends by `count / rate + timeout_s` at the latest.

The sender is injected (`send(i) -> (ok, status, sent_at)`, sent_at the loop time [s] the request's bytes left,
or None for "when the call began"), so this module knows nothing of HTTP or gRPC.

The client can fall behind its own schedule (its CPU saturated, its event loop stalled, every connection busy):
then a request leaves later than intended and its latency includes the client's own delay. Each request's
schedule lag (sent - intended) is recorded, and `summarize` flags a run whose lag p99 exceeds `late_ms` as
`behind_schedule`, so such a run is reported as the client's limit, not as the server's latency.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import math
from collections import Counter
from collections.abc import Awaitable, Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

Sender = Callable[[int], Awaitable[tuple[bool, str, float | None]]]

MAX_REQUESTS_PER_RUN = 200_000
LATE_MS = 10.0  # a request sent more than this after its intended time [ms] is late
OVERFLOW = "client_overflow"
TIMEOUT = "timeout"


@dataclass(frozen=True)
class Outcome:
    """One request. Times [s] are relative to the run's start (the first request's intended send time)."""

    index: int
    intended_s: float
    sent_s: float  # when its bytes left (or its call began)
    done_s: float
    ok: bool
    status: str

    @property
    def latency_s(self) -> float:
        """Completion minus intended send time [s]: includes any client lag and all server queueing."""
        return self.done_s - self.intended_s


def request_count(rate: float, duration_s: float) -> int:
    """Requests in a run of `duration_s` [s] at `rate` [1/s]; refuses runs above MAX_REQUESTS_PER_RUN."""
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"rate must be a positive number, got {rate}")
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration must be a positive number of seconds, got {duration_s}")
    count = max(1, round(rate * duration_s))
    if count > MAX_REQUESTS_PER_RUN:
        raise ValueError(f"{count} requests in one run; the limit is {MAX_REQUESTS_PER_RUN}")
    return count


async def run_open_loop(
    send: Sender,
    count: int,
    rate: float,
    *,
    timeout_s: float = 10.0,
    max_in_flight: int = 1024,
) -> list[Outcome]:
    """Send `count` requests at `rate` [1/s], open loop; returns their outcomes in index order.

    Python's cyclic garbage collector is paused for the run (a full collection over a run's objects stalls the
    loop for ~20 ms, which made every request due meanwhile late); the run is bounded, so is its garbage.

    A request that cannot start because `max_in_flight` are outstanding is not delayed (that would close the
    loop): it is recorded at once as an error with status `client_overflow`. A request still running after
    `timeout_s` [s] is cancelled and recorded with status `timeout`; an exception from `send` becomes an error
    whose status is the exception's class name.
    """
    if count < 1 or count > MAX_REQUESTS_PER_RUN:
        raise ValueError(f"count must be in 1..{MAX_REQUESTS_PER_RUN}, got {count}")
    if rate <= 0 or timeout_s <= 0 or max_in_flight < 1:
        raise ValueError("rate and timeout_s must be positive and max_in_flight at least 1")
    loop = asyncio.get_running_loop()
    start = loop.time()
    outcomes: list[Outcome | None] = [None] * count
    in_flight = 0

    async def one(index: int, intended: float) -> None:
        nonlocal in_flight
        sent = loop.time()
        try:
            async with asyncio.timeout(timeout_s):
                ok, status, sent_at = await send(index)
            sent = sent if sent_at is None else sent_at
        except TimeoutError:
            ok, status = False, TIMEOUT
        except Exception as exc:  # noqa: BLE001 - any failure of one request is that request's error
            ok, status = False, type(exc).__name__
        finally:
            in_flight -= 1
        outcomes[index] = Outcome(index, intended - start, sent - start, loop.time() - start, ok, status)

    tasks = []
    with _gc_paused():
        for index in range(count):
            intended = start + index / rate
            delay = intended - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            if in_flight >= max_in_flight:
                now = loop.time() - start
                outcomes[index] = Outcome(index, intended - start, now, now, False, OVERFLOW)
                continue
            in_flight += 1
            tasks.append(asyncio.create_task(one(index, intended)))
        await asyncio.gather(*tasks)
    return [outcome for outcome in outcomes if outcome is not None]


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector (if it was on), collect once afterwards."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
            gc.collect()


def percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    """Nearest-rank percentile: the smallest value with at least q% of the values at or below it."""
    array = np.sort(np.asarray(values, dtype=float))
    if array.size == 0:
        raise ValueError("no values")
    rank = max(1, math.ceil(q / 100.0 * array.size))
    return float(array[rank - 1])


def summarize(outcomes: Sequence[Outcome], rate: float, late_ms: float = LATE_MS) -> dict[str, Any]:
    """The contract's summary of one run, plus diagnostics.

    `latency_ms` {p50, p90, p99, max} is over the successful requests (nearest-rank percentiles; null when
    none succeeded). `throughput_rps` is successful requests per second of wall time from the first intended
    send to the last completion. `schedule_lag_ms` {p50, p99, max} is how late the client itself sent (sent -
    intended); `sent_late` counts requests more than `late_ms` late, and `behind_schedule` is true when the lag
    p99 exceeds `late_ms`: the load generator, not only the server, then set the latencies.
    """
    sent = len(outcomes)
    ok = [o for o in outcomes if o.ok]
    latencies = np.array([o.latency_s for o in ok]) * 1e3
    lags = np.array([o.sent_s - o.intended_s for o in outcomes]) * 1e3
    span = max((o.done_s for o in outcomes), default=0.0)
    lag = _quantiles(lags, ("p50", "p99"))
    return {
        "offered_rps": rate,
        "sent": sent,
        "ok": len(ok),
        "errors": sent - len(ok),
        "error_kinds": dict(Counter(o.status for o in outcomes if not o.ok)),
        "throughput_rps": len(ok) / span if span > 0 else 0.0,
        "wall_s": span,
        "latency_ms": _quantiles(latencies, ("p50", "p90", "p99"), mean=True),
        "schedule_lag_ms": lag,
        "late_ms": late_ms,
        "sent_late": int(np.count_nonzero(lags > late_ms)),
        "behind_schedule": lag["p99"] is not None and lag["p99"] > late_ms,
    }


def _quantiles(values: np.ndarray, names: Sequence[str], mean: bool = False) -> dict[str, float | None]:
    """{name: nearest-rank percentile} for names "pNN", plus "max" (and "mean"); None for each when empty."""
    keys = [*names, "max", *(["mean"] if mean else [])]
    if values.size == 0:
        return dict.fromkeys(keys)
    result: dict[str, float | None] = {name: percentile(values, float(name[1:])) for name in names}
    result["max"] = float(values.max())
    if mean:
        result["mean"] = float(values.mean())
    return result


def passes(summary: dict[str, Any], p99_bound_ms: float) -> bool:
    """True when a run had no errors, its p99 latency was at most `p99_bound_ms`, and the client kept to its
    schedule (a rate the load generator could not offer is not a rate the server held)."""
    p99 = summary["latency_ms"]["p99"]
    on_time = not summary.get("behind_schedule", False)
    return summary["errors"] == 0 and p99 is not None and p99 <= p99_bound_ms and on_time
