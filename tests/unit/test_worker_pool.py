"""The SQP worker pool's dispatch, queue, retry, deadlines and shutdown, with stand-in workers: no process is
started. Each stand-in is the far end of a real duplex pipe, driven by the test on the same event loop, so the
pool reads it exactly as it reads a worker process (its replies, its end-of-file when it dies). The tests wait on
the messages the stand-ins receive and on the callers' futures; the deadline tests wait on the pool's own timers
(tens of milliseconds)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import multiprocessing
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from multiprocessing.connection import Connection
from types import SimpleNamespace
from typing import Any

import pytest
from trajplan.errors import DeadlineExceeded, InfeasibleProblem, Overloaded, TrajplanError, Unavailable
from trajplan.runtime.workers import WorkerPool

_PIDS = itertools.count(1_000_000)
WAIT_S = 10.0  # a bound on every wait for an event: a hang fails the test instead of the suite's timeout


def run(coroutine_fn: Callable[[], Awaitable[Any]]) -> Any:
    return asyncio.run(asyncio.wait_for(coroutine_fn(), 20))


async def within(awaitable: Awaitable[Any]) -> Any:
    return await asyncio.wait_for(awaitable, WAIT_S)


class FakeWorker:
    """A worker 'process' for the pool: `conn` is the worker's end of the pipe. What the pool sends arrives in
    `inbox` (None: asked to exit, which it does); the test sends what a worker would (`ready`, `reply`, `fail`)
    or ends it (`die`: the pipe closes, as when a process is killed). `kill` and `join` may be called from the
    pool's reaper thread."""

    def __init__(self, index: int, conn: Connection) -> None:
        self.index = index
        self.conn = conn
        self.pid: int | None = next(_PIDS)
        self.exitcode: int | None = None
        self.inbox: asyncio.Queue[Any] = asyncio.Queue()
        self.killed = asyncio.Event()
        self.asked_to_exit = False
        self._exited = threading.Event()
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(conn.fileno(), self._readable)

    # -- the process interface the pool uses

    def kill(self) -> None:
        self._loop.call_soon_threadsafe(self._exit, -9, True)

    def join(self, timeout: float | None = None) -> None:
        self._exited.wait(timeout)

    def is_alive(self) -> bool:
        return not self._exited.is_set()

    # -- the test's side

    def ready(self) -> None:
        self.conn.send(("ready", 1.0))

    async def job(self) -> tuple[int, Any, Any]:
        """The next job the pool sends this worker: (job id, problem, options)."""
        message = await within(self.inbox.get())
        assert message is not None, f"worker {self.index} was asked to exit, not sent a job"
        return message

    def reply(self, job_id: int, result: Any, rss_bytes: int = 1 << 20) -> None:
        self.conn.send((job_id, True, result, rss_bytes))

    def fail(self, job_id: int, error: TrajplanError) -> None:
        self.conn.send((job_id, False, error.to_dict(), 1 << 20))

    def die(self) -> None:
        self._exit(-9, False)

    def received_nothing(self) -> bool:
        return self.inbox.empty()

    # -- internals

    def _readable(self) -> None:
        try:
            while self.conn.poll():
                message = self.conn.recv()
                self.inbox.put_nowait(message)
                if message is None:
                    self.asked_to_exit = True
                    self._exit(0, False)
                    return
        except (EOFError, OSError):  # the pool closed its end
            self._exit(0, False)

    def _exit(self, code: int, killed: bool) -> None:
        if killed:
            self.killed.set()
        if self._exited.is_set():
            return
        self.exitcode = code
        self._loop.remove_reader(self.conn.fileno())
        self.conn.close()
        self._exited.set()


class FakeWorkers:
    """The pool's `start_worker`: a FakeWorker per start, in `started` (in start order). With `auto_ready` each
    says ready at once; otherwise the test calls its `ready()`."""

    def __init__(self, auto_ready: bool = True) -> None:
        self.auto_ready = auto_ready
        self.started: list[FakeWorker] = []
        self._new: asyncio.Queue[FakeWorker] = asyncio.Queue()

    def __call__(self, index: int, robots: Sequence[str]) -> tuple[FakeWorker, Connection]:
        parent, child = multiprocessing.Pipe(duplex=True)
        worker = FakeWorker(index, child)
        if self.auto_ready:
            worker.ready()
        self.started.append(worker)
        self._new.put_nowait(worker)
        return worker, parent

    async def next_started(self) -> FakeWorker:
        return await within(self._new.get())

    async def replacement(self) -> FakeWorker:
        """The worker started after the initial ones (one per call)."""
        return await self.next_started()


@contextlib.asynccontextmanager
async def running_pool(
    size: int, *, queue_size: int = 8, auto_ready: bool = True, **kwargs: Any
) -> AsyncIterator[tuple[WorkerPool, list[FakeWorker], FakeWorkers]]:
    """A started pool of `size` stand-in workers (all ready), and stopped on the way out even when the test fails."""
    fakes = FakeWorkers(auto_ready=auto_ready)
    pool = WorkerPool(size, robots=["test_robot"], queue_size=queue_size, start_worker=fakes, **kwargs)
    await within(pool.start())
    initial = [await fakes.next_started() for _ in range(size)]
    try:
        yield pool, initial, fakes
    finally:
        await pool.stop(timeout_s=WAIT_S)


def problem(name: str, n_waypoints: int = 3) -> Any:
    """A stand-in problem (the pool only reads `n_waypoints`; it is pickled to the worker)."""
    return SimpleNamespace(name=name, n_waypoints=n_waypoints)


OPTIONS: Any = SimpleNamespace(deadline=None)


def result(name: str) -> Any:
    """A stand-in PlanResult (the pool only writes timings_ms["queue"])."""
    return SimpleNamespace(name=name, timings_ms={"total": 1.0})


def submit(pool: WorkerPool, name: str, deadline: float | None = None, n_waypoints: int = 3) -> asyncio.Future[Any]:
    return asyncio.ensure_future(pool.submit(problem(name, n_waypoints), OPTIONS, deadline=deadline))


async def answer(worker: FakeWorker) -> str:
    """Take the worker's next job and reply to it with a result named after its problem; the problem's name."""
    job_id, job_problem, _ = await worker.job()
    worker.reply(job_id, result(job_problem.name))
    return str(job_problem.name)


# ---------------------------------------------------------------------------------------------- dispatch


def test_a_job_goes_to_an_idle_ready_worker_and_its_result_comes_back() -> None:
    async def body() -> None:
        async with running_pool(2) as (pool, (first, second), _):
            assert pool.ready and pool.ready_workers == 2
            a = submit(pool, "a")
            job_id, sent_problem, sent_options = await first.job()
            assert sent_problem.name == "a" and sent_options == OPTIONS
            assert pool.busy_workers == 1 and pool.busy_pids() == [first.pid] and pool.depth == 0
            b = submit(pool, "b")  # the first worker is busy: the idle second one takes it
            assert (await second.job())[1].name == "b"
            first.reply(job_id, result("a"))
            planned = await within(a)
            assert planned.name == "a"
            assert planned.timings_ms["total"] == 1.0 and planned.timings_ms["queue"] >= 0.0  # queue time added
            second.reply(1, result("b"))
            assert (await within(b)).name == "b"
            assert pool.busy_workers == 0 and first.received_nothing() and second.received_nothing()

    run(body)


def test_jobs_queue_while_every_worker_is_busy_and_are_dispatched_in_order() -> None:
    async def body() -> None:
        depths: list[int] = []
        async with running_pool(1, on_depth=depths.append) as (pool, (worker,), _):
            jobs = [submit(pool, name) for name in "abcd"]
            first = await worker.job()
            assert first[1].name == "a"
            assert pool.depth == 3 and worker.received_nothing()
            worker.reply(first[0], result("a"))
            order = ["a"] + [await answer(worker) for _ in range(3)]  # each sent only when the one before replied
            assert order == ["a", "b", "c", "d"]
            assert [r.name for r in await within(asyncio.gather(*jobs))] == ["a", "b", "c", "d"]
            assert pool.depth == 0 and depths[-1] == 0 and max(depths) == 3  # "a" left at once, three waited

    run(body)


def test_a_planner_error_reaches_the_caller_whole_and_the_worker_takes_the_next_job() -> None:
    async def body() -> None:
        async with running_pool(1) as (pool, (worker,), _):
            failing, following = submit(pool, "infeasible"), submit(pool, "next")
            job_id, _, _ = await worker.job()
            worker.fail(job_id, InfeasibleProblem("no trajectory keeps the limits"))
            with pytest.raises(InfeasibleProblem, match="no trajectory keeps the limits"):
                await within(failing)
            assert await answer(worker) == "next"
            assert (await within(following)).name == "next"
            assert pool.restarts == 0

    run(body)


def test_a_full_queue_refuses_with_overloaded_and_accepts_again_once_it_drains() -> None:
    async def body() -> None:
        async with running_pool(1, queue_size=2) as (pool, (worker,), _):
            running = submit(pool, "running")
            job_id, _, _ = await worker.job()  # on the worker: not counted in the queue
            queued = [submit(pool, "q1"), submit(pool, "q2")]
            await asyncio.sleep(0)  # the two submissions reach the queue
            assert pool.depth == 2
            with pytest.raises(Overloaded, match=r"queue full \(2 waiting\)") as refused:
                await pool.submit(problem("refused"), OPTIONS)
            assert refused.value.retry_after_s == 1.0
            worker.reply(job_id, result("running"))
            assert await answer(worker) == "q1"  # one left the queue: a new job fits again
            later = submit(pool, "later")
            assert [await answer(worker) for _ in range(2)] == ["q2", "later"]
            assert [r.name for r in await within(asyncio.gather(running, *queued, later))] == [
                "running", "q1", "q2", "later"
            ]

    run(body)


def test_long_jobs_take_at_most_size_minus_one_workers_and_short_jobs_behind_them_go_ahead() -> None:
    async def body() -> None:
        async with running_pool(2, long_waypoints=10) as (pool, (first, second), _):
            long_a, long_b, short = (submit(pool, "long a", n_waypoints=11), submit(pool, "long b", n_waypoints=11),
                                     submit(pool, "short", n_waypoints=10))
            job_a = await first.job()
            assert job_a[1].name == "long a"
            assert await answer(second) == "short"  # "long b" waits: one long slot of two workers
            assert pool.running_long == 1 and pool.depth == 1
            assert (await within(short)).name == "short"
            first.reply(job_a[0], result("long a"))
            assert await answer(first) == "long b"  # the long slot is free again
            assert [r.name for r in await within(asyncio.gather(long_a, long_b))] == ["long a", "long b"]

    run(body)


# ---------------------------------------------------------------------------------------------- failures


def test_a_job_whose_worker_dies_is_retried_on_another_worker() -> None:
    async def body() -> None:
        reasons: list[str] = []
        async with running_pool(2, on_restart=reasons.append) as (pool, (first, second), fakes):
            fakes.auto_ready = False  # the replacement stays starting: the retry must go to the idle worker
            held = submit(pool, "held")
            job_id, _, _ = await first.job()
            first.die()
            retried_id, retried_problem, _ = await second.job()
            assert (retried_id, retried_problem.name) == (job_id, "held")  # the same job, resent
            replacement = await fakes.replacement()
            assert replacement.index == first.index and reasons == ["crash"] and pool.restarts == 1
            second.reply(retried_id, result("held"))
            assert (await within(held)).name == "held"
            assert replacement.received_nothing()
            replacement.ready()
            await within(pool.wait_ready())
            assert first.pid not in pool.pids() and replacement.pid in pool.pids()

    run(body)


def test_with_one_worker_a_job_whose_worker_died_is_retried_on_the_replacement() -> None:
    async def body() -> None:
        async with running_pool(1) as (pool, (worker,), fakes):
            held = submit(pool, "held")
            await worker.job()
            worker.die()
            replacement = await fakes.replacement()  # says ready at once: the retry goes to it
            assert await answer(replacement) == "held"
            assert (await within(held)).name == "held"

    run(body)


def test_a_job_whose_second_worker_dies_too_fails_with_unavailable() -> None:
    async def body() -> None:
        reasons: list[str] = []
        async with running_pool(2, on_restart=reasons.append) as (pool, (first, second), fakes):
            fakes.auto_ready = False
            held = submit(pool, "held")
            await first.job()
            first.die()
            await second.job()  # the retry
            second.die()
            with pytest.raises(Unavailable, match="the SQP worker planning this request died") as failed:
                await within(held)
            assert type(failed.value) is Unavailable
            assert reasons == ["crash", "crash"] and pool.depth == 0
            replacements = [await fakes.replacement(), await fakes.replacement()]
            assert [r.index for r in replacements] == [first.index, second.index]
            for replacement in replacements:
                assert replacement.received_nothing()  # not retried a third time
                replacement.ready()
            await within(pool.wait_ready())
            after = submit(pool, "after")  # the pool serves on
            assert await answer(replacements[0]) == "after"
            assert (await within(after)).name == "after"

    run(body)


def test_an_idle_worker_that_dies_is_replaced_and_no_job_is_lost() -> None:
    async def body() -> None:
        reasons: list[str] = []
        async with running_pool(1, on_restart=reasons.append) as (pool, (worker,), fakes):
            worker.die()
            replacement = await fakes.replacement()
            await within(pool.wait_ready())
            assert reasons == ["crash"]
            job = submit(pool, "after")
            assert await answer(replacement) == "after"
            assert (await within(job)).name == "after"

    run(body)


def test_a_job_past_its_deadline_fails_with_deadline_exceeded_and_its_stuck_worker_is_replaced() -> None:
    async def body() -> None:
        reasons: list[str] = []
        async with running_pool(1, abandon_grace_s=0.02, on_restart=reasons.append) as (pool, (worker,), fakes):
            late = submit(pool, "late", deadline=time.monotonic() + 0.05)
            await worker.job()  # and never replies
            with pytest.raises(DeadlineExceeded, match="did not finish before its deadline"):
                await within(late)
            await within(worker.killed.wait())  # abandon_grace_s later
            replacement = await fakes.replacement()
            assert reasons == ["deadline"]
            after = submit(pool, "after")
            assert await answer(replacement) == "after"  # the expired job is not retried
            assert (await within(after)).name == "after"

    run(body)


def test_a_worker_that_replies_within_the_grace_after_a_deadline_is_kept() -> None:
    async def body() -> None:
        async with running_pool(1, abandon_grace_s=60.0) as (pool, (worker,), _):
            late = submit(pool, "late", deadline=time.monotonic() + 0.05)
            job_id, _, _ = await worker.job()
            with pytest.raises(DeadlineExceeded):
                await within(late)
            worker.reply(job_id, result("late"))  # too late for the caller; the worker is free again
            after = submit(pool, "after")
            assert await answer(worker) == "after"
            assert (await within(after)).name == "after"
            assert not worker.killed.is_set() and pool.restarts == 0

    run(body)


def test_a_deadline_already_passed_is_refused_before_queueing() -> None:
    async def body() -> None:
        async with running_pool(1) as (pool, (worker,), _):
            with pytest.raises(DeadlineExceeded, match="before planning started"):
                await pool.submit(problem("gone"), OPTIONS, deadline=time.monotonic() - 1.0)
            assert pool.depth == 0 and worker.received_nothing()

    run(body)


def test_a_job_whose_deadline_passes_while_queued_is_never_sent() -> None:
    async def body() -> None:
        async with running_pool(1) as (pool, (worker,), _):
            running = submit(pool, "running")
            job_id, _, _ = await worker.job()
            expired = submit(pool, "expired", deadline=time.monotonic() + 0.05)
            kept = submit(pool, "kept")
            with pytest.raises(DeadlineExceeded):
                await within(expired)
            worker.reply(job_id, result("running"))
            assert await answer(worker) == "kept"  # "expired" was skipped
            assert [r.name for r in await within(asyncio.gather(running, kept))] == ["running", "kept"]

    run(body)


def test_a_queued_job_that_expires_or_whose_caller_leaves_frees_its_place_in_the_queue() -> None:
    # The queue bounds the jobs waiting for a worker: one that has failed (its deadline) or whose caller is gone
    # no longer waits, so it neither counts in `depth` nor refuses a new job with Overloaded.
    async def body() -> None:
        depths: list[int] = []
        async with running_pool(1, queue_size=1, on_depth=depths.append) as (pool, (worker,), _):
            running = submit(pool, "running")
            job_id, _, _ = await worker.job()
            expired = submit(pool, "expired", deadline=time.monotonic() + 0.05)
            with pytest.raises(DeadlineExceeded):
                await within(expired)
            assert pool.depth == 0 and depths[-1] == 0
            gone = submit(pool, "gone")  # accepted: the queue's one place is free again
            await asyncio.sleep(0)
            assert pool.depth == 1
            gone.cancel()
            with pytest.raises(asyncio.CancelledError):
                await gone
            assert pool.depth == 0 and depths[-1] == 0
            kept = submit(pool, "kept")
            worker.reply(job_id, result("running"))
            assert await answer(worker) == "kept"
            assert [r.name for r in await within(asyncio.gather(running, kept))] == ["running", "kept"]

    run(body)


def test_a_worker_over_the_memory_ceiling_delivers_its_reply_then_is_recycled() -> None:
    async def body() -> None:
        reasons: list[str] = []
        async with running_pool(1, max_rss_bytes=2 << 20, on_restart=reasons.append) as (pool, (worker,), fakes):
            job = submit(pool, "big")
            job_id, _, _ = await worker.job()
            worker.reply(job_id, result("big"), rss_bytes=3 << 20)  # the others reply with 1 MiB
            assert (await within(job)).name == "big"  # the reply first
            assert await within(worker.inbox.get()) is None  # then asked to exit, between jobs
            replacement = await fakes.replacement()
            assert reasons == ["memory"] and replacement.index == worker.index
            after = submit(pool, "after")
            assert await answer(replacement) == "after"
            assert (await within(after)).name == "after"
            assert pool.worker_rss_bytes() == {replacement.pid: 1 << 20}

    run(body)


# ---------------------------------------------------------------------------------------------- lifecycle


def test_start_fails_when_a_worker_exits_before_it_is_ready() -> None:
    async def body() -> None:
        fakes = FakeWorkers(auto_ready=False)
        pool = WorkerPool(2, robots=["test_robot"], queue_size=4, start_worker=fakes)
        starting = asyncio.ensure_future(pool.start())
        first, second = await fakes.next_started(), await fakes.next_started()
        first.ready()
        second.die()
        with pytest.raises(RuntimeError, match="exited before it was ready"):
            await within(starting)
        assert not pool.ready and first.asked_to_exit  # start stopped the pool
        with pytest.raises(Unavailable, match="not running"):
            await pool.submit(problem("a"), OPTIONS)

    run(body)


def test_start_times_out_when_a_worker_never_says_ready() -> None:
    async def body() -> None:
        fakes = FakeWorkers(auto_ready=False)
        pool = WorkerPool(1, robots=["test_robot"], queue_size=4, start_worker=fakes, start_timeout_s=0.05)
        with pytest.raises(RuntimeError, match="not ready within"):
            await within(pool.start())
        assert fakes.started[0].asked_to_exit

    run(body)


def test_a_pool_not_started_refuses_with_unavailable() -> None:
    async def body() -> None:
        fakes = FakeWorkers()
        with pytest.raises(Unavailable, match="not running"):
            await WorkerPool(1, robots=[], queue_size=1, start_worker=fakes).submit(problem("a"), OPTIONS)
        assert fakes.started == []

    run(body)


def test_stop_fails_running_and_pending_jobs_with_unavailable_and_refuses_new_ones() -> None:
    async def body() -> None:
        async with running_pool(2, queue_size=4) as (pool, (first, second), _):  # its exit stops it again: a no-op
            running = [submit(pool, "a"), submit(pool, "b")]
            await first.job()
            await second.job()
            pending = submit(pool, "pending")
            await asyncio.sleep(0)
            assert pool.depth == 1
            await within(pool.stop(timeout_s=WAIT_S))
            for job in [*running, pending]:
                with pytest.raises(Unavailable, match="shutting down"):
                    await within(job)
            assert first.asked_to_exit and second.asked_to_exit  # each sent None, the worker's exit message
            assert not pool.ready and pool.depth == 0 and pool.pids() == []
            with pytest.raises(Unavailable, match="not running"):
                await pool.submit(problem("late"), OPTIONS)

    run(body)


def test_startup_objects_are_frozen_and_startup_garbage_collected() -> None:
    import gc
    import weakref

    from trajplan.runtime.workers import freeze_startup_objects

    class Node:
        pass

    garbage = Node()
    garbage.cycle = garbage  # type: ignore[attr-defined]  # only the cyclic collector frees it
    alive = [Node() for _ in range(100)]
    gone = weakref.ref(garbage)
    del garbage
    try:
        frozen = freeze_startup_objects()
        assert gone() is None  # collected first, not frozen forever
        # a frozen object that another thread (a test server's) frees leaves the permanent generation, so the
        # count may drop between the two reads (seen once in CI: 1104512 then 1104510); it never grows
        assert frozen >= gc.get_freeze_count() >= len(alive)
        assert all(obj is not alive[0] for obj in gc.get_objects())  # out of the collected generations
    finally:
        gc.unfreeze()
