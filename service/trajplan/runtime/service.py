"""The planning service the adapters call: request → problem → batched model warm start (or the heuristic) →
SQP worker pool → response dict. Owns admission (bounded in-flight count), deadlines, draining and metrics."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from trajplan.config import Settings
from trajplan.core.problem import check_sample_count
from trajplan.core.robot import DEFAULT_ROBOT, RobotRegistry
from trajplan.errors import DeadlineExceeded, InvalidRequest, Overloaded, TrajplanError, Unavailable
from trajplan.metrics import Metrics
from trajplan.runtime.batcher import MicroBatcher
from trajplan.runtime.workers import WorkerPool

if TYPE_CHECKING:
    import numpy as np

    from trajplan.api.schemas import PlanRequestModel
    from trajplan.core.problem import PlanProblem
    from trajplan.core.warm_start import IntervalPredictor

log = logging.getLogger(__name__)

ROBOTS = (DEFAULT_ROBOT,)  # the profiles every worker loads before it is ready
NO_MODEL_NOTE = "no model is loaded: planned from the heuristic start"
UNUSABLE_MODEL_NOTE = (
    "the model's prediction was unusable or left a position range: planned from the heuristic start"
)


def model_refusal(predictor: IntervalPredictor | None, problem: PlanProblem) -> str | None:
    """Why `predictor` cannot give `problem`'s warm start (the response's `warm_start_note`), None if it can."""
    if predictor is None:
        return NO_MODEL_NOTE
    if problem.n_waypoints > predictor.max_waypoints:
        return f"the model covers at most {predictor.max_waypoints} waypoints: planned from the heuristic start"
    return None


def load_configured_model(settings: Settings) -> IntervalPredictor | None:
    """The model `settings` name (model_store.model_location), loaded; None: heuristic warm start. Imports
    torch (seconds), so call it off the event loop and not at import. Raises ModelError when it cannot load."""
    if not settings.warm_start_model:
        return None  # without importing the model store (torch)
    from trajplan.runtime import model_store

    location = model_store.model_location(settings)
    if location is None:
        return None
    return model_store.load_predictor(
        location, torch_threads=settings.torch_threads, max_batch=settings.max_batch_size
    )


def _sqp_deadline(deadline: float) -> float:
    """When the SQP stops and hands back its best feasible iterate [time.monotonic() s]: a tenth of the time
    left (at least 20 ms) before the request's deadline stays for the check, the reply and the samples."""
    left = deadline - time.monotonic()
    return deadline - max(0.1 * left, 0.02)


def capped_samples(
    knots: list[float], coefficients: list[list[float]], rate_hz: float, max_samples: int
) -> dict[str, Any]:
    """Samples of the trajectory `BSpline(knots, coefficients, 5)` at `rate_hz` [Hz], refused (InvalidRequest on
    `sample_rate_hz`) when they would be more than `max_samples` values (duration × rate × joints)."""
    import numpy as np
    from scipy.interpolate import BSpline

    from trajplan.core.feasibility import sample
    from trajplan.core.spline import DEGREE

    check_sample_count(float(knots[-1]), rate_hz, len(coefficients[0]), max_samples)
    return sample(BSpline(np.asarray(knots), np.asarray(coefficients), DEGREE), rate_hz)


@dataclass(frozen=True)
class Deadline:
    """When a plan must be done (`at`, time.monotonic() [s]) and how to name it in a DeadlineExceeded message."""

    at: float
    quoted: str


class PlanningService:
    """One model, one batcher, one worker pool, shared by every adapter. `await start()` in the lifespan."""

    def __init__(
        self,
        settings: Settings,
        metrics: Metrics,
        predictor: IntervalPredictor | None = None,
    ) -> None:
        self.settings = settings
        self.metrics = metrics
        self.predictor = predictor
        # Requests name robots from this list only (the shipped profiles and the operator's robots_dir).
        self.robots = RobotRegistry.scan(*([settings.robots_dir] if settings.robots_dir is not None else []))
        self.pool = WorkerPool(
            settings.workers,
            robots=ROBOTS,
            queue_size=settings.queue_size,
            abandon_grace_s=settings.abandon_grace_ms / 1e3,
            start_timeout_s=settings.worker_start_timeout_s,
            max_rss_bytes=int(settings.worker_max_rss_mb * 2**20) if settings.worker_max_rss_mb > 0 else None,
            long_waypoints=settings.long_plan_waypoints,
            on_restart=lambda reason: metrics.worker_restarts.labels(reason=reason).inc(),
            on_depth=metrics.queue_depth.labels(queue="sqp").set,
            on_ready=self._workers_ready,
        )
        self.batcher: MicroBatcher[PlanProblem, np.ndarray | None] = MicroBatcher(
            self._predict,
            max_batch_size=settings.max_batch_size,
            max_wait_ms=settings.max_wait_ms,
            queue_size=settings.queue_size,
            on_batch=metrics.inference_batch_size.observe,
            on_depth=metrics.queue_depth.labels(queue="inference").set,
        )
        self._model_thread: ThreadPoolExecutor | None = None
        self._inflight = 0
        self._idle = asyncio.Event()
        self._idle.set()
        self._started = False
        self._stopped = False
        self.draining = False
        # Called on the event loop with the new value whenever `ready` changes (gRPC health follows it).
        self.ready_listeners: list[Callable[[bool], None]] = []
        self._reported_ready: bool | None = None

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Load the robot profiles and the model (if configured and none was given), start the batcher and the
        workers. A broken profile or model stops the start."""
        for name in self.robots.names:
            self.robots.load(name)
        if self.predictor is None:
            self.predictor = await asyncio.to_thread(load_configured_model, self.settings)
        if self.predictor is not None:
            log.info("warm-start model %s loaded", self.predictor.version)
            self._model_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="trajplan-model")
            self.batcher.start()
        await self.pool.start()
        self._started = True
        self._update_ready()

    def begin_drain(self) -> None:
        """Stop admitting requests (they get Unavailable) and report not ready; in-flight ones continue."""
        self.draining = True
        self._update_ready()

    async def wait_idle(self, timeout_s: float) -> bool:
        """Wait until no request is in flight; False when `timeout_s` passed first."""
        try:
            await asyncio.wait_for(self._idle.wait(), timeout_s)
        except TimeoutError:
            return False
        return True

    async def stop(self) -> None:
        """Stop the batcher and the workers (idempotent). Requests still queued fail with Unavailable."""
        if self._stopped:
            return
        self._stopped = True
        self.begin_drain()
        if self.predictor is not None:
            await self.batcher.stop()
        await self.pool.stop()
        if self._model_thread is not None:
            self._model_thread.shutdown(wait=False, cancel_futures=True)
        self._started = False
        self._update_ready()

    @property
    def ready(self) -> bool:
        """Ready: started, not draining, workers up (and the model loaded when one is configured)."""
        return self._started and not self.draining and self.pool.ready

    @property
    def inflight(self) -> int:
        return self._inflight

    @property
    def model_version(self) -> str | None:
        return self.predictor.version if self.predictor is not None else None

    # ------------------------------------------------------------------ planning

    async def plan(
        self, request: PlanRequestModel, *, deadline: float | None = None, margin_s: float = 0.0
    ) -> dict[str, Any]:
        """Plan one validated request. deadline: time.monotonic() [s] of the caller (e.g. a gRPC client's
        deadline), which the service aims to meet `margin_s` [s] early; the earlier of it and the request's
        `timeout_ms` (or the default) applies, and a DeadlineExceeded message names the one that did.

        Returns the contract's response dict. Raises TrajplanError (InvalidRequest, InfeasibleProblem,
        Overloaded, DeadlineExceeded, Unavailable; an internal failure's details are logged, not returned).
        """
        start = time.monotonic()
        if self.draining or not self._started:
            self.metrics.rejections.labels(reason="draining").inc()
            raise Unavailable("the service is shutting down" if self.draining else "the service is starting")
        problem = self._problem(request)
        budget = self._deadline(request, start, deadline, margin_s)
        if self._inflight >= self.settings.queue_size:
            self.metrics.rejections.labels(reason="overloaded").inc()
            raise Overloaded(
                f"{self._inflight} requests in flight, the limit is {self.settings.queue_size}",
                retry_after_s=self.settings.retry_after_s,
            )
        self._admit()
        try:
            loop = asyncio.get_running_loop()
            async with asyncio.timeout_at(loop.time() + (budget.at - time.monotonic())):
                return await self._plan(request, problem, start, budget.at)
        except (TimeoutError, DeadlineExceeded):
            self.metrics.rejections.labels(reason="deadline_exceeded").inc()
            raise DeadlineExceeded(f"the plan did not finish within {budget.quoted}") from None
        except Overloaded as exc:
            self.metrics.rejections.labels(reason="overloaded").inc()
            exc.retry_after_s = self.settings.retry_after_s
            raise
        except TrajplanError as exc:
            if exc.kind != "internal":
                raise
            log.error("planning failed: %s", exc.message)  # the details stay in the log, not the response
            raise TrajplanError("internal error while planning; the server logged the details") from None
        finally:
            self._release()

    def _problem(self, request: PlanRequestModel) -> PlanProblem:
        """The request's problem within the configured bounds. Raises InvalidRequest naming the field."""
        problem = request.to_problem(self.robots, max_waypoints=self.settings.max_waypoints)
        if request.timeout_ms is not None and request.timeout_ms > self.settings.max_timeout_ms:
            raise InvalidRequest(
                "timeout_ms",
                f"must be at most {self.settings.max_timeout_ms:g} ms (the server's maximum), "
                f"got {request.timeout_ms:g}",
            )
        if request.sample_rate_hz is not None:
            problem.check_sample_budget(request.sample_rate_hz, self.settings.max_samples)
        return problem

    def _deadline(
        self, request: PlanRequestModel, start: float, caller: float | None, margin_s: float
    ) -> Deadline:
        """The deadline that applies: timeout_ms (or the default), or the caller's if that is earlier."""
        if request.timeout_ms is not None:
            own = Deadline(start + request.timeout_ms / 1e3, f"its timeout_ms of {request.timeout_ms:g} ms")
        else:
            default_ms = self.settings.default_timeout_ms
            own = Deadline(start + default_ms / 1e3, f"the server's default timeout of {default_ms:g} ms")
        if caller is None or caller - margin_s >= own.at:
            return own
        left_ms = max(0.0, (caller - start) * 1e3)
        return Deadline(caller - margin_s, f"the client's deadline ({left_ms:.3g} ms were left when it arrived)")

    async def _plan(
        self, request: PlanRequestModel, problem: PlanProblem, start: float, deadline: float
    ) -> dict[str, Any]:
        intervals, inference_ms, warm_start, note = await self._warm_start(request, problem, deadline)
        options: dict[str, Any] = {
            "initial_intervals": intervals,
            "warm_start": warm_start,
            "model_version": self.model_version if intervals is not None else None,
            "refine": request.refine,
            "sample_rate_hz": None,  # sampled here, once the duration is known to keep them under max_samples
            "inference_ms": inference_ms,
            "knots_per_interval": request.knots_per_interval,
            "deadline": _sqp_deadline(deadline),
        }
        result = await self.pool.submit(problem, options, deadline)
        if intervals is not None and result["warm_start"] != "model":
            note = UNUSABLE_MODEL_NOTE
        result["warm_start_note"] = note
        timings: dict[str, float] = result["timings_ms"]
        if request.sample_rate_hz is not None:
            begin = time.monotonic()
            result["samples"] = await asyncio.to_thread(
                capped_samples, result["knots"], result["coefficients"], request.sample_rate_hz,
                self.settings.max_samples,
            )
            timings["samples"] = (time.monotonic() - begin) * 1e3
        timings["total"] = (time.monotonic() - start) * 1e3
        for stage in ("queue", "inference", "sqp", "total"):
            self.metrics.observe_stage(stage, float(timings.get(stage, 0.0)))
        self.metrics.sqp_iterations.observe(result.get("iterations", 0))
        return result

    async def _warm_start(
        self, request: PlanRequestModel, problem: PlanProblem, deadline: float
    ) -> tuple[np.ndarray | None, float, str, str | None]:
        """Initial intervals (None: heuristic), inference milliseconds, the label of the start used, and why it
        is not the one asked for (None when it is). "auto" is the heuristic: measured faster than the shipped
        model's start on engine v2 (0.77-0.92x, inference included; README)."""
        if request.warm_start != "model":
            return None, 0.0, "heuristic", None
        refusal = model_refusal(self.predictor, problem)
        if refusal is not None:
            return None, 0.0, "heuristic", refusal
        begin = time.monotonic()
        try:
            intervals = await self.batcher.submit(problem, deadline)
        except (Overloaded, DeadlineExceeded, Unavailable):
            raise
        except TrajplanError as exc:  # the model failed for this batch: plan from the heuristic instead
            log.warning("warm-start model failed, falling back to the heuristic: %s", exc.message)
            inference_ms = (time.monotonic() - begin) * 1e3
            return None, inference_ms, "heuristic", "the model failed: planned from the heuristic start"
        inference_ms = (time.monotonic() - begin) * 1e3
        return intervals, inference_ms, "model", None

    async def _predict(self, problems: list[PlanProblem]) -> list[np.ndarray | None]:
        """One forward pass for a batch, in the model's own thread so the event loop keeps serving."""
        assert self.predictor is not None
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._model_thread, self.predictor.predict, problems)

    # ------------------------------------------------------------------ bookkeeping

    def _admit(self) -> None:
        self._inflight += 1
        self._idle.clear()
        self.metrics.inflight.set(self._inflight)

    def _release(self) -> None:
        self._inflight -= 1
        self.metrics.inflight.set(self._inflight)
        if self._inflight == 0:
            self._idle.set()

    def _workers_ready(self, count: int) -> None:
        self.metrics.workers_ready.set(count)
        self._update_ready()

    def _update_ready(self) -> None:
        with contextlib.suppress(AttributeError):  # called from the pool before __init__ finished
            ready = self.ready
            self.metrics.ready.set(1 if ready else 0)
            if ready != self._reported_ready:
                self._reported_ready = ready
                for listener in self.ready_listeners:
                    listener(ready)
