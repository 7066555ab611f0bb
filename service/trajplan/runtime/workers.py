"""The SQP worker pool: planning runs in separate processes so it neither blocks the event loop nor shares a GIL.

Each worker (started with the spawn method) loads the engine's compiled kernels (numba's disk cache; compiled
once on a fresh install) and the robot profiles, then reports ready; the engine builds nothing per path length,
so no request waits for a solver build. Each worker plans one problem at a time; the
parent keeps a bounded queue of pending jobs and hands the next one to whichever worker is idle.

Failures: a worker that dies (crash, kill -9) is seen at once through its pipe's end-of-file and replaced; the job
it held is retried once on another worker, or fails with `Unavailable`. A job past its deadline fails with
`DeadlineExceeded` at the deadline. The SQP stops itself before its deadline; a worker still busy with a job
`abandon_grace_s` past it (stopped, or stuck outside the SQP) is killed and replaced so it is not occupied
forever.

Memory: each worker reports its resident set size with every reply (`worker_rss_bytes`, read after the job). A
worker over `max_rss_bytes` is recycled between jobs, never mid-job: its reply is delivered first, then it is
asked to exit and a replacement is started in its slot (a restart with reason "memory").

Fair share: a job whose problem has more than `long_waypoints` waypoints is long, and at most `size - 1` workers
run long jobs at once (with one worker, the one); a long job waits while that many run, and short jobs queued
behind it go ahead, so one long path (or a stream of them) cannot occupy every worker.

This module's top level imports nothing heavy: a spawned worker sets its thread counts before numpy loads.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import itertools
import logging
import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import TYPE_CHECKING, Any, Protocol

from trajplan.errors import DeadlineExceeded, Overloaded, TrajplanError, Unavailable

if TYPE_CHECKING:
    from trajplan.core.planner import PlanOptions, PlanResult
    from trajplan.core.problem import PlanProblem

log = logging.getLogger(__name__)

# Every BLAS / OpenMP pool in a worker gets one thread: the pool's parallelism is its processes.
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
_RESTART_BACKOFF_S = 1.0  # delay before replacing a worker that died before it was ever ready


def freeze_startup_objects() -> int:
    """Collect the garbage of start-up, then move every object alive now into the garbage collector's permanent
    generation (`gc.freeze`), so that its collections no longer scan them. Call it once a process is ready to
    serve: the main process holds about 270,000 objects then (torch, FastAPI, grpc, the model), and each full
    collection over them stopped its event loop for 120–190 ms, a latency spike of that size on whatever request
    was in flight (measured: two per 150 sequential requests in a fresh server's first 3 s; none with the
    objects frozen). What start-up made lives as long as the process, so freezing it loses nothing. Returns how
    many objects are frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


# ---------------------------------------------------------------------------------------------- worker process


def _worker_main(conn: Connection, robots: Sequence[str]) -> None:
    """Entry point of a worker process: load the robot profiles, say ready, then plan jobs until told to stop."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops workers; Ctrl-C goes to the process group
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    from trajplan.core.planner import plan
    from trajplan.core.robot import load_profile
    from trajplan.core.sqp import SqpSolver

    solver = SqpSolver()  # holds no per-shape state: nothing is built for any path length
    solver.warm_up()  # the compiled kernels, from their disk cache (or compiled once): before ready, not per request
    for robot in robots:
        load_profile(robot)  # parse the profiles (URDF) before saying ready
    freeze_startup_objects()  # ~130,000 objects: numba's, scipy's, pinocchio's
    conn.send(("ready", 0.0))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if message is None:
            return
        job_id, problem, options = message
        try:
            reply: tuple[int, bool, Any] = (job_id, True, plan(problem, solver, **options.keywords()))
        except TrajplanError as exc:
            reply = (job_id, False, exc.to_dict())
        except Exception as exc:  # a bug in the core: report it, keep the worker
            reply = (job_id, False, TrajplanError(f"planning failed: {exc!r}").to_dict())
        conn.send(_with_rss(reply))


def _with_rss(reply: tuple[Any, ...]) -> tuple[Any, ...]:
    """A worker's reply with its resident set size after the job appended [bytes] (the pool's memory ceiling)."""
    return (*reply, worker_rss_bytes())


def worker_rss_bytes() -> int:
    """This process's resident set size now [bytes]: VmRSS from /proc/self/status, or where there is no /proc the
    peak RSS from getrusage (never falls, so a ceiling on it errs towards recycling)."""
    try:
        with open("/proc/self/status", "rb") as status:
            for line in status:
                if line.startswith(b"VmRSS:"):
                    return int(line.split()[1]) * 1024  # the kernel writes kB (KiB)
    except OSError:
        pass
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024  # macOS: bytes; Linux, BSD: KiB


def start_worker_process(index: int, robots: Sequence[str]) -> tuple[BaseProcess, Connection]:
    """Start worker `index` (spawned, one BLAS thread, running `_worker_main`): its process and the parent's end
    of its duplex pipe. The pool's default `start_worker`."""
    context = multiprocessing.get_context("spawn")
    parent_conn, child_conn = context.Pipe(duplex=True)
    process = context.Process(
        target=_worker_main,
        args=(child_conn, tuple(robots)),
        name=f"trajplan-sqp-{index}",
        daemon=True,
    )
    with _thread_environment():
        process.start()
    child_conn.close()
    return process, parent_conn


# ---------------------------------------------------------------------------------------------- parent side


class WorkerProcess(Protocol):
    """What the pool uses of a worker's process: a multiprocessing process, or a stand-in in tests."""

    @property
    def pid(self) -> int | None: ...

    @property
    def exitcode(self) -> int | None: ...

    def kill(self) -> None: ...

    def join(self, timeout: float | None = None) -> None: ...

    def is_alive(self) -> bool: ...


# start_worker(index, robots) → (a started worker's process, the parent's end of its duplex pipe). The worker
# sends ("ready", ms) once, then one reply per job it receives, and exits on None or at the pipe's end-of-file.
WorkerStarter = Callable[[int, Sequence[str]], tuple[WorkerProcess, Connection]]


@dataclass(eq=False)
class _Job:
    id: int
    problem: PlanProblem
    options: PlanOptions
    deadline: float | None  # time.monotonic() [s]
    future: asyncio.Future[PlanResult]
    enqueued: float
    long: bool = False  # more waypoints than the pool's long_waypoints: runs in the long lane
    attempts: int = 0
    queue_ms: float = 0.0
    timers: list[asyncio.TimerHandle] = field(default_factory=list)


@dataclass(eq=False)
class _Worker:
    index: int
    process: WorkerProcess
    conn: Connection
    started: float
    ready: bool = False
    dead: bool = False
    job: _Job | None = None
    ready_future: asyncio.Future[None] | None = None
    rss_bytes: int | None = None  # reported with its last reply


class WorkerPool:
    """`size` SQP worker processes behind one bounded queue. Use inside one event loop: `await start()`,
    `await submit(...)`, `await stop()`.

    on_restart(reason) is called when a worker is replaced ("crash", "deadline" or "memory"); on_depth(n) when the
    number of pending jobs changes; on_ready(n) when the number of ready workers changes.

    max_rss_bytes: a worker whose RSS after a job exceeds it is recycled (None: never). long_waypoints: jobs whose
    problem (its `n_waypoints`) has more waypoints are long; at most `long_slots` = max(1, size - 1) run at once.

    start_worker: starts one worker (default `start_worker_process`, a spawned process); tests pass a stand-in.
    """

    def __init__(
        self,
        size: int,
        *,
        robots: Sequence[str],
        queue_size: int,
        abandon_grace_s: float = 1.0,
        start_timeout_s: float = 120.0,
        max_rss_bytes: int | None = None,
        long_waypoints: int | None = None,
        on_restart: Callable[[str], None] | None = None,
        on_depth: Callable[[int], None] | None = None,
        on_ready: Callable[[int], None] | None = None,
        start_worker: WorkerStarter = start_worker_process,
    ) -> None:
        if size < 1:
            raise ValueError(f"a pool needs at least one worker, got {size}")
        if queue_size < 1:
            raise ValueError(f"queue_size must be ≥ 1, got {queue_size}")
        self.size = size
        self.robots = tuple(robots)
        self.queue_size = queue_size
        self.abandon_grace_s = abandon_grace_s
        self.start_timeout_s = start_timeout_s
        self.max_rss_bytes = max_rss_bytes
        self.long_waypoints = long_waypoints
        self.long_slots = max(1, size - 1)
        self._on_restart = on_restart
        self._on_depth = on_depth
        self._on_ready = on_ready
        self._start_worker = start_worker
        self._workers: list[_Worker] = []
        self._pending: deque[_Job] = deque()
        self._ids = itertools.count()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._started = False
        self._closing = False
        self._background: set[asyncio.Future[Any]] = set()
        self.restarts = 0

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Start every worker and wait until all are ready (solvers pre-built). Raises RuntimeError on failure."""
        self._loop = asyncio.get_running_loop()
        workers = [self._spawn(i) for i in range(self.size)]
        self._workers = workers
        waits = [w.ready_future for w in workers if w.ready_future is not None]
        try:
            await asyncio.wait_for(asyncio.gather(*waits), self.start_timeout_s)
        except TimeoutError:
            await self.stop()
            raise RuntimeError(f"SQP workers not ready within {self.start_timeout_s:g} s") from None
        except RuntimeError:
            await self.stop()
            raise
        self._started = True

    async def stop(self, timeout_s: float = 5.0) -> None:
        """Stop every worker: pending and running jobs fail with `Unavailable`."""
        self._closing = True
        while self._pending:
            self._fail(self._pending.popleft(), Unavailable("the service is shutting down"))
        self._depth_changed()
        workers, self._workers = self._workers, []
        for worker in workers:
            if worker.job is not None:
                self._fail(worker.job, Unavailable("the service is shutting down"))
                worker.job = None
            self._detach(worker)
            with contextlib.suppress(OSError):
                worker.conn.send(None)
        await asyncio.gather(*(asyncio.to_thread(self._reap, w, timeout_s) for w in workers if not w.dead))
        for task in list(self._background):
            task.cancel()
        self._ready_changed()

    @property
    def ready(self) -> bool:
        """True once started while at least one worker can plan."""
        return self._started and not self._closing and any(w.ready for w in self._workers)

    @property
    def ready_workers(self) -> int:
        return sum(w.ready for w in self._workers)

    @property
    def busy_workers(self) -> int:
        return sum(w.job is not None for w in self._workers)

    @property
    def depth(self) -> int:
        return len(self._pending)

    @property
    def running_long(self) -> int:
        """Workers running a long job now."""
        return sum(w.job is not None and w.job.long for w in self._workers)

    def busy_pids(self) -> list[int]:
        """Process ids of the workers running a job now."""
        return [w.process.pid for w in self._workers if w.job is not None and w.process.pid is not None]

    def worker_rss_bytes(self) -> dict[int, int | None]:
        """{pid: RSS [bytes] the worker reported with its last reply (None before its first)} of current workers."""
        return {w.process.pid: w.rss_bytes for w in self._workers if w.process.pid is not None and not w.dead}

    def pids(self) -> list[int]:
        """Process ids of the current workers (ready or starting)."""
        return [w.process.pid for w in self._workers if w.process.pid is not None and not w.dead]

    async def wait_ready(self, count: int | None = None, timeout_s: float = 60.0) -> None:
        """Wait until `count` (default: all) workers are ready, e.g. after a replacement."""
        wanted = self.size if count is None else count
        deadline = time.monotonic() + timeout_s
        while self.ready_workers < wanted:
            waits = [w.ready_future for w in self._workers if w.ready_future is not None and not w.ready]
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"{self.ready_workers} of {wanted} workers ready after {timeout_s:g} s")
            if not waits:  # a replacement is about to be spawned (backoff)
                waits = [asyncio.ensure_future(asyncio.sleep(min(0.05, remaining)))]
            await asyncio.wait(waits, timeout=remaining)

    # ------------------------------------------------------------------ planning

    async def submit(
        self, problem: PlanProblem, options: PlanOptions, deadline: float | None = None
    ) -> PlanResult:
        """Plan `problem` with `trajplan.core.planner.plan(problem, solver, **options.keywords())` on a worker.

        Returns its PlanResult with `timings_ms["queue"]` (time waiting for a worker) added. Raises the planner's
        TrajplanError (rebuilt whole from the worker's `to_dict`), Overloaded (queue full), DeadlineExceeded or
        Unavailable.
        """
        if self._closing or not self._started or self._loop is None:
            raise Unavailable("the SQP worker pool is not running")
        if len(self._pending) >= self.queue_size:
            raise Overloaded(f"SQP queue full ({self.queue_size} waiting)")
        now = time.monotonic()
        if deadline is not None and now >= deadline:
            raise DeadlineExceeded("deadline passed before planning started")
        job = _Job(next(self._ids), problem, options, deadline, self._loop.create_future(), now, self._is_long(problem))
        if deadline is not None:
            job.timers.append(self._loop.call_later(deadline - now, self._on_deadline, job))
        self._pending.append(job)
        self._depth_changed()
        self._dispatch()
        try:
            return await job.future
        finally:
            for timer in job.timers:
                timer.cancel()
            if job in self._pending:  # failed at its deadline, or its caller left, while queued: no longer waiting
                self._pending.remove(job)
                self._depth_changed()

    def _is_long(self, problem: PlanProblem) -> bool:
        return self.long_waypoints is not None and problem.n_waypoints > self.long_waypoints

    def _dispatch(self) -> None:
        for worker in list(self._workers):
            if not worker.ready or worker.dead or worker.job is not None:
                continue
            job = self._next_job()
            if job is None:
                break
            worker.job = job
            job.attempts += 1
            job.queue_ms = (time.monotonic() - job.enqueued) * 1e3
            try:
                worker.conn.send((job.id, job.problem, job.options))
            except (OSError, ValueError):
                self._died(worker, "crash")

    def _next_job(self) -> _Job | None:
        """The oldest pending job this worker may take: long jobs only while fewer than `long_slots` run (the
        others stay queued in order, and short jobs behind them go ahead). Finished (expired) jobs are dropped."""
        long_free = self.running_long < self.long_slots
        for job in list(self._pending):
            if job.future.done():
                self._pending.remove(job)
                self._depth_changed()
            elif long_free or not job.long:
                self._pending.remove(job)
                self._depth_changed()
                return job
        return None

    def _on_deadline(self, job: _Job) -> None:
        self._fail(job, DeadlineExceeded("the plan did not finish before its deadline"))
        worker = next((w for w in self._workers if w.job is job), None)
        if worker is not None and self._loop is not None:  # not cancelled when the caller returns
            self._loop.call_later(self.abandon_grace_s, self._abandon, worker, job)

    def _abandon(self, worker: _Worker, job: _Job) -> None:
        if worker.job is job and not worker.dead:
            log.warning("killing SQP worker %d: job %d ran %.3g s past its deadline", worker.process.pid or -1,
                        job.id, self.abandon_grace_s)
            worker.job = None
            with contextlib.suppress(OSError):
                worker.process.kill()
            self._died(worker, "deadline")

    # ------------------------------------------------------------------ worker processes

    def _spawn(self, index: int) -> _Worker:
        assert self._loop is not None
        process, parent_conn = self._start_worker(index, self.robots)
        worker = _Worker(index, process, parent_conn, time.monotonic(), ready_future=self._loop.create_future())
        self._loop.add_reader(parent_conn.fileno(), self._readable, worker)
        return worker

    def _readable(self, worker: _Worker) -> None:
        try:
            while not worker.dead and worker.conn.poll():
                self._handle(worker, worker.conn.recv())
        except (EOFError, OSError):
            self._died(worker, "crash")

    def _handle(self, worker: _Worker, message: tuple[Any, ...]) -> None:
        if message[0] == "ready":
            worker.ready = True
            log.info("SQP worker %d ready (solvers built in %.0f ms)", worker.process.pid or -1, message[1])
            if worker.ready_future is not None and not worker.ready_future.done():
                worker.ready_future.set_result(None)
            self._ready_changed()
            self._dispatch()
            return
        job_id, ok, payload, *rss = message
        job, worker.job = worker.job, None
        if job is not None and job.id == job_id and not job.future.done():
            if ok:
                payload.timings_ms["queue"] = job.queue_ms
                job.future.set_result(payload)
            else:
                job.future.set_exception(TrajplanError.from_dict(payload))
        worker.rss_bytes = int(rss[0]) if rss else None
        if self.max_rss_bytes is not None and worker.rss_bytes is not None and worker.rss_bytes > self.max_rss_bytes:
            self._recycle(worker)
        self._dispatch()

    def _recycle(self, worker: _Worker) -> None:
        """Replace an idle worker over the memory ceiling: ask it to exit (it has replied), start its successor."""
        log.warning("recycling SQP worker %d: RSS %.0f MiB after a job, the ceiling is %.0f MiB",
                    worker.process.pid or -1, (worker.rss_bytes or 0) / 2**20, (self.max_rss_bytes or 0) / 2**20)
        worker.dead, worker.ready = True, False
        self._detach(worker)
        with contextlib.suppress(OSError, ValueError):
            worker.conn.send(None)
        self._track(asyncio.ensure_future(asyncio.to_thread(self._reap, worker, 5.0)))
        self._ready_changed()
        if self._closing or worker not in self._workers:
            return
        self._count_restart("memory")
        self._workers[self._workers.index(worker)] = self._spawn(worker.index)

    def _died(self, worker: _Worker, reason: str) -> None:
        if worker.dead:
            return
        worker.dead = True
        was_ready = worker.ready
        worker.ready = False
        self._detach(worker)
        with contextlib.suppress(OSError):
            worker.process.kill()
        self._track(asyncio.ensure_future(asyncio.to_thread(self._reap, worker, 5.0)))
        if worker.ready_future is not None and not worker.ready_future.done():
            if self._started:
                worker.ready_future.cancel()
            else:  # start() is waiting for it
                worker.ready_future.set_exception(RuntimeError("an SQP worker exited before it was ready"))
        job, worker.job = worker.job, None
        if job is not None and not job.future.done():
            expired = job.deadline is not None and time.monotonic() >= job.deadline
            if job.attempts < 2 and not expired and not self._closing:
                self._pending.appendleft(job)  # retried once on the replacement or another worker
                self._depth_changed()
                self._dispatch()  # now, where another worker is idle (else when one frees up or says ready)
            else:
                self._fail(job, Unavailable("the SQP worker planning this request died"))
        self._ready_changed()
        if self._closing or not self._started or worker not in self._workers:
            return
        log.warning("SQP worker %d exited (%s, exit code %s); replacing it", worker.process.pid or -1, reason,
                    worker.process.exitcode)
        self._count_restart(reason)
        position = self._workers.index(worker)
        if was_ready or reason == "deadline":
            self._workers[position] = self._spawn(worker.index)
        else:  # died while starting: do not spin
            assert self._loop is not None
            self._loop.call_later(_RESTART_BACKOFF_S, self._replace, worker)

    def _count_restart(self, reason: str) -> None:
        self.restarts += 1
        if self._on_restart is not None:
            self._on_restart(reason)

    def _replace(self, worker: _Worker) -> None:
        if not self._closing and worker in self._workers:
            self._workers[self._workers.index(worker)] = self._spawn(worker.index)

    def _detach(self, worker: _Worker) -> None:
        if self._loop is not None:
            with contextlib.suppress(ValueError, OSError):
                self._loop.remove_reader(worker.conn.fileno())

    @staticmethod
    def _reap(worker: _Worker, timeout_s: float) -> None:
        worker.process.join(timeout_s)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(timeout_s)
        with contextlib.suppress(OSError):
            worker.conn.close()

    def _track(self, task: asyncio.Future[Any]) -> None:
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    @staticmethod
    def _fail(job: _Job, error: TrajplanError) -> None:
        if not job.future.done():
            job.future.set_exception(error)

    def _depth_changed(self) -> None:
        if self._on_depth is not None:
            self._on_depth(len(self._pending))

    def _ready_changed(self) -> None:
        if self._on_ready is not None:
            self._on_ready(self.ready_workers)


@contextlib.contextmanager
def _thread_environment() -> Iterator[None]:
    """One BLAS / OpenMP thread in the environment a spawned worker inherits; the parent's is restored."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
