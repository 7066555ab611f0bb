"""The planning service the adapters call: a call (`trajplan.runtime.requests`, core values: no wire schema) →
problem → batched model warm start (or the heuristic) → SQP worker pool → response dict; a Pareto front is one
such call planned for many jerk weights at once. Owns admission (bounded in-flight count of plans), deadlines,
draining and metrics. Imports nothing of `trajplan.api`."""

from __future__ import annotations

import asyncio
import functools
import json
import logging
import time
from collections.abc import Awaitable, Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from trajplan.config import Settings
from trajplan.core.front import MAX_WEIGHTS, check_jerk_weights, front_response
from trajplan.core.planner import PlanOptions, PlanResult
from trajplan.core.problem import check_sample_count
from trajplan.core.robot import RobotRegistry, shipped_robots
from trajplan.errors import DeadlineExceeded, ModelError, Overloaded, TrajplanError, Unavailable
from trajplan.metrics import Metrics
from trajplan.runtime.batcher import MicroBatcher
from trajplan.runtime.requests import FrontCall, PlanCall, RequestOptions, WarmStartChoice
from trajplan.runtime.workers import WorkerPool

if TYPE_CHECKING:
    import numpy as np

    from trajplan.core.planner import WarmStartLabel
    from trajplan.core.problem import PlanProblem
    from trajplan.core.warm_start import IntervalPredictor

log = logging.getLogger(__name__)

NO_MODEL_NOTE = "no model is loaded: planned from the heuristic start"
UNUSABLE_MODEL_NOTE = (
    "the model's prediction was unusable, or no trajectory inside the limits was found from it (or, with refine "
    "false, the heuristic start was better): planned from the heuristic start"
)


def model_refusal(predictor: IntervalPredictor | None, problem: PlanProblem, refine: bool = True) -> str | None:
    """Why `predictor` cannot give `problem`'s warm start (the response's `warm_start_note`), None if it can. With
    moving ends it serves fast mode only (`refine` False): its shape, predicted for the path at rest, is one of the
    candidates fast mode takes the best of (`bench/fast_mode.py --start-share 0.3`, session 18: the median gap to the
    refined plan 5.24 / 7.29 / 6.90 % from the heuristic alone → 2.03 / 2.37 / 2.04 % at 12 / 24 / 48 waypoints);
    the SQP from motion plans from the heuristic (the model's start was not measured there)."""
    if predictor is None:
        return NO_MODEL_NOTE
    if problem.robot != predictor.robot:
        return (
            f"no model is trained for robot {problem.robot} (the model {predictor.version} is for "
            f"{predictor.robot}): planned from the heuristic start"
        )
    if problem.n_waypoints > predictor.max_waypoints:
        return f"the model covers at most {predictor.max_waypoints} waypoints: planned from the heuristic start"
    if not problem.at_rest and refine:
        return "the model was trained on paths that start and end at rest: planned from the heuristic start"
    return predictor.untrained_motion(problem)


def chosen_start(
    choice: WarmStartChoice, predictor: IntervalPredictor | None, problem: PlanProblem, auto_min_waypoints: int,
    refine: bool = True,
) -> WarmStartChoice:
    """The start a request's `warm_start` choice plans from: "model" or "heuristic" as asked; "auto" the model
    where one is loaded, serves the path (`model_refusal`) and the path has at least `auto_min_waypoints`
    waypoints (0: never), else the heuristic. Unrefined (fast mode), "auto" takes the model wherever it serves
    the path (unless `auto_min_waypoints` is 0): the answer is then the best of the model's start, its blends (at
    rest) and the heuristic's, levelled, never worse than the heuristic's alone: at 12 waypoints 0.78 % above the
    refined plan where one span answers, 1.31 % over every answer (`bench/fast_mode.py`, median, session 18), where the
    heuristic's start alone is 10.8 % above the optimum (median of the 12–23-waypoint test paths of
    `data/gen3_v2`; bench/RESULTS.md session 13)."""
    if choice != "auto":
        return choice
    serves = predictor is not None and model_refusal(predictor, problem, refine) is None
    long_enough = problem.n_waypoints >= auto_min_waypoints or not refine
    return "model" if serves and auto_min_waypoints and long_enough else "heuristic"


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
        location, robot=settings.default_robot, torch_threads=settings.torch_threads,
        max_batch=settings.max_batch_size,
    )


def stored_model(settings: Settings) -> tuple[str, str] | None:
    """(robot, version) of the model a service with `settings` loads at start, read from its config.json without
    loading the weights (`trajplan robots`); None when it plans from the heuristic. Raises ModelError when the
    config cannot be read (the service would not start either)."""
    from trajplan.runtime import model_store

    location = model_store.model_location(settings)
    if location is None:
        return None
    if (location / model_store.CONFIG).is_file():
        folder = location
    else:
        folder = model_store.resolve(location, settings.default_robot)
    try:
        config = json.loads((folder / model_store.CONFIG).read_text())
        return str(config["robot"]), str(config.get("version", folder.name))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ModelError(f"model {folder}: cannot read its {model_store.CONFIG}: {exc}") from exc


def robot_list(robots: RobotRegistry, model: tuple[str, str] | None) -> dict[str, Any]:
    """The contract's GET /robots body: every profile of `robots` (`RobotProfile.describe`, by name) with the
    `model_version` of `model` ((robot, version) of the warm-start model) for the robot it was trained for, and
    None for the others (they plan from the heuristic start)."""
    entries = []
    for name in robots.names:
        entry = robots.load(name).describe()
        entry["model_version"] = model[1] if model is not None and model[0] == name else None
        entries.append(entry)
    return {"robots": entries}


def _sqp_deadline(deadline: float) -> float:
    """When the SQP stops and hands back its best feasible iterate [time.monotonic() s]: a tenth of the time
    left (at least 20 ms) before the request's deadline stays for the check, the reply and the samples."""
    left = deadline - time.monotonic()
    return deadline - max(0.1 * left, 0.02)


def completed(
    result: PlanResult, problem: PlanProblem, *, from_model: bool, note: str | None, ik_ms: float | None
) -> PlanResult:
    """`result` with what the planner does not know set on it: why its start is not the one asked for
    (`from_model`: the model's intervals were given; the planner fell back if its label is not "model"), and
    with poses the joint waypoints inverse kinematics found and its time `ik_ms` [ms]."""
    result.warm_start_note = UNUSABLE_MODEL_NOTE if from_model and result.warm_start != "model" else note
    if ik_ms is not None:
        result.waypoints = problem.waypoints
        result.timings_ms["ik"] = ik_ms
    return result


def capped_samples(
    result: PlanResult, rate_hz: float, max_samples: int, *, sample_format: str = "arrays",
    joint_names: Sequence[str] = (),
) -> dict[str, Any]:
    """Samples of `result`'s trajectory at `rate_hz` [Hz] (core.feasibility.sample_times), as arrays or, for
    `sample_format` "joint_trajectory", as a JointTrajectory shape naming `joint_names` (K,). Refused
    (InvalidRequest on `sample_rate_hz`) when they would be more than `max_samples` values
    (duration × rate × joints)."""
    from scipy.interpolate import BSpline

    from trajplan.core.feasibility import joint_trajectory, sample
    from trajplan.core.spline import DEGREE

    check_sample_count(float(result.knots[-1]), rate_hz, result.coefficients.shape[1], max_samples)
    arrays = sample(BSpline(result.knots, result.coefficients, DEGREE), rate_hz)
    return joint_trajectory(arrays, joint_names) if sample_format == "joint_trajectory" else arrays


@dataclass(frozen=True)
class WarmStart:
    """Where one plan's SQP starts: `intervals` (I − 1,) [s] from the model (None: the heuristic's), the forward
    pass's time [ms], the label of the start (`"model"` or `"heuristic"`) and why it is not the one asked for."""

    intervals: np.ndarray | None
    inference_ms: float
    label: WarmStartLabel
    note: str | None = None


HEURISTIC = WarmStart(None, 0.0, "heuristic")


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
        # The readiness state first: `ready` and `_update_ready` read it whenever the pool reports its workers.
        self._started = False
        self._stopped = False
        self.draining = False
        # Called on the event loop with the new value whenever `ready` changes (gRPC health follows it).
        self.ready_listeners: list[Callable[[bool], None]] = []
        self._reported_ready: bool | None = None
        self.pool = WorkerPool(
            settings.workers,
            robots=shipped_robots().names,  # parsed by every worker before it is ready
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
        """Plans admitted and not finished (a front counts one per jerk weight)."""
        return self._inflight

    @property
    def model_version(self) -> str | None:
        return self.predictor.version if self.predictor is not None else None

    def robot_list(self) -> dict[str, Any]:
        """The robots requests may name, with the loaded model's version for its robot (GET /robots)."""
        model = (self.predictor.robot, self.predictor.version) if self.predictor is not None else None
        return robot_list(self.robots, model)

    # ------------------------------------------------------------------ planning

    async def plan(self, call: PlanCall, *, deadline: float | None = None, margin_s: float = 0.0) -> dict[str, Any]:
        """Plan one call. deadline: time.monotonic() [s] of the caller (e.g. a gRPC client's deadline), which the
        service aims to meet `margin_s` [s] early; the earlier of it and the call's `timeout_ms` (or the default)
        applies, and a DeadlineExceeded message names the one that did.

        Returns the contract's response dict. Raises TrajplanError (InvalidRequest, InfeasibleProblem,
        Overloaded, DeadlineExceeded, Unavailable; an internal failure's details are logged, not returned).
        """
        start = time.monotonic()
        self._check_open()
        options = call.options
        options.check(self.settings.max_timeout_ms)
        budget = self._deadline(options, start, deadline, margin_s)

        def problem_of(ik_deadline: float | None = None) -> PlanProblem:
            problem = call.problem(
                self.robots, default_robot=self.settings.default_robot, max_waypoints=self.settings.max_waypoints,
                deadline=ik_deadline,
            )
            self._check_samples(options, problem, self.settings.max_samples)
            return problem

        # Waypoints are validated before admission (a bad request is a 422 even under load); poses need their
        # inverse kinematics, which runs admitted, in a thread (`bench/poses.py` measures what it costs), within
        # the deadline.
        given = problem_of() if call.path.poses is None else None

        async def planned() -> dict[str, Any]:
            begin = time.monotonic()
            problem = given if given is not None else await asyncio.to_thread(problem_of, budget.at)
            ik_ms = (time.monotonic() - begin) * 1e3 if given is None else None
            (warm,) = await self._warm_starts(options, [problem], budget.at)
            return await self._plan(options, problem, warm, start, budget.at, self.settings.max_samples, ik_ms)

        return await self._admitted(1, budget, planned)

    async def plan_front(
        self, call: FrontCall, *, deadline: float | None = None, margin_s: float = 0.0
    ) -> dict[str, Any]:
        """Plan one path for each of the call's `jerk_weights`: the model's starts for all of them in one
        forward pass (with `warm_start` "model"), then the SQP runs spread over the worker pool concurrently.
        At most min(MAX_WEIGHTS, max_batch_size) weights; their samples share the `max_samples` cap equally.
        deadline and margin_s as for `plan`; the deadline holds for the whole front, poses' inverse kinematics
        included. A front admits one plan per weight against `queue_size`.

        Returns `{"plans": [plan response per weight, same order], "front": [non-dominated {"jerk_weight",
        "duration", "jerk"}, shortest duration first]}`. A plan that fails for any weight fails the whole call
        with that plan's error (the first to fail; the others are cancelled): no partial front is returned.
        """
        start = time.monotonic()
        self._check_open()
        options = call.options
        options.check(self.settings.max_timeout_ms)
        max_weights = min(MAX_WEIGHTS, self.settings.max_batch_size)
        count = len(check_jerk_weights(call.jerk_weights, max_weights))
        budget = self._deadline(options, start, deadline, margin_s)
        max_samples = self.settings.max_samples // count
        problems_of = functools.partial(
            call.problems, self.robots, default_robot=self.settings.default_robot,
            max_waypoints=self.settings.max_waypoints, max_weights=max_weights,
        )
        given = problems_of() if call.path.poses is None else None  # validated before admission, as for one plan

        async def planned() -> dict[str, Any]:
            begin = time.monotonic()
            problems = given if given is not None else await asyncio.to_thread(problems_of, deadline=budget.at)
            ik_ms = (time.monotonic() - begin) * 1e3 if given is None else None
            self._check_samples(options, problems[0], max_samples)
            starts = await self._warm_starts(options, problems, budget.at)
            tasks = [
                asyncio.ensure_future(
                    self._plan(options, problem, warm, start, budget.at, max_samples, ik_ms, shared_stages=i == 0)
                )
                for i, (problem, warm) in enumerate(zip(problems, starts, strict=True))
            ]
            try:
                plans = await asyncio.gather(*tasks)
            finally:  # after the first failure the other plans are not waited for
                for task in tasks:
                    task.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)  # every outcome retrieved, none logged
            return front_response([p.jerk_weight for p in problems], plans)

        return await self._admitted(count, budget, planned)

    def _check_open(self) -> None:
        if self.draining or not self._started:
            self.metrics.rejections.labels(reason="draining").inc()
            raise Unavailable("the service is shutting down" if self.draining else "the service is starting")

    async def _admitted(
        self, plans: int, budget: Deadline, planned: Callable[[], Awaitable[dict[str, Any]]]
    ) -> dict[str, Any]:
        """Run `planned()` as `plans` admitted plans within `budget`, mapping its errors for the caller:
        Overloaded when admitting them would pass `queue_size`, DeadlineExceeded naming the deadline that
        applied, an internal error's details logged and not returned."""
        if self._inflight + plans > self.settings.queue_size:
            self.metrics.rejections.labels(reason="overloaded").inc()
            raise Overloaded(
                f"{self._inflight} plans in flight, {plans} more would pass the limit of {self.settings.queue_size}",
                retry_after_s=self.settings.retry_after_s,
            )
        self._admit(plans)
        try:
            loop = asyncio.get_running_loop()
            async with asyncio.timeout_at(loop.time() + (budget.at - time.monotonic())):
                return await planned()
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
            self._release(plans)

    @staticmethod
    def _check_samples(options: RequestOptions, problem: PlanProblem, max_samples: int) -> None:
        """Samples (if asked for) within `max_samples` values, judged before planning."""
        if options.sample_rate_hz is not None:
            problem.check_sample_budget(options.sample_rate_hz, max_samples)

    def _deadline(self, options: RequestOptions, start: float, caller: float | None, margin_s: float) -> Deadline:
        """The deadline that applies: timeout_ms (or the default), or the caller's if that is earlier."""
        if options.timeout_ms is not None:
            own = Deadline(start + options.timeout_ms / 1e3, f"its timeout_ms of {options.timeout_ms:g} ms")
        else:
            default_ms = self.settings.default_timeout_ms
            own = Deadline(start + default_ms / 1e3, f"the server's default timeout of {default_ms:g} ms")
        if caller is None or caller - margin_s >= own.at:
            return own
        left_ms = max(0.0, (caller - start) * 1e3)
        return Deadline(caller - margin_s, f"the client's deadline ({left_ms:.3g} ms were left when it arrived)")

    async def _plan(
        self, options: RequestOptions, problem: PlanProblem, warm: WarmStart, start: float, deadline: float,
        max_samples: int, ik_ms: float | None = None, *, shared_stages: bool = True,
    ) -> dict[str, Any]:
        """One problem through the worker pool from `warm`, its samples (at most `max_samples` values) added;
        `ik_ms`: milliseconds its poses' inverse kinematics took (None: no poses). `shared_stages`: observe the
        stages the call did once (inference, inverse kinematics, total); a front's other plans observe only
        their own queue and SQP time."""
        planner_options = PlanOptions(
            initial_intervals=warm.intervals,
            warm_start=warm.label,
            model_version=self.model_version if warm.intervals is not None else None,
            refine=options.refine,
            sample_rate_hz=options.sample_rate_hz,  # a whole number of periods long
            include_samples=False,  # sampled here, once the duration is known, to keep them under max_samples
            inference_ms=warm.inference_ms,
            knots_per_interval=options.knots_per_interval,
            deadline=_sqp_deadline(deadline),
        )
        result = completed(
            await self.pool.submit(problem, planner_options, deadline), problem,
            from_model=warm.intervals is not None, note=warm.note, ik_ms=ik_ms,
        )
        timings = result.timings_ms
        if options.sample_rate_hz is not None:
            begin = time.monotonic()
            result.samples = await asyncio.to_thread(
                capped_samples, result, options.sample_rate_hz, max_samples, sample_format=options.samples_shape,
                joint_names=self.robots.load(problem.robot).joint_names,
            )
            timings["samples"] = (time.monotonic() - begin) * 1e3
        timings["total"] = (time.monotonic() - start) * 1e3
        for stage in ("queue", "sqp") + (("inference", "total") if shared_stages else ()):
            self.metrics.observe_stage(stage, float(timings.get(stage, 0.0)))
        if ik_ms is not None and shared_stages:
            self.metrics.observe_stage("ik", ik_ms)
        self.metrics.sqp_iterations.observe(result.iterations)
        return result.to_dict()  # the adapters' form: the response's JSON object

    async def _warm_starts(
        self, options: RequestOptions, problems: list[PlanProblem], deadline: float
    ) -> list[WarmStart]:
        """The start of each problem (one path's, or one front's for many weights): where the request's choice
        means the model (`chosen_start`) all of them from one forward pass, else the heuristic's."""
        predictor = self.predictor
        minimum = self.settings.auto_model_min_waypoints
        if chosen_start(options.warm_start, predictor, problems[0], minimum, options.refine) != "model":
            return [HEURISTIC] * len(problems)
        # a front's problems share their path, robot and states
        refusal = model_refusal(predictor, problems[0], options.refine)
        if refusal is not None:
            return [WarmStart(None, 0.0, "heuristic", refusal)] * len(problems)
        begin = time.monotonic()
        try:
            predictions = await self.batcher.submit_many(problems, deadline)
        except (Overloaded, DeadlineExceeded, Unavailable):
            raise
        except TrajplanError as exc:  # the model failed for this batch: plan from the heuristic instead
            log.warning("warm-start model failed, falling back to the heuristic: %s", exc.message)
            inference_ms = (time.monotonic() - begin) * 1e3
            failed = WarmStart(None, inference_ms, "heuristic", "the model failed: planned from the heuristic start")
            return [failed] * len(problems)
        inference_ms = (time.monotonic() - begin) * 1e3
        return [WarmStart(intervals, inference_ms, "model") for intervals in predictions]

    async def _predict(self, problems: list[PlanProblem]) -> list[np.ndarray | None]:
        """One forward pass for a batch, in the model's own thread so the event loop keeps serving."""
        assert self.predictor is not None
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._model_thread, self.predictor.predict, problems)

    # ------------------------------------------------------------------ bookkeeping

    def _admit(self, plans: int) -> None:
        self._inflight += plans
        self._idle.clear()
        self.metrics.inflight.set(self._inflight)

    def _release(self, plans: int) -> None:
        self._inflight -= plans
        self.metrics.inflight.set(self._inflight)
        if self._inflight == 0:
            self._idle.set()

    def _workers_ready(self, count: int) -> None:
        self.metrics.workers_ready.set(count)
        self._update_ready()

    def _update_ready(self) -> None:
        ready = self.ready
        self.metrics.ready.set(1 if ready else 0)
        if ready != self._reported_ready:
            self._reported_ready = ready
            for listener in self.ready_listeners:
                listener(ready)
