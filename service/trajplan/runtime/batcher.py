"""A generic asyncio micro-batcher: callers submit single items, an injected async function gets them in batches.

It knows nothing of models or protocols. A batch is cut when `max_batch_size` items wait or `max_wait_ms` after
the first of them arrived; batches run one at a time (items arriving meanwhile form the next batch). `submit_many`
queues a group of items that always share one batch call (a group is never split; one that does not fit the batch
being cut waits for the next). The queue is bounded (full → `Overloaded`; a group counts once); items whose
deadline passed while queued are dropped before the call (`DeadlineExceeded`); a batch function that raises, or
returns a wrong number of outputs, fails every item of its batch and the batcher keeps serving.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import deque
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

from trajplan.errors import DeadlineExceeded, Overloaded, TrajplanError, Unavailable

T = TypeVar("T")
R = TypeVar("R")

log = logging.getLogger(__name__)


class BatchFailed(TrajplanError):
    """The batch function failed for the batch this item was in."""

    kind = "internal"


@dataclass
class _Item(Generic[T, R]):
    values: list[T]  # one submit's value, or a submit_many group: always in the same batch call
    deadline: float | None  # time.monotonic() [s]
    future: asyncio.Future[list[R]]


class MicroBatcher(Generic[T, R]):
    """Batches `submit` calls into calls of `batch_fn(items) -> outputs` (one output per item, same order).

    on_batch(size) is called before every batch function call and on_depth(n) whenever the queue length changes
    (hooks for metrics). Start with `start()` inside a running event loop, stop with `stop()`.
    """

    def __init__(
        self,
        batch_fn: Callable[[list[T]], Awaitable[Sequence[R]]],
        *,
        max_batch_size: int,
        max_wait_ms: float,
        queue_size: int,
        on_batch: Callable[[int], None] | None = None,
        on_depth: Callable[[int], None] | None = None,
    ) -> None:
        if not callable(batch_fn):
            raise TypeError("batch_fn must be callable")
        if isinstance(max_batch_size, bool) or not isinstance(max_batch_size, int) or max_batch_size < 1:
            raise ValueError(f"max_batch_size must be an integer ≥ 1, got {max_batch_size!r}")
        if isinstance(max_wait_ms, bool) or not isinstance(max_wait_ms, (int, float)) or not max_wait_ms >= 0:
            raise ValueError(f"max_wait_ms must be a number ≥ 0, got {max_wait_ms!r}")
        if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
            raise ValueError(f"queue_size must be an integer ≥ 1, got {queue_size!r}")
        self._batch_fn = batch_fn
        self.max_batch_size = max_batch_size
        self.max_wait_s = float(max_wait_ms) / 1e3
        self.queue_size = queue_size
        self._on_batch = on_batch
        self._on_depth = on_depth
        self._queue: deque[_Item[T, R]] = deque()
        self._arrived: asyncio.Event | None = None
        self._task: asyncio.Task[None] | None = None
        self._closed = False

    @property
    def depth(self) -> int:
        """Submissions (single items or groups) waiting for a batch (not counting the batch being computed)."""
        return len(self._queue)

    def start(self) -> None:
        if self._task is not None:
            raise RuntimeError("batcher already started")
        self._arrived = asyncio.Event()
        self._task = asyncio.get_running_loop().create_task(self._run(), name="micro-batcher")

    async def stop(self) -> None:
        """Stop batching; items still queued fail with `Unavailable`."""
        self._closed = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        while self._queue:
            item = self._queue.popleft()
            if not item.future.done():
                item.future.set_exception(Unavailable("the service is shutting down"))
        self._depth_changed()

    async def submit(self, value: T, deadline: float | None = None) -> R:
        """Queue `value` and wait for its output. deadline: time.monotonic() [s] after which it is dropped."""
        return (await self._enqueue([value], deadline))[0]

    async def submit_many(self, values: Sequence[T], deadline: float | None = None) -> list[R]:
        """Queue 1 to `max_batch_size` values that go into one batch call together; wait for their outputs (same
        order). deadline: as for `submit`. Raises ValueError for an empty or too large group."""
        if not 1 <= len(values) <= self.max_batch_size:
            raise ValueError(f"a group holds 1 to max_batch_size={self.max_batch_size} values, got {len(values)}")
        return await self._enqueue(list(values), deadline)

    async def _enqueue(self, values: list[T], deadline: float | None) -> list[R]:
        if self._closed or self._task is None or self._arrived is None:
            raise Unavailable("the batcher is not running")
        if len(self._queue) >= self.queue_size:
            raise Overloaded(f"inference queue full ({self.queue_size} waiting)")
        future: asyncio.Future[list[R]] = asyncio.get_running_loop().create_future()
        self._queue.append(_Item(values, deadline, future))
        self._depth_changed()
        self._arrived.set()
        return await future

    def _depth_changed(self) -> None:
        if self._on_depth is not None:
            self._on_depth(len(self._queue))

    async def _run(self) -> None:
        assert self._arrived is not None
        loop = asyncio.get_running_loop()
        while True:
            while not self._queue:
                self._arrived.clear()
                await self._arrived.wait()
            # Wait for the batch to fill, at most max_wait after the oldest item started waiting here.
            cut_at = loop.time() + self.max_wait_s
            while self._queued_values() < self.max_batch_size:
                remaining = cut_at - loop.time()
                if remaining <= 0:
                    break
                self._arrived.clear()
                try:
                    await asyncio.wait_for(self._arrived.wait(), remaining)
                except TimeoutError:
                    break
            batch = self._take_batch()
            if batch:
                await self._call(batch)

    def _queued_values(self) -> int:
        return sum(len(item.values) for item in self._queue)

    def _take_batch(self) -> list[_Item[T, R]]:
        """The next batch: queued items in order while their values fit in max_batch_size (a group that does
        not fit stays first in the queue for the next batch)."""
        now = time.monotonic()
        batch: list[_Item[T, R]] = []
        size = 0
        while self._queue and size + len(self._queue[0].values) <= self.max_batch_size:
            item = self._queue.popleft()
            if item.future.done():  # the caller gave up (cancelled)
                continue
            if item.deadline is not None and now >= item.deadline:
                item.future.set_exception(DeadlineExceeded("deadline passed while waiting for inference"))
                continue
            batch.append(item)
            size += len(item.values)
        self._depth_changed()
        return batch

    async def _call(self, batch: list[_Item[T, R]]) -> None:
        values = [value for item in batch for value in item.values]
        if self._on_batch is not None:
            self._on_batch(len(values))
        try:
            outputs = await self._batch_fn(values)
            if len(outputs) != len(values):
                raise BatchFailed(f"batch function returned {len(outputs)} outputs for {len(values)} inputs")
        except asyncio.CancelledError:
            for item in batch:
                if not item.future.done():
                    item.future.set_exception(Unavailable("the service is shutting down"))
            raise
        except Exception as exc:
            log.exception("batch of %d failed", len(batch))
            error = exc if isinstance(exc, BatchFailed) else BatchFailed(f"batch function failed: {exc!r}")
            for item in batch:
                if not item.future.done():
                    item.future.set_exception(error)
            return
        start = 0
        for item in batch:
            if not item.future.done():
                item.future.set_result(list(outputs[start : start + len(item.values)]))
            start += len(item.values)
