"""The generic micro-batcher: batching, bounds, deadlines and failure isolation. Waits on events, never sleeps."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import pytest
from trajplan.errors import DeadlineExceeded, Overloaded, Unavailable
from trajplan.runtime.batcher import BatchFailed, MicroBatcher


def run(coroutine_fn: Callable[[], Awaitable[Any]]) -> Any:
    return asyncio.run(asyncio.wait_for(coroutine_fn(), 20))


@contextlib.asynccontextmanager
async def started(batcher: MicroBatcher[Any, Any]) -> AsyncIterator[MicroBatcher[Any, Any]]:
    """`batcher`, started, and stopped on the way out even when the test's assertions fail."""
    batcher.start()
    try:
        yield batcher
    finally:
        await batcher.stop()


class Model:
    """An async batch function that doubles its inputs; a pass can be held open on `gate`."""

    def __init__(self, gate: asyncio.Event | None = None) -> None:
        self.gate = gate
        self.batches: list[list[int]] = []
        self.entered = asyncio.Event()

    async def __call__(self, items: list[int]) -> list[int]:
        self.batches.append(list(items))
        self.entered.set()
        if self.gate is not None:
            await self.gate.wait()
        return [2 * x for x in items]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"max_batch_size": 0}, "max_batch_size"),
        ({"max_batch_size": 2.5}, "max_batch_size"),
        ({"max_wait_ms": -1.0}, "max_wait_ms"),
        ({"max_wait_ms": float("nan")}, "max_wait_ms"),
        ({"queue_size": 0}, "queue_size"),
        ({"queue_size": True}, "queue_size"),
    ],
)
def test_arguments_are_checked_at_construction(kwargs: dict[str, Any], message: str) -> None:
    args: dict[str, Any] = {"max_batch_size": 4, "max_wait_ms": 1.0, "queue_size": 8} | kwargs
    with pytest.raises(ValueError, match=message):
        MicroBatcher(Model(), **args)
    with pytest.raises(TypeError):
        MicroBatcher("not callable", max_batch_size=4, max_wait_ms=1.0, queue_size=8)  # type: ignore[arg-type]


def test_concurrent_items_share_batches_and_keep_their_order() -> None:
    # max_wait 0: the first item goes alone; the gate holds that pass open while nine more queue up, and they
    # leave in batches of at most four, in order.
    async def short_wait_body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        async with started(MicroBatcher(model, max_batch_size=4, max_wait_ms=0.0, queue_size=64)) as batcher:
            first = asyncio.ensure_future(batcher.submit(0))
            await model.entered.wait()
            tasks = [asyncio.ensure_future(batcher.submit(i)) for i in range(1, 10)]
            await asyncio.sleep(0)
            gate.set()
            assert await asyncio.gather(first, *tasks) == [2 * i for i in range(10)]
            assert model.batches[0] == [0]
            assert [len(b) for b in model.batches[1:]] == [4, 4, 1]
            assert [x for b in model.batches for x in b] == list(range(10))

    run(short_wait_body)


def test_a_full_batch_is_cut_without_waiting() -> None:
    async def body() -> None:
        model = Model()
        async with started(MicroBatcher(model, max_batch_size=3, max_wait_ms=60_000.0, queue_size=8)) as batcher:
            start = time.monotonic()
            assert await asyncio.gather(*(batcher.submit(i) for i in range(3))) == [0, 2, 4]
            assert time.monotonic() - start < 30  # cut by size, not by the minute-long wait
            assert model.batches == [[0, 1, 2]]

    run(body)


def test_full_queue_is_refused_with_overloaded() -> None:
    async def body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        depths: list[int] = []
        batcher = MicroBatcher(model, max_batch_size=1, max_wait_ms=0.0, queue_size=2, on_depth=depths.append)
        async with started(batcher):
            running = asyncio.ensure_future(batcher.submit(1))
            await model.entered.wait()  # item 1 is in the model, the queue is empty
            queued = [asyncio.ensure_future(batcher.submit(i)) for i in (2, 3)]
            await asyncio.sleep(0)
            assert batcher.depth == 2
            with pytest.raises(Overloaded):
                await batcher.submit(4)
            gate.set()
            assert await asyncio.gather(running, *queued) == [2, 4, 6]
            assert max(depths) == 2

    run(body)


def test_items_whose_deadline_passed_while_queued_are_dropped_before_the_call() -> None:
    async def body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        async with started(MicroBatcher(model, max_batch_size=8, max_wait_ms=0.0, queue_size=8)) as batcher:
            running = asyncio.ensure_future(batcher.submit(1))
            await model.entered.wait()
            expired = asyncio.ensure_future(batcher.submit(2, deadline=time.monotonic() - 1.0))
            alive = asyncio.ensure_future(batcher.submit(3, deadline=time.monotonic() + 60.0))
            await asyncio.sleep(0)
            gate.set()
            assert await running == 2 and await alive == 6
            with pytest.raises(DeadlineExceeded):
                await expired
            assert [2] not in model.batches and all(2 not in b for b in model.batches)

    run(body)


@pytest.mark.parametrize("failure", ["raises", "too_few", "too_many"])
def test_a_failing_batch_fails_every_item_and_the_batcher_keeps_serving(failure: str) -> None:
    async def body() -> None:
        gate = asyncio.Event()
        broken = {"on": True}

        async def model(items: list[int]) -> list[int]:
            await gate.wait()
            if broken["on"]:
                if failure == "raises":
                    raise ZeroDivisionError("model exploded")
                return [0] * (len(items) - 1 if failure == "too_few" else len(items) + 1)
            return [2 * x for x in items]

        async with started(MicroBatcher(model, max_batch_size=8, max_wait_ms=0.0, queue_size=8)) as batcher:
            tasks = [asyncio.ensure_future(batcher.submit(i)) for i in range(3)]
            await asyncio.sleep(0)
            gate.set()
            outcomes = await asyncio.gather(*tasks, return_exceptions=True)
            assert all(isinstance(o, BatchFailed) for o in outcomes), outcomes
            broken["on"] = False
            assert await batcher.submit(5) == 10

    run(body)


def test_stop_fails_queued_items_and_refuses_new_ones() -> None:
    async def body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        async with started(MicroBatcher(model, max_batch_size=1, max_wait_ms=0.0, queue_size=8)) as batcher:
            running = asyncio.ensure_future(batcher.submit(1))
            await model.entered.wait()
            queued = asyncio.ensure_future(batcher.submit(2))
            await asyncio.sleep(0)
            await batcher.stop()
            for task in (running, queued):
                with pytest.raises(Unavailable):
                    await task
            with pytest.raises(Unavailable):
                await batcher.submit(3)

    run(body)


def test_a_cancelled_caller_is_skipped() -> None:
    async def body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        async with started(MicroBatcher(model, max_batch_size=8, max_wait_ms=0.0, queue_size=8)) as batcher:
            running = asyncio.ensure_future(batcher.submit(1))
            await model.entered.wait()
            gone = asyncio.ensure_future(batcher.submit(2))
            kept = asyncio.ensure_future(batcher.submit(3))
            await asyncio.sleep(0)
            gone.cancel()
            gate.set()
            assert await running == 2 and await kept == 6
            assert all(2 not in b for b in model.batches)

    run(body)


def test_a_group_shares_one_batch_call_and_is_never_split() -> None:
    # The gate holds a first pass open while one single item and a group of three queue up behind it: with room
    # for four per batch, [single, group] is one call. Then two singles and a group of three: the group does not
    # fit beside both singles, so it goes whole into the next call rather than being split.
    async def body() -> None:
        gate = asyncio.Event()
        model = Model(gate)
        async with started(MicroBatcher(model, max_batch_size=4, max_wait_ms=0.0, queue_size=64)) as batcher:
            first = asyncio.ensure_future(batcher.submit(0))
            await model.entered.wait()
            single = asyncio.ensure_future(batcher.submit(1))
            group = asyncio.ensure_future(batcher.submit_many([2, 3, 4]))
            singles = [asyncio.ensure_future(batcher.submit(i)) for i in (5, 6)]
            second_group = asyncio.ensure_future(batcher.submit_many([7, 8, 9]))
            await asyncio.sleep(0)
            gate.set()
            assert await first == 0 and await single == 2
            assert await group == [4, 6, 8] and await second_group == [14, 16, 18]
            assert await asyncio.gather(*singles) == [10, 12]
            assert model.batches == [[0], [1, 2, 3, 4], [5, 6], [7, 8, 9]]

    run(body)


def test_a_group_larger_than_a_batch_is_refused() -> None:
    async def body() -> None:
        async with started(MicroBatcher(Model(), max_batch_size=2, max_wait_ms=0.0, queue_size=8)) as batcher:
            with pytest.raises(ValueError, match="max_batch_size=2"):
                await batcher.submit_many([1, 2, 3])
            with pytest.raises(ValueError, match="got 0"):
                await batcher.submit_many([])
            assert await batcher.submit_many([1, 2]) == [2, 4]

    run(body)
