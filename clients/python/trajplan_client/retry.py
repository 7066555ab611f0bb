"""Retries of a call the server could not take now (HTTP 503, gRPC RESOURCE_EXHAUSTED / UNAVAILABLE), waiting
what the server asked for (`Retry-After`), a bounded number of times."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TypeVar

from trajplan_client.errors import RetryableError

T = TypeVar("T")


@dataclass(frozen=True)
class RetryPolicy:
    """`max_attempts` calls at most (1: never retry). Before each retry the client waits the server's
    `Retry-After` [s], or `default_delay_s` when it gave none, but never more than `max_delay_s`."""

    max_attempts: int = 3
    default_delay_s: float = 1.0
    max_delay_s: float = 30.0

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be at least 1, got {self.max_attempts}")
        if not 0 <= self.default_delay_s <= self.max_delay_s:
            raise ValueError("need 0 <= default_delay_s <= max_delay_s")

    def delay_s(self, attempt: int, error: RetryableError) -> float | None:
        """Seconds to wait before attempt `attempt + 1` after `error` ended attempt `attempt` (1-based), or None
        when no attempt is left."""
        if attempt >= self.max_attempts:
            return None
        asked = error.retry_after_s if error.retry_after_s is not None else self.default_delay_s
        return min(asked, self.max_delay_s)


NO_RETRY = RetryPolicy(max_attempts=1)


def call_with_retries(policy: RetryPolicy, call: Callable[[], T]) -> T:
    """`call()`, retried after a RetryableError as `policy` says; the last error is raised."""
    attempt = 1
    while True:
        try:
            return call()
        except RetryableError as error:
            delay = policy.delay_s(attempt, error)
            if delay is None:
                raise
        time.sleep(delay)
        attempt += 1


async def call_with_retries_async(policy: RetryPolicy, call: Callable[[], Awaitable[T]]) -> T:
    """`await call()`, retried after a RetryableError as `policy` says; the last error is raised."""
    attempt = 1
    while True:
        try:
            return await call()
        except RetryableError as error:
            delay = policy.delay_s(attempt, error)
            if delay is None:
                raise
        await asyncio.sleep(delay)
        attempt += 1
