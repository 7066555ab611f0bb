"""The engine: an SQP over the knot spans, with every constraint local to one span.

Variables: the span lengths h (S,) [s] and, at the S − 1 inner knots, each joint's velocity and acceleration;
where a waypoint interval has more than one span, also the position at every knot that is not a waypoint. Each
span's quintic follows from its end states, so every hull row (`span_kernel`) touches one span and its two knots,
and C⁴ continuity (jerk and snap equal on both sides of an inner knot) is an equality on two neighbouring spans:
the full-space QP is banded, its cost linear in the path length. No solver is built per path length: the kernel is
closed form, in loops compiled once (numba, `span_kernel`, `condensed_qp`) and cached on disk.

Each iteration:
1. the iterate is projected onto the interpolation conditions: the knot velocities and accelerations are those
   of the C⁴ spline through the knot positions (`span_kernel.knot_derivatives`, one banded LU for all joints),
   so every iterate passes every waypoint exactly;
2. the QP takes the rows near activity (|row| ≥ `screen_threshold` of its limit, or active in the last QP; the
   condensed QP screens the knot-state bounds the same way); a step that leaves a row outside is re-solved with
   that row added, so nothing is dropped unseen;
3. its Hessian is the exact Hessian of the Lagrangian (the kernel's second derivatives weighted by the last
   QP's multipliers, plus the jerk term's curvature). Short paths (≤ `condense_below` independent variables,
   `condense_free_below` with free knot positions) are condensed onto the spans and free positions,
   the reduced Hessian eigen-clipped as a whole and the dense QP solved by DAQP; long ones stay in the sparse
   full space and go to PIQP (a proximal interior-point method on the sparse KKT system), the Hessian
   eigen-clipped per span and joint (or, with `reduced_hessian_up_to`, that reduced Hessian banded:
   `_banded_reduced_hessian`);
4. the step is scaled uniformly in time to its best feasible scale (closed form at rest; with moving ends searched
   on the trajectory's three parts, `time_scaling`, and kept only where it lowers the merit), and a backtracking
   line search on the l1 merit f + ρ·(violation) accepts it; where the exact Hessian says the minimum along the
   step lies well beyond it (the clipped one overstates the curvature there), a longer step replaces the full
   one when it lowers the merit further (`_longer_step`).
One elastic variable (priced `ELASTIC_PRICE` per unit of limit) keeps a QP feasible from an iterate outside a
position range.
"""
from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import daqp
import numpy as np
import piqp
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from trajplan.core import banded_qp, condensed_qp
from trajplan.core import span_kernel as kernel
from trajplan.core.feasibility import LIMIT_KINDS
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import waypoint_knots
from trajplan.core.time_scaling import MovingEndsScaling, best_time_scale, feasible_time_scale

MIN_SPAN_S = 1e-3
# A span may grow by this fraction of itself per iteration, and shrink by half (to 2/3 along `_span_factors`' curve)
MAX_STEP_GROWTH = 1.0
MAX_POSITION_STEP = 0.5  # rad, per iteration, for a knot position that is no waypoint
ELASTIC_PRICE = 1e4
# The elastic variable's curvature in the dense QP, relative to the largest diagonal entry of the clipped Hessian.
# An absolute 1e-8 there (the Hessian's diagonal reaches 1e8 in the scaled variables) left DAQP's QPs so badly
# conditioned that 55–60 % of them cycled at 48 waypoints and were solved again with proximal iterations (measured,
# 30 tool paths each, `bench/RESULTS.md` session 8): 1e-6 relative made every one solve at the first try.
_ELASTIC_CURVATURE = 1e-6
_ELASTIC_LEAST = 1e-8  # ... and at least this
# Rows are imposed on [−(1 − δ), 1 − δ]: a solution accepted at the primal tolerance still keeps every limit.
_BOUND = 1.0 - 2e-6
_CONDENSE_AT_MOST = 600  # the dense fallback when the sparse QP fails, up to this many independent variables
_STALL_ITERATIONS = 3  # stop when the merit has gained less than the optimality tolerance over this many steps
# ... or less than `stall_tolerance` over `_SLOW_STALL_ITERATIONS` steps from iteration `_SLOW_PHASE_FROM` on. Without
# the floor a fast 6-iteration solve stopped at its 4th; over three steps a 55-waypoint path stopped at its 12th,
# 0.24 % short of its optimum (which it reached at the 17th): bench/RESULTS.md, session 13
_SLOW_PHASE_FROM = 10
_SLOW_STALL_ITERATIONS = 5
_SQRT_EPS = 1e-10  # J = Σ sqrt(E_k/T + ε) keeps the gradient finite for a joint that does not move


class SolverStatus(StrEnum):
    """Why the SQP stopped (the response's `solver_status`)."""

    CONVERGED = "converged"
    STALLED = "stalled"  # steps no longer pay (e.g. a time-optimal vertex approached by scaling)
    MAX_ITERATIONS = "max iterations"
    LINE_SEARCH_FAILED = "line search failed"
    QP_FAILED = "qp failed"
    DEADLINE = "deadline"  # the next iteration would have ended past the deadline
    NOT_REFINED = "not refined"  # refine false: no SQP ran


@dataclass(frozen=True)
class SolverSettings:
    """Options of the SQP."""

    max_iterations: int = 60
    tolerance: float = 1e-6  # primal: constraint violation, in units of the limits
    optimality_tolerance: float = 1e-6  # the QP's predicted decrease, relative to the objective
    # A full step that keeps every limit, was predicted to gain at most this (relative) and at most a tenth of the
    # last prediction, and gained what was predicted, ends the solve: the next QP would only confirm convergence
    # (`_final_step`).
    final_step_tolerance: float = 3e-4
    screen_threshold: float = 0.5  # rows at or above this fraction of their limit enter the QP
    # QPs with at most this many independent variables are condensed (dense). Tool paths, the planner's knots, against
    # 100, its value up to session 14 (bench/RESULTS.md, session 15): the median plan 0.38× the time at 128
    # waypoints, 0.49× at 160 (20 paths each), a median ratio of 0.80 at 200 (10 paths), objectives at most 0.9 %
    # higher and up to 7.8 % lower; at 240 waypoints mixed (median ratio 0.90, the median time 1.9× higher).
    # Condensed, more one-span plans stay inside their position ranges, so fewer are retried on 2 spans: the
    # pressed split's bound (`planner._PRESSED_PAST_BOUND`) keeps the retries that planned some 18–28 % lower
    condense_below: int = 200
    # ... and at most this many where knot positions are variables too (more knots per interval). Tool paths at 2
    # spans an interval, condensed against sparse (bench/RESULTS.md, session 14): 12 waypoints (88 independent
    # variables) 5.8×, 24 (184) 2.9×, 30 (232) 1.2× faster, 36 (280) as fast, 48 (376) 3.4× slower. Up to session 13
    # it was 64: condensed, the loadtest's seed-0 case 382 ended 1e-4 outside a position range (now a hard case)
    condense_free_below: int = 200
    # The sparse QPs of a spline with one span per interval and at most this many spans take the reduced Hessian,
    # banded (`_banded_reduced_hessian`); the others clip the span blocks one by one (the reduced Hessian is dense:
    # its cost grows with the square of the path, its eigen-clipping with the cube; with free knot positions it was
    # slower: 40-waypoint tool paths at 2 spans an interval took 2.5× the time). Off (0) by default: on 20 tool paths
    # of 200 waypoints 400 halved the SQP's time in all (92 → 46 s; median iterations 17 → 11.5), but its one-span
    # plans no longer leave a position range, so the planner no longer retries them on 2 spans an interval, which
    # had planned some of them 2–20 % lower (bench/RESULTS.md, session 14; `bench/early_stop.py --stop hessian`)
    reduced_hessian_up_to: int = 0
    # Splines of one span per waypoint interval with at least this many spans take the banded condensed QP
    # (`_banded_step`) instead of the dense (up to `condense_below`) or sparse one; 0: never. The 1,000-waypoint path
    # of `bench/long_path.py`: 19 SQP iterations to convergence in 1.2 s, where the sparse QP ran its 60 in 14.5 s;
    # 400-waypoint tool paths: median 1.0 s against 6.2 s. Against the dense condensed QP (DAQP), 20 tool paths
    # each, paired in one process (bench/RESULTS.md, session 22): median time ratio 0.91 at 128 waypoints, 0.70 at
    # 160, 0.61 at 200 (median 280 against 465 ms); plans apart by more than 1e-4 on 4 paths of each length, from
    # 0.20 % lower to 1.1 % higher at 128, −0.72 to +0.29 % at 160, −1.3 to +0.55 % at 200. Session 20 kept 201 on 8
    # paths at 200 waypoints (median ratio 0.94), before a screened QP was no longer solved twice for nothing
    # (`_linearly_kept`: 12–14 % of either engine's time on 13 converged 200-waypoint paths)
    banded_from: int = 150
    # On splines of at least this many spans the planner refines the positions of the knots between waypoints by
    # alternation (`SqpSolver.solve`'s `alternate`): its retries after a one-span plan left a position range, and
    # an explicit `knots_per_interval` (not the pressed split's retry); 0: never. As QP variables those positions
    # take the sparse QP there (more than `condense_free_below` independent variables). Seeded tool paths
    # (bench/RESULTS.md, session 21): retries at 200–1,000 waypoints 1.7–6.9× faster, plans 0.04–1.9 % higher; 60
    # waypoints at 4 knots an interval 4.7–10.8 % lower (0.40–0.76 s against 0.31–5.63 s), 120 at 2 6.6–15× faster,
    # from 2.1 % lower to 2.5 % higher (the sparse QP mostly stopped at its iteration cap)
    alternate_from: int = 201
    # The line search may extend a full step up to this multiple, where the exact Hessian puts the minimum along the
    # step beyond it (`_longer_step`; 1: never)
    longest_step: float = 4.0
    # From iteration `_SLOW_PHASE_FROM` on, stop ("stalled": the plan is "feasible", its optimality not proven) when the
    # merit gained at most this (relative) over the last `_SLOW_STALL_ITERATIONS` steps; None: no such stop, as
    # before the option existed (the dataset's ground truth converges fully). A near time-optimal path creeps along
    # its limits for tens of steps that gain a few 1e-5 each: against None, on the same tool paths from the heuristic
    # start, 1e-4 cut the SQP's time in all by 38 / 20 / 5 % over 60 / 40 / 8 paths of 24 / 48 / 200 waypoints (one
    # path 61 → 30 iterations), the objective at most 0.038 / 0.014 / 0.006 % higher, on 2 / 2 / 5 paths
    # (bench/RESULTS.md, session 13; `python bench/early_stop.py --stop stall` measures it); the others end as before.
    stall_tolerance: float | None = 1e-4
    # The banded QP's steps shrink their spans along 1 / (1 − αu) (`_span_factors`) on splines of at most this many
    # spans, along 1 + αu above (and off the banded QP); 0: never. Tool paths, paired against 1 + αu (bench/RESULTS.md,
    # session 26): median time ratio 0.87 at 200 waypoints (two sets of 20), 0.80 at 400 (20); at 1,000 (20) the
    # median 4.85 → 4.17 s, but 3 plans 10–12 % higher: their retries on the intervals that left a range now ended
    # inside every limit, where before they went on to the retry on 2 spans everywhere, which plans lower. 600 lies
    # between the lengths measured (400-waypoint retries on split intervals reach 443–535 spans) and is not tuned
    shrink_curve_up_to: int = 600


@dataclass(frozen=True)
class SqpOutcome:
    """What one solve returned: span lengths (S,) [s] and knot positions (S + 1, K) [rad]; position_multipliers
    (S, K): each span's and joint's sum of the last QP's multipliers on its Bézier position rows, the objective's
    gain per unit of position range (limit ratio) those rows would give up (0 where none was active)."""

    spans: np.ndarray
    knot_positions: np.ndarray
    converged: bool
    iterations: int
    return_status: SolverStatus
    solve_ms: float
    position_multipliers: np.ndarray


@dataclass(frozen=True)
class _Layout:
    """Where each quantity of a problem with S spans and K joints sits in the QP's variable vector.

    Order: spans (S), inner-knot velocities ((S − 1)·K), accelerations ((S − 1)·K), free knot positions.
    local (S, K, 6): the variable index of each span's end state (p0, v0, a0, p1, v1, a1), −1 when fixed.
    The condensed QP's variables u are the spans and the free positions: `u_columns` (S + F·K,) their indices in
    the vector; `free_slot` (S + 1,) each knot's row among the free knots, −1 where its position is fixed.
    """

    n_spans: int
    dof: int
    free_knots: np.ndarray  # (F,) knot indices whose positions are variables
    local: np.ndarray
    n_vars: int
    u_columns: np.ndarray
    free_slot: np.ndarray

    @classmethod
    def create(cls, dof: int, spans_per_interval: np.ndarray) -> _Layout:
        """The layout of a spline with `spans_per_interval` (I − 1,) knot spans in each waypoint interval."""
        at_waypoint = waypoint_knots(spans_per_interval)
        n_spans = int(at_waypoint[-1])
        knots = np.arange(n_spans + 1)
        inner = (knots > 0) & (knots < n_spans)
        is_free = np.ones(n_spans + 1, dtype=bool)
        is_free[at_waypoint] = False
        free = np.flatnonzero(is_free)
        velocity = np.full((n_spans + 1, dof), -1)
        velocity[inner] = n_spans + np.arange((n_spans - 1) * dof).reshape(-1, dof)
        acceleration = np.where(velocity >= 0, velocity + (n_spans - 1) * dof, -1)
        position = np.full((n_spans + 1, dof), -1)
        position[free] = n_spans + 2 * (n_spans - 1) * dof + np.arange(free.size * dof).reshape(-1, dof)
        per_knot = np.stack([position, velocity, acceleration], axis=-1)  # (S + 1, K, 3)
        local = np.concatenate([per_knot[:-1], per_knot[1:]], axis=-1)
        n_vars = n_spans + (2 * (n_spans - 1) + free.size) * dof
        u_columns = np.concatenate([np.arange(n_spans), np.arange(n_spans + 2 * (n_spans - 1) * dof, n_vars)])
        free_slot = np.full(n_spans + 1, -1, dtype=np.int64)
        free_slot[free] = np.arange(free.size)
        return cls(n_spans, dof, free, local, n_vars, u_columns, free_slot)

    @property
    def knot_states(self) -> slice:
        """Where the inner knots' velocities and accelerations sit in the variable vector."""
        return slice(self.n_spans, self.n_spans + 2 * (self.n_spans - 1) * self.dof)


@dataclass  # not frozen: made tens of times a plan, and a frozen dataclass's fields cost 0.1 µs each to set
class _Iterate:
    """A point on the interpolation manifold with its hull rows, span energies, objective and violation; the
    kernel's derivatives (`terms`) are evaluated when a QP is built around it, not for every trial point."""

    spans: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    states: np.ndarray  # (S, K, 6) each span's end states (p0, v0, a0, p1, v1, a1)
    hull: np.ndarray  # (S, K, R_hull) hull rows, limit-relative (position: from the range's centre)
    energy: np.ndarray  # (S, K) each span's jerk energy [rad²/s⁵]
    objective: float
    jerk_rms: np.ndarray  # (K,) sqrt(E_k / T + ε)
    duration: float  # T = Σ spans [s]
    energy_total: np.ndarray  # (K,) E_k, each joint's jerk energy over every span [rad²/s⁵]
    violation: float  # l1 sum of every hull row and knot state beyond its bound
    knot_ratios: np.ndarray  # (S + 1, K, 2) every knot's velocity and acceleration over its limit
    # (6,) the largest |hull row| per limit kind (position, velocity, acceleration, jerk), then the largest knot
    # velocity and acceleration, each over its limit
    maxima: np.ndarray

    @functools.cached_property
    def terms(self) -> kernel.SpanTerms:
        return kernel.span_terms(self.spans, self.states)


class _Scaling:
    """Per-problem constants: the limit each row is divided by, and which rows exist."""

    def __init__(self, problem: PlanProblem) -> None:
        limits = problem.limits
        bounded = limits.bounded
        lower = np.where(bounded, limits.position_lower, -1.0)
        upper = np.where(bounded, limits.position_upper, 1.0)
        half = (upper - lower) / 2
        self.centre = np.where(bounded, (upper + lower) / 2, 0.0)
        inverse = np.stack(
            [np.where(bounded, 1 / half, 0.0), 1 / limits.velocity, 1 / limits.acceleration, 1 / limits.jerk]
        )  # (4, K)
        kinds = kernel.ROW_LIMIT[kernel.HULL_ROWS]
        self.row_scale = inverse[kinds].T  # (K, R_hull)
        self.kernel_row_scale = np.ones((len(bounded), kernel.N_ROWS))  # (K, R): the hull rows' scale, 1 elsewhere
        self.kernel_row_scale[:, kernel.HULL_ROWS] = self.row_scale
        exists = (kinds != 0)[None, :] | bounded[:, None]
        self.row_exists = np.ascontiguousarray(np.broadcast_to(exists, self.row_scale.shape))
        self.velocity, self.acceleration, self.jerk = limits.velocity, limits.acceleration, limits.jerk
        self.bounded = bounded
        self.joint_lower = np.where(bounded, limits.position_lower, -np.inf)  # (K,) [rad], −∞ for continuous joints
        self.joint_upper = np.where(bounded, limits.position_upper, np.inf)
        # the waypoints' own position rows (I, K): limit-relative from the range's centre, 0 for continuous joints
        self.waypoint_rows = np.where(bounded, (problem.waypoints - self.centre) * inverse[0], 0.0)
        self.jerk_weight = problem.jerk_weight
        self.problem = problem
        states = problem.states
        self.end_velocities = np.stack([states.start_velocity, states.end_velocity])  # (2, K) [rad/s]
        self.end_accelerations = np.stack([states.start_acceleration, states.end_acceleration])  # (2, K)
        self._inner_limits: dict[int, np.ndarray] = {}

    @classmethod
    def of(cls, problem: PlanProblem) -> _Scaling:
        """The scaling of `problem`, made once for the problem planned last: fast mode weighs a plan's starts,
        blends and levelling in three passes over the same problem (30 µs each to make at 12 waypoints)."""
        global _LAST_SCALING
        last = _LAST_SCALING
        if last is not None and last.problem is problem:
            return last
        _LAST_SCALING = scaling = cls(problem)
        return scaling

    def inner_knot_state_limits(self, n_inner: int) -> np.ndarray:
        """The limit of every knot-state variable of the QP over `n_inner` inner knots (2·n_inner·K,): the
        velocity limits, then the acceleration limits, each in the QP's knot-state order (knot-major); made once
        per path length."""
        if n_inner not in self._inner_limits:
            self._inner_limits[n_inner] = np.concatenate(
                [np.tile(self.velocity, n_inner), np.tile(self.acceleration, n_inner)]
            )
        return self._inner_limits[n_inner]


_LAST_SCALING: _Scaling | None = None  # `_Scaling.of`'s one entry (a PlanProblem is immutable)


def _single_threaded_blas() -> None:
    """Limit every BLAS/LAPACK in this process (numpy's and scipy's OpenBLAS) to one thread, once. The engine's
    matrices have a few hundred rows at most and a process plans one problem at a time: a thread pool there only
    synchronises (measured in one process, `bench/core_solve.py`-like 48-waypoint tool paths with the other core
    busy: median 203–223 ms with OpenBLAS's default two threads, 46–48 ms with one). The service's workers get
    one thread from their environment already (`runtime.workers`); this covers planning in any other process
    (the CLI, the benchmarks, the dataset generator, a program that uses the core). Process-wide, so it is set
    when a solver is made: what makes an SqpSolver plans in this process."""
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        threadpool_limits(limits=1, user_api="blas")
        _BLAS_LIMITED = True


_BLAS_LIMITED = False


def _warm_up_cases() -> list[tuple[PlanProblem, int, int, int]]:
    """Problems that reach every compiled kernel: (problem, knots per interval, condense_below, banded_from)."""
    from trajplan.core.end_states import EndStates
    from trajplan.core.robot import JointLimits

    ones = np.ones(2)
    limits = JointLimits(-3 * ones, 3 * ones, ones, 2 * ones, 10 * ones)
    waypoints = np.array([[0.0, 0.0], [0.5, -0.3], [1.0, 0.2], [0.4, 0.6]])
    moving = EndStates(0.1 * ones, 0.0 * ones, -0.1 * ones, 0.0 * ones)
    at_rest = PlanProblem("warm-up", waypoints, limits, 0.5)
    return [
        (at_rest, 1, 64, 0), (PlanProblem("warm-up", waypoints, limits, 0.5, moving), 2, 64, 0), (at_rest, 2, 0, 0),
        (at_rest, 1, 0, 2),  # the banded QP (`_banded_step`), which long paths take
    ]


class SqpSolver:
    """Refines a start by SQP. Holds no per-shape state, so one instance serves every path length and is cheap
    to make; not thread-safe (use one per thread)."""

    def __init__(self, settings: SolverSettings | None = None) -> None:
        self.settings = settings or SolverSettings()
        _single_threaded_blas()

    def warm_up(self) -> float:
        """Compile the engine's kernels (numba), or load them from their on-disk cache, by solving small problems
        (condensed, sparse and banded, at rest and moving), so that no request pays for it. Returns the time
        it took [s]: seconds on a fresh install, tenths of a second from the cache."""
        began = time.perf_counter()
        for problem, knots_per_interval, below, banded_from in _warm_up_cases():
            solver = SqpSolver(
                SolverSettings(
                    max_iterations=3, condense_below=below, condense_free_below=below, banded_from=banded_from
                )
            )
            n_spans = knots_per_interval * (problem.n_waypoints - 1)
            positions = np.repeat(problem.waypoints, knots_per_interval, axis=0)[: n_spans + 1]
            spans = np.full(n_spans, 1.0 / knots_per_interval)
            solver.solve(problem, spans, positions, np.full(problem.n_waypoints - 1, knots_per_interval))
        # the banded QP's convexification, which the small problems' positive definite Hessians do not need, and the
        # test of a solution that stopped at the acceptable tolerance (`_banded_lazy_solution`), which theirs do not
        banded_qp.negative_eigenpairs(np.ones((1, 1, 7, 7)), np.eye(6)[None])
        banded_qp.rows_product(np.zeros(1, dtype=np.int64), np.zeros((1, banded_qp.ROW_WIDTH)), np.zeros(1))
        best_time_scale(1.0, 1.0, 0.5)  # compiled, and called from Python by the warm start and the evaluation too
        feasible_time_scale(1.0, 1.0, 1.0)  # ... as is this
        return time.perf_counter() - began

    def solve(
        self,
        problem: PlanProblem,
        spans: np.ndarray,
        knot_positions: np.ndarray,
        spans_per_interval: np.ndarray,
        deadline: float | None = None,
        alternate: bool = False,
        bring_back: bool = True,
    ) -> SqpOutcome:
        """Refine the trajectory through `knot_positions` (S + 1, K) [rad] at `spans` (S,) [s], with
        `spans_per_interval` (I − 1,) of the spans in each waypoint interval (the waypoints are the positions at
        `spline.waypoint_knots` of it). deadline: time.monotonic() [s] after which the best iterate so far is
        returned (status "deadline"). A solve that stops unconverged outside a limit returns the best iterate that
        was inside every limit, where there was one. `alternate`: the positions of the knots between waypoints
        are no QP variables but refined by alternation (`_alternated`); `bring_back`: where its held solve ends
        outside a limit, the knots move back inside (off where a retry on more spans follows: it plans lower)."""
        counts = np.asarray(spans_per_interval, dtype=np.int64)
        if counts.sum() != len(spans):
            raise ValueError(f"{len(spans)} spans for {counts.sum()} spans per interval in all")
        layout = _Layout.create(problem.dof, counts)
        spans, knot_positions = np.asarray(spans, dtype=float), np.asarray(knot_positions, dtype=float)
        if alternate and layout.free_knots.size:
            return self._alternated(problem, spans, knot_positions, layout, deadline, bring_back)
        return self._solved(problem, spans, knot_positions, layout, deadline)

    def _solved(
        self, problem: PlanProblem, spans: np.ndarray, knot_positions: np.ndarray, layout: _Layout,
        deadline: float | None,
    ) -> SqpOutcome:
        """`solve` on `layout` (every knot position its `free_knots` do not name is held)."""
        start = time.perf_counter()
        scaling = _Scaling.of(problem)
        current = _project(scaling, np.maximum(spans, MIN_SPAN_S), knot_positions)
        inside = current if _inside(current) else None  # the best iterate inside every limit so far
        multipliers: np.ndarray | None = None
        penalty = 1.0
        history: list[float] = []
        status, converged, iteration = SolverStatus.MAX_ITERATIONS, False, 0
        last_duration, last_predicted = 0.0, np.inf
        stall_tolerance = self.settings.stall_tolerance
        for iteration in range(1, self.settings.max_iterations + 1):
            began = time.monotonic()
            if deadline is not None and began + last_duration > deadline:
                status, iteration = SolverStatus.DEADLINE, iteration - 1
                break
            screened = _screened_step(scaling, layout, current, multipliers, self.settings)
            if screened is None:
                status = SolverStatus.QP_FAILED
                break
            step, full_step = screened
            multipliers = step.multipliers
            penalty = max(penalty, 1.5 * step.largest_multiplier)
            predicted = -step.model_change
            if current.violation <= self.settings.tolerance and predicted <= self.settings.optimality_tolerance * (
                1.0 + abs(current.objective)
            ):
                status, converged = SolverStatus.CONVERGED, True
                break
            searched = _line_search(scaling, layout, current, step, full_step, penalty, self.settings.longest_step)
            if searched is None:
                status = SolverStatus.LINE_SEARCH_FAILED
                converged = current.violation <= self.settings.tolerance and predicted <= 1e-4 * abs(current.objective)
                break
            accepted, alpha = searched
            history.append(accepted.objective + penalty * accepted.violation)
            final = alpha == 1.0 and _final_step(current, accepted, predicted, last_predicted, self.settings)
            current, last_predicted = accepted, predicted
            if _inside(current) and (inside is None or current.objective < inside.objective):
                inside = current
            if final:
                status, converged = SolverStatus.CONVERGED, True
                break
            last_duration = time.monotonic() - began
            if _stalled(history, _STALL_ITERATIONS, self.settings.optimality_tolerance) or (
                stall_tolerance is not None and iteration >= _SLOW_PHASE_FROM
                and _stalled(history, _SLOW_STALL_ITERATIONS, stall_tolerance)
            ):
                status = SolverStatus.STALLED
                break
        if not converged and not _inside(current) and inside is not None:
            # stopped (iteration cap, deadline, stall) just outside a limit: the best iterate inside them all is the
            # answer (measured: a 1,000-waypoint path ended its 60 iterations 1e-6 of a range outside and was
            # planned again with more spans, 253 s in all; its one-span solve took 50 s)
            current = inside
        return SqpOutcome(
            spans=current.spans,
            knot_positions=current.positions,
            converged=converged,
            iterations=iteration,
            return_status=status,
            solve_ms=(time.perf_counter() - start) * 1e3,
            position_multipliers=(
                np.zeros((layout.n_spans, layout.dof)) if multipliers is None
                else np.abs(multipliers[:, :, _POSITION_HULL_ROWS]).sum(axis=2)
            ),
        )

    def _alternated(
        self, problem: PlanProblem, spans: np.ndarray, knot_positions: np.ndarray, layout: _Layout,
        deadline: float | None, bring_back: bool,
    ) -> SqpOutcome:
        """`solve` with the knots between waypoints (`layout.free_knots`) refined by alternation: the spline is
        solved with every knot held (the one-span engine: dense or banded, whatever the free knots' count), then,
        round by round, those knots move to the least jerk that keeps every limit at the spans reached
        (`_least_jerk_positions`) and the spline is solved again from there, held. A round is kept where it ends
        inside every limit and lower; none is solved where the move alone gains less than `_ALTERNATION_GAIN`
        (relative; "stalled"). With `bring_back`, where the held solve ended outside a limit, the move brings the
        rows outside back towards their bounds, and a round is solved where that puts the curve inside (a
        1,000-waypoint tool path's retries ended 0.3 % outside a range, and the path was refused:
        bench/RESULTS.md, session 23). Never "converged": the positions' optimality is not proven."""
        start = time.perf_counter()
        scaling = _Scaling.of(problem)
        held = _Layout.create(problem.dof, np.ones(len(spans), dtype=np.int64))
        outcome = self._solved(problem, spans, knot_positions, held, deadline)
        iterations, status = outcome.iterations, outcome.return_status
        best = _project(scaling, outcome.spans, outcome.knot_positions)
        for _ in range(_ALTERNATION_ROUNDS if bring_back or _inside(best) else 0):
            if deadline is not None and time.monotonic() > deadline:
                status = SolverStatus.DEADLINE
                break
            moved = _least_jerk_positions(scaling, best, layout.free_knots)
            if _inside(best):
                if _project(scaling, best.spans, moved).objective > best.objective * (1.0 - _ALTERNATION_GAIN):
                    status = SolverStatus.STALLED
                    break
            elif not _inside(_project(scaling, best.spans, moved)):
                break  # the held solve ended outside a limit, and the move does not bring it back inside
            again = self._solved(problem, best.spans, moved, held, deadline)
            iterations += again.iterations
            reached = _project(scaling, again.spans, again.knot_positions)
            if not (_inside(reached) and (reached.objective < best.objective or not _inside(best))):
                status = SolverStatus.STALLED
                break
            outcome, best, status = again, reached, again.return_status
        else:
            if _inside(best):
                status = SolverStatus.MAX_ITERATIONS
        return replace(
            outcome, converged=False, iterations=iterations, return_status=status,
            solve_ms=(time.perf_counter() - start) * 1e3,
        )


# Alternation (`SqpSolver._alternated`): rounds at most, and the relative gain of the least-jerk move alone below
# which no solve follows it. On tool paths of 200–1,000 waypoints a first round gained 0.03–2.3 % in all, a second
# 0.05–0.24 %, each costing a solve of 0.1–4 s; the move alone gained 0.02–0.72 % in a first round, 0.026–0.095 % in
# a second (bench/RESULTS.md, session 21)
_ALTERNATION_ROUNDS = 8
_ALTERNATION_GAIN = 1e-3
_POSITION_WINDOW = 240  # free knots one least-jerk QP moves together; more are moved a window at a time
# knots: a free knot's response (the knot states' change per unit of its position) is below 1e-14 of its largest this
# far away (it decays by about 0.44 a knot: 0.44^48 = 8e-18), so a least-jerk step takes the spans and knots within
# this of its free knots (`_least_jerk_step`), the others held: its arrays grow with the window, not the path
_RESPONSE_REACH = 48
# A row outside its limit is moved back to its bound where the position box lets it move at least this many times
# its excess (`_least_jerk_step`)
_MOVE_BACK_REACH = 2.0


def _least_jerk_positions(scaling: _Scaling, iterate: _Iterate, free_knots: np.ndarray) -> np.ndarray:
    """Knot positions (S + 1, K) [rad]: `iterate`'s, with those at `free_knots` (F,) moved (by at most
    `MAX_POSITION_STEP`) to each joint's least jerk energy that keeps every limit at the iterate's spans (a row
    outside its limit that the knots can move `_MOVE_BACK_REACH` times its excess: back to its bound). At fixed
    spans the knot velocities and accelerations are linear in the positions (the continuity equations), and so is
    every hull row and knot-state bound, while a joint's energy is quadratic in them: one convex QP per joint
    (DAQP), exact. Least energy at a fixed duration is the least RMS jerk J; the time T is left to the next solve.
    More than `_POSITION_WINDOW` free knots are moved a window at a time, the others held."""
    positions = iterate.positions.copy()
    for first in range(0, free_knots.size, _POSITION_WINDOW):
        window = free_knots[first : first + _POSITION_WINDOW]
        current = iterate if first == 0 else _project(scaling, iterate.spans, positions)
        positions[window] += _least_jerk_step(scaling, current, window)
    return positions


def _least_jerk_step(scaling: _Scaling, iterate: _Iterate, free_knots: np.ndarray) -> np.ndarray:
    """`_least_jerk_positions`' step (F, K) [rad] of the positions at `free_knots` (F,), the others held; a joint
    whose QP fails keeps its positions."""
    n_spans, dof, n_free = iterate.spans.size, iterate.positions.shape[1], free_knots.size
    # the knots lo … hi: those the free knots' response reaches, the rest held (`_RESPONSE_REACH`)
    lo = max(int(free_knots.min()) - _RESPONSE_REACH, 0)
    hi = min(int(free_knots.max()) + _RESPONSE_REACH, n_spans)
    terms = iterate.terms
    response = _knot_state_response(iterate.spans[lo:hi], free_knots - lo, dof)  # (2, hi − lo + 1, F)
    moved = np.zeros((hi - lo + 1, n_free))
    moved[free_knots - lo, np.arange(n_free)] = 1.0
    local = np.stack([moved[:-1], response[0, :-1], response[1, :-1], moved[1:], response[0, 1:], response[1, 1:]], 1)
    flat = local.reshape(-1, n_free)
    # a free knot's reach decays by about 0.44 a knot: its far entries are rounding, and sparse the product is cheap
    flat_sparse = sp.csr_matrix(np.where(np.abs(flat) > 1e-14 * np.abs(flat).max(axis=0), flat, 0.0))
    hessian = np.asarray(flat_sparse.T @ (terms.energy_dd_state[lo:hi] @ local).reshape(-1, n_free))  # (F, F)
    scale = 1.0 / max(float(np.max(np.diagonal(hessian))), 1e-300)
    hessian = hessian * scale + 1e-9 * np.eye(n_free)  # DAQP factors it: a ridge keeps it definite
    hull_rows = terms.d_state[lo:hi, kernel.HULL_ROWS] @ local  # (hi − lo, R_hull, F) before each joint's row scale
    knot_rows = response[:, 1:-1]  # (2, hi − lo − 1, F): knots lo + 1 … hi − 1, before each joint's limits
    # how far each row can move within the box, per unit of its scale: a row that cannot reach its bound is left out
    hull_reach = MAX_POSITION_STEP * np.abs(hull_rows).sum(axis=2)
    knot_reach = MAX_POSITION_STEP * np.abs(knot_rows).sum(axis=2)
    step = np.zeros((n_free, dof))
    for k in range(dof):
        row_scale = scaling.row_scale[k]
        hull = iterate.hull[lo:hi, k]
        span, row = np.nonzero(scaling.row_exists[k] & (np.abs(hull) + hull_reach * row_scale > _BOUND))
        knot_limits = np.array([scaling.velocity[k], scaling.acceleration[k]])[:, None]
        knot_values = iterate.knot_ratios[lo + 1 : hi, k].T  # (2, hi − lo − 1)
        kind, knot = np.nonzero(np.abs(knot_values) + knot_reach / knot_limits > _BOUND)
        rows = np.concatenate([
            hull_rows[span, row] * row_scale[row][:, None], knot_rows[kind, knot] / knot_limits[kind],
        ])
        values = np.concatenate([hull[span, row], knot_values[kind, knot]])
        cost = scale * (flat_sparse.T @ terms.energy_d_state[lo:hi, k].ravel())
        box = np.full(n_free, MAX_POSITION_STEP)
        # a row inside its limit stays inside (or, between the bound and the limit, does not grow); a row outside
        # that these knots can move well past its bound is brought back to it (from a solve that ended outside a
        # range: the move may bring the curve inside, which spans alone did not), the others do not grow; where
        # that QP has no solution, every row outside just does not grow
        reach = np.concatenate([hull_reach[span, row] * row_scale[row], knot_reach[kind, knot] / knot_limits[kind, 0]])
        excess = np.abs(values) - _BOUND
        back = (np.abs(values) > 1.0 + _INSIDE_TOLERANCE) & (reach >= _MOVE_BACK_REACH * excess)
        for required in ([back] if back.any() else []) + [np.zeros_like(back)]:
            upper = np.concatenate([box, np.where(required, _BOUND - values, np.maximum(_BOUND - values, 0.0))])
            lower = np.concatenate([-box, np.where(required, -_BOUND - values, np.minimum(-_BOUND - values, 0.0))])
            solved = _dense_qp(hessian, cost, rows, upper, lower)
            if solved is not None:
                step[:, k] = solved[0]
                break
    return step


def _knot_state_response(spans: np.ndarray, free_knots: np.ndarray, dof: int) -> np.ndarray:
    """(2, S + 1, F): every knot's velocity and acceleration per unit position at each of `free_knots` (F,), the
    ends held (the interpolation's continuity solve, `kernel.knot_derivatives`, is the same for every joint: one
    solve moves `dof` free knots at once, one in each joint's column)."""
    n_free = free_knots.size
    response = np.zeros((2, spans.size + 1, n_free))
    zero_ends = np.zeros((2, dof))
    for first in range(0, n_free, dof):
        batch = np.arange(first, min(first + dof, n_free))
        unit = np.zeros((spans.size + 1, dof))
        unit[free_knots[batch], np.arange(batch.size)] = 1.0
        velocities, accelerations = kernel.knot_derivatives(spans, unit, zero_ends, zero_ends)
        response[0][:, batch], response[1][:, batch] = velocities[:, : batch.size], accelerations[:, : batch.size]
    return response


_POSITION_HULL_ROWS = np.flatnonzero(kernel.ROW_LIMIT == 0)  # the kernel rows bounded by a position range


def _stalled(history: list[float], steps: int, tolerance: float) -> bool:
    """Whether the merit (`history`, one value per accepted step) gained at most `tolerance` (relative) over the
    last `steps` steps."""
    return len(history) > steps and history[-steps - 1] - history[-1] <= tolerance * (1.0 + abs(history[-1]))


_INSIDE_TOLERANCE = 1e-9  # a row at its limit up to rounding (a time-scaled start touches its limits) is inside


def _inside(iterate: _Iterate) -> bool:
    """Whether every hull row and knot state of `iterate` keeps its limit (not the tightened bound the QPs
    impose)."""
    return bool(iterate.maxima.max() <= 1.0 + _INSIDE_TOLERANCE)


_MODEL_AGREEMENT = 0.1  # |achieved − predicted| decrease, relative to the prediction
_FAST_CONTRACTION = 0.1  # predicted decrease over the previous step's


def _final_step(
    current: _Iterate, accepted: _Iterate, predicted: float, previous: float, settings: SolverSettings
) -> bool:
    """Whether the full step from `current` to `accepted` ends the solve: it kept every limit, its QP predicted a
    decrease of at most `final_step_tolerance` (relative to the objective) and at most `_FAST_CONTRACTION` of the
    `previous` step's, and the objective fell by the prediction within `_MODEL_AGREEMENT`. The iteration is then
    in its fast phase with a model exact to first order (measured on 6–48-waypoint paths: each predicted decrease
    0.01–0.06× the last one's there), so the next step could gain a few 1e-5 of the objective at most (measured,
    `bench/early_stop.py`: ≤ 2.0e-5 on 320 paths of 6–48 waypoints) and its QP is not built. A slow phase (a
    near time-optimal path creeping along a limit, each step ≈ the last) does not stop here."""
    scale = 1.0 + abs(current.objective)
    achieved = current.objective - accepted.objective
    return (
        accepted.violation <= settings.tolerance
        and predicted <= min(settings.final_step_tolerance * scale, _FAST_CONTRACTION * previous)
        and abs(achieved - predicted) <= _MODEL_AGREEMENT * max(predicted, settings.optimality_tolerance * scale)
    )


def kernel_limit_figures(
    problem: PlanProblem, candidates: list[np.ndarray]
) -> list[tuple[dict[str, float], float, float]]:
    """For each candidate `spans` (I − 1,) [s]: the limit ratios per kind (the Bézier-hull bound that
    `planner.final_check` computes from a spline), duration T [s] and J [rad/s³] of the interpolating
    spline through the problem's waypoints, from the engine's kernel: no spline is built, so candidate time laws
    are compared at a fraction of the cost of evaluating them."""
    scaling = _Scaling.of(problem)
    return [_figures(scaling, _project(scaling, np.asarray(spans, dtype=float), problem.waypoints))
            for spans in candidates]


def _figures(scaling: _Scaling, iterate: _Iterate) -> tuple[dict[str, float], float, float]:
    """`iterate`'s limit ratios per kind (position: the hull and the waypoints), duration T [s] and J [rad/s³]
    (without the solver's ε)."""
    position, *moving = _limit_maxima(iterate)
    waypoint_ratio = float(np.max(np.abs(scaling.waypoint_rows), initial=0.0))
    ratios = dict(zip(LIMIT_KINDS, [max(position, waypoint_ratio), *moving], strict=True))
    return ratios, iterate.duration, float(np.sqrt(iterate.energy_total / iterate.duration).sum())


# How far fast mode's levelling moves each interval towards the time its own tightest limit allows, tried in this
# order until one lowers the objective (`levelled_intervals`)
_LEVEL_FRACTIONS = (1.0, 0.5, 0.25)
_HULL_KIND = kernel.ROW_LIMIT[kernel.HULL_ROWS]  # (R_hull,) each hull row's limit kind, LIMIT_KINDS' order
_HULL_ROWS_BY_KIND = [np.flatnonzero(kind == _HULL_KIND) for kind in range(4)]  # LIMIT_KINDS' order
_TIME_ORDER = _HULL_KIND.astype(float)  # (R_hull,) the power of 1/h a row scales with in time (position: 0)


def levelled_intervals(
    problem: PlanProblem, intervals: np.ndarray
) -> tuple[np.ndarray, dict[str, float], float] | None:
    """`intervals` (I − 1,) [s], a time law at its best uniform time scale, with each interval shortened towards
    the time its own tightest velocity, acceleration or jerk bound allows, then the whole at its best uniform time
    scale (with moving ends the searched one, `_moving_ends_scaling`): the first of the fractions
    `_LEVEL_FRACTIONS` of that move that lowers the objective inside every limit, as its intervals, limit ratios per
    kind and objective; None where none does.

    A uniform time scale stops at the one interval that reaches a limit first, so a time law whose shape is off
    leaves the other intervals slack: each interval's tightness t = max over its hull rows and knot states of
    |ratio|^(1/order) (order 1, 2, 3 for velocity, acceleration, jerk: a span shortened by t reaches its
    limit, were the curve's shape kept) says how much of it the shape wastes. One levelling step, h·(t/t_max)^f,
    costs a projection and a scale per fraction (closed form at rest)."""
    scaling = _Scaling.of(problem)
    current = _project(scaling, np.asarray(intervals, dtype=float), np.asarray(problem.waypoints, dtype=float))
    tightness = _interval_tightness(current)
    if tightness.max() <= 0.0:  # a path that does not move
        return None
    relative = tightness / tightness.max()
    for fraction in _LEVEL_FRACTIONS:
        spans = current.spans * relative**fraction
        if problem.at_rest:
            trial = _project(scaling, spans, current.positions)
            trial = _time_scaled(scaling, trial)
        else:
            factor = _moving_ends_scaling(scaling, spans, current.positions, 1.0).best_scale()
            trial = _project(scaling, spans * factor, current.positions)
        if _inside(trial) and trial.objective < current.objective:
            ratios, duration, jerk = _figures(scaling, trial)
            lam = problem.jerk_weight
            return trial.spans, ratios, lam * jerk + (1 - lam) * duration
    return None


def _interval_tightness(iterate: _Iterate) -> np.ndarray:
    """(S,) each span's largest |ratio|^(1/order) over its velocity, acceleration and jerk hull rows and its two
    knots' velocity and acceleration ratios (`levelled_intervals`)."""
    moving = _TIME_ORDER > 0
    hull = np.abs(iterate.hull[:, :, moving]) ** (1.0 / _TIME_ORDER[moving])
    knots = np.maximum(np.abs(iterate.knot_ratios[..., 0]), np.sqrt(np.abs(iterate.knot_ratios[..., 1]))).max(axis=1)
    return np.maximum(hull.max(axis=(1, 2)), np.maximum(knots[:-1], knots[1:]))


def moving_ends_figures(
    problem: PlanProblem, candidates: list[np.ndarray]
) -> list[tuple[float, dict[str, float], float]]:
    """With moving ends, for each candidate `spans` (I − 1,) [s]: the best uniform time scale of the interpolating
    spline through the problem's waypoints in its end states (`MovingEndsScaling.best_scale`, every limit at 1),
    and the limit ratios per kind and the objective at that scale, from the engine's kernel (no spline is built,
    as `kernel_limit_figures` at rest)."""
    scaling = _Scaling.of(problem)
    positions = np.asarray(problem.waypoints, dtype=float)
    figures = []
    for spans in candidates:
        moving = _moving_ends_scaling(scaling, np.asarray(spans, dtype=float), positions, 1.0)
        factor = moving.best_scale()
        figures.append((factor, moving.ratios(factor), moving.objective(factor)))
    return figures


def _limit_maxima(iterate: _Iterate) -> list[float]:
    """The largest ratio to its limit of each kind (position, velocity, acceleration, jerk) over the hull rows
    and the knot states (position: the hull alone)."""
    m = iterate.maxima
    return [float(m[0]), float(max(m[1], m[4])), float(max(m[2], m[5])), float(m[3])]


def _screened_step(
    scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None, settings: SolverSettings
) -> tuple[_Step, _Iterate] | None:
    """The QP step with rows screened by activity; rows that the full step drives outside their limit (while left
    out of the QP) are added and the QP solved again, at most three times. Where the QP's linearisation of every
    such row holds at the step, the step stands as it is (`_linearly_kept`)."""
    extra: tuple[np.ndarray, np.ndarray] | None = None
    reuse = _CondensedReuse()  # the attempts share their iterate: each reuses its condensed objective and active set
    for attempt in range(4):
        step = _solve_qp(scaling, layout, current, multipliers, settings, extra, reuse)
        if step is None:
            return None
        trial = _project(scaling, *_stepped(layout, current, step, 1.0))
        if attempt == 3 or trial.maxima.max() <= 1.0:  # every row inside its limit: none was missed
            return step, trial
        missed, missed_knots, any_missed = kernel.missed_rows(
            trial.hull, step.screened, trial.knot_ratios, step.knots_screened
        )
        if not any_missed or _linearly_kept(scaling, layout, current, step, missed, missed_knots):
            return step, trial
        extra = (missed, missed_knots) if extra is None else (extra[0] | missed, extra[1] | missed_knots)
    raise AssertionError("unreachable")


def _linearly_kept(
    scaling: _Scaling, layout: _Layout, current: _Iterate, step: _Step, missed: np.ndarray, missed_knots: np.ndarray
) -> bool:
    """Whether the QP's linearisation of the rows it left out that the full `step` drives outside their limits
    (hull rows `missed` (S, K, R_hull), inner knot states `missed_knots` (S + 1, K, 2)) keeps each inside at the
    step, up to `_LAZY_TOLERANCE` (`_linearised_rows`). Then the QP holding them has this step for its solution too
    (the optimum of a relaxation that keeps the added rows is optimal with them), and solving it again would only
    repeat it: the rows break their limits through the linearisation's error, which the line search answers.
    Tool paths at 200 waypoints: 7 of one plan's 22 QPs were such repeats."""
    hull, knot_ratios = _linearised_rows(scaling, layout, current, step, missed, missed_knots)
    bound = _BOUND + _LAZY_TOLERANCE
    return bool(np.all(np.abs(hull) <= bound) and np.all(np.abs(knot_ratios) <= bound))


def _linearised_rows(
    scaling: _Scaling, layout: _Layout, current: _Iterate, step: _Step, hull_rows: np.ndarray, knot_rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The values at the full `step` of the hull rows `hull_rows` (S, K, R_hull) names, limit-relative (M,) in
    row-major order, and of the inner knot states `knot_rows` (S + 1, K, 2) names, over their limits (in the
    order of the QP's knot-state variables), as the QP linearises them around `current`."""
    delta = step.x * step.scale  # true units
    s_idx, k_idx, r_idx = np.nonzero(hull_rows)
    index = layout.local[s_idx, k_idx]  # (M, 6) the variables of each row's span end states, −1 where fixed
    local = np.concatenate([delta[s_idx][:, None], np.where(index >= 0, delta[np.maximum(index, 0)], 0.0)], axis=1)
    terms = current.terms
    gradients = kernel.row_gradients(
        terms.d_h, terms.d_state, scaling.row_scale, s_idx, k_idx, r_idx, np.ones(s_idx.size)
    )
    hull = current.hull[s_idx, k_idx, r_idx] + np.einsum("mi,mi->m", gradients, local)
    knot_ratios = current.knot_ratios[1:-1].transpose(2, 0, 1).ravel() + step.x[layout.knot_states]
    return hull, knot_ratios[knot_rows[1:-1].transpose(2, 0, 1).ravel()]


def _stepped(layout: _Layout, current: _Iterate, step: _Step, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Spans (S,) and knot positions (S + 1, K) a fraction `alpha` along `step`."""
    n_spans = layout.n_spans
    delta = step.x * step.scale
    if step.reciprocal_shrink:
        spans = np.maximum(current.spans * _span_factors(alpha * step.x[:n_spans]), MIN_SPAN_S)
    else:
        spans = np.maximum(current.spans + alpha * delta[:n_spans], MIN_SPAN_S)
    positions = current.positions.copy()
    if layout.free_knots.size:
        positions[layout.free_knots] += alpha * delta[n_spans + 2 * (n_spans - 1) * layout.dof :].reshape(
            -1, layout.dof
        )
    return spans, positions


def _span_factors(u: np.ndarray) -> np.ndarray:
    """Each span's factor (S,) at the scaled span step `u` (S,) (a fraction of the span): 1 + u where the span
    grows, 1 / (1 − u) where it shrinks. Both agree with the QP's linearisation to first order. The term of a hull
    row that goes as 1/h (the knots' displacement over the span, most of a velocity row) is then exactly linear in a
    shrinking span's u, so a row the QP holds at its bound is not carried past it by that term's curvature. Along
    1 + u a span halved in one step took such a row from its linearised 1.0 to 1.3, the time scale that repairs it
    cost more than the step gained, and the line search halved the step (a 200-waypoint tool path: 12 of its 19
    steps). The banded QP's steps take it up to `SolverSettings.shrink_curve_up_to` spans (`_Step.reciprocal_shrink`;
    the figures there): on 200-waypoint tool paths plans 0.18–2.5 % lower on 5 of 40 and 0.18–0.71 % higher on 2 (all
    stalled), the others within 0.09 %. The shorter paths' QPs do not: their position rows, linear in h through h·v,
    become curved, and 6 of 160 tool paths of 24–36 waypoints ended 0.1–47 % higher, none lower by more than 0.1 %
    (bench/RESULTS.md, session 26)."""
    return np.where(u < 0.0, 1.0 / (1.0 - np.minimum(u, 0.0)), 1.0 + u)


def _shrink_curvature(span_gradient: np.ndarray, u: np.ndarray) -> float:
    """The objective's second derivative along the step that `_span_factors`' curve adds to the QP's xᵀHx: a
    shrinking span moves by u + u²·α + … (scaled), so 2 Σ g u² over those spans, `span_gradient` (S,) ∂f/∂u."""
    shrinking = u < 0.0
    return 2.0 * float(span_gradient[shrinking] @ (u[shrinking] ** 2))


def _project(scaling: _Scaling, spans: np.ndarray, positions: np.ndarray) -> _Iterate:
    """The iterate at `spans` whose knot states are those of the interpolating spline through `positions`.
    Raises np.linalg.LinAlgError where the continuity system is singular."""
    spans, positions = np.ascontiguousarray(spans, dtype=float), np.ascontiguousarray(positions, dtype=float)
    duration = float(spans.sum())
    singular, velocities, accelerations, *figures = kernel.projected_point(
        spans, positions, scaling.end_velocities, scaling.end_accelerations, scaling.centre, scaling.row_scale,
        scaling.row_exists, scaling.velocity, scaling.acceleration, _BOUND, duration, scaling.jerk_weight, _SQRT_EPS,
    )
    if singular:
        raise np.linalg.LinAlgError(f"the continuity system is singular (pivot {singular} is 0)")
    return _iterate_of(spans, positions, velocities, accelerations, duration, figures)


def _iterate_of(
    spans: np.ndarray, positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray, duration: float,
    figures: Sequence[Any],
) -> _Iterate:
    """The iterate of knot states (S + 1, K) on `spans` (S,) of `duration` [s] from `kernel.trial_point`'s nine
    values (`figures`; `kernel.time_scaled_point` returns the same nine, scaled)."""
    states, hull, energy, knot_ratios, maxima, excess, energy_total, jerk_rms, objective = figures
    return _Iterate(
        spans, positions, velocities, accelerations, states, hull, energy, float(objective), jerk_rms, duration,
        energy_total, float(excess), knot_ratios, maxima,
    )


@dataclass  # not frozen, as `_Iterate`
class _Step:
    """A QP step in the scaled variables: x (n,) with the per-variable `scale`, and what the next QP reuses."""

    x: np.ndarray
    scale: np.ndarray
    slope: float  # ∇fᵀ(x · scale): the objective's directional derivative along the full step
    model_change: float  # gᵀx + ½xᵀHx, the QP model's predicted change of the objective
    multipliers: np.ndarray  # (S, K, R) signed multipliers of the kernel rows (hull and continuity)
    largest_multiplier: float
    screened: np.ndarray  # (S, K, R_hull) the hull rows this QP held
    knots_screened: np.ndarray  # (S + 1, K, 2) the knot velocity and acceleration bounds it held
    curvature: float  # xᵀ H x with the exact (not convexified) Hessian of the Lagrangian (sparse: its span terms)
    # its shrinking spans move along 1 / (1 − αu) (`_span_factors`; the banded QP's, `shrink_curve_up_to`), or
    # every span along 1 + αu
    reciprocal_shrink: bool = False


def _variable_scale(scaling: _Scaling, layout: _Layout, current: _Iterate) -> np.ndarray:
    """The unit of each variable in the QP: the span itself, the joint's velocity / acceleration limit, 1 rad."""
    knot_states = scaling.inner_knot_state_limits(layout.n_spans - 1)
    return np.concatenate([current.spans, knot_states, np.ones(layout.free_knots.size * layout.dof)])


def _objective_weights(scaling: _Scaling, current: _Iterate) -> tuple[np.ndarray, float]:
    """∂f/∂E_k (K,) and ∂f/∂h through T alone, for f = λ Σ sqrt(E_k/T) + (1 − λ) T."""
    return condensed_qp.objective_weights(
        scaling.jerk_weight, current.duration, current.energy_total, current.jerk_rms
    )


def _gradient(scaling: _Scaling, layout: _Layout, current: _Iterate) -> np.ndarray:
    """∇f (n,) in the unscaled variables."""
    terms = current.terms
    energy_weight, through_duration = _objective_weights(scaling, current)
    gradient = np.zeros(layout.n_vars)
    gradient[: layout.n_spans] = through_duration + terms.energy_d_h @ energy_weight
    local = terms.energy_d_state * energy_weight[None, :, None]
    mask = layout.local >= 0
    np.add.at(gradient, layout.local[mask], local[mask])
    return gradient


def _row_weights(scaling: _Scaling, multipliers: np.ndarray | None, current: _Iterate) -> np.ndarray:
    """Multipliers (S, K, R) mapped to the unscaled kernel rows (hull rows carry their limit scale)."""
    if multipliers is None:
        return np.zeros((*current.energy.shape, kernel.N_ROWS))
    return multipliers * scaling.kernel_row_scale


def _hessian_blocks(
    scaling: _Scaling, layout: _Layout, current: _Iterate, weights: np.ndarray, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The exact Hessian of the Lagrangian's span terms in the scaled variables, per span and joint: blocks
    (S, K, 7, 7) over (h_s, p0, v0, a0, p1, v1, a1) and their variable indices (S, K, 7), −1 where fixed. The
    jerk term enters through its span energies, weighted by ∂f/∂E_k; its global coupling (`_jerk_curvature`, which
    the condensed QP keeps) is left out: added to the sparse QP through seven variables (Φ clipped to PSD), the
    1,000-waypoint path of `bench/long_path.py` still ran to the iteration cap at the same objective (session 19)."""
    terms = current.terms
    energy_weight, _ = _objective_weights(scaling, current)
    n_spans, k = layout.n_spans, layout.dof
    blocks = np.zeros((n_spans, k, 7, 7))
    hh = np.einsum("skr,skr->sk", weights, terms.dd_h) + terms.energy_dd_h * energy_weight[None]
    hz = np.einsum("skr,srj->skj", weights, terms.dd_h_state) + terms.energy_dd_h_state * energy_weight[None, :, None]
    blocks[:, :, 0, 0] = hh
    blocks[:, :, 0, 1:] = hz
    blocks[:, :, 1:, 0] = hz
    blocks[:, :, 1:, 1:] = terms.energy_dd_state[:, None] * energy_weight[None, :, None, None]
    index = np.concatenate([np.broadcast_to(np.arange(n_spans)[:, None, None], (n_spans, k, 1)), layout.local], axis=-1)
    local_scale = np.where(index >= 0, scale[np.maximum(index, 0)], 0.0)
    blocks *= local_scale[..., :, None] * local_scale[..., None, :]
    return blocks, index


_CLIP_FLOOR = 1e-8  # a clipped eigenvalue's floor, relative to the largest |eigenvalue| of its matrix
# ... in the condensed QP with moving ends. There the full steps overshoot the linearised limits far (one 2-span
# solve's ran at 7.5× a position range) and most are cut by the line search; the higher floor curves the QP's flat
# and negative directions and shortens them. Moving tool paths, 15 each of 12 / 24 / 48 waypoints against 1e-8: the
# median plan 49.9 → 40.3 / 54.9 → 36.0 / 169.8 → 92.3 ms, iterations in all 947 → 772, 3 of 43 plans higher by more
# than 1e-4 (at most 0.19 %), 11 lower (up to 1.7 %). At rest it did harm (one 48-waypoint plan 19 % higher, 200
# waypoints 1.16× the time): the uniform time scale there lets the long steps through (bench/RESULTS.md, session 18)
_CLIP_FLOOR_MOVING = 1e-4


def _clipped(blocks: np.ndarray) -> np.ndarray:
    """Each symmetric block (..., n, n) with its negative eigenvalues set to (almost) zero: the sum of the blocks
    is then convex."""
    values, vectors = np.linalg.eigh(blocks)
    top = np.maximum(np.abs(values).max(axis=-1, keepdims=True), 1e-12)
    values = np.maximum(values, _CLIP_FLOOR * top)
    return (vectors * values[..., None, :]) @ np.swapaxes(vectors, -1, -2)


def _assembled(blocks: np.ndarray, index: np.ndarray, n: int) -> sp.csc_matrix:
    """The upper triangle of the (n, n) sparse sum of the blocks at their indices (PIQP reads only that), plus a
    proximal 1e-9 on the diagonal."""
    rows = np.broadcast_to(index[..., :, None], blocks.shape)
    cols = np.broadcast_to(index[..., None, :], blocks.shape)
    keep = (rows >= 0) & (cols >= 0) & (rows <= cols)
    diagonal = np.arange(n)
    values = np.concatenate([blocks[keep], np.full(n, 1e-9)])
    return sp.csc_matrix(
        (values, (np.concatenate([rows[keep], diagonal]), np.concatenate([cols[keep], diagonal]))), shape=(n, n)
    )


def _jerk_curvature(scaling: _Scaling, current: _Iterate) -> np.ndarray:
    """The part of the objective's Hessian that couples every span: f = φ(T, E_1..E_K) with
    φ = λ Σ sqrt(E_k/T + ε) + (1 − λ) T. Returns Φ (K + 1, K + 1), φ's exact Hessian in (T, E_1..E_K), so that
    this part is D Φ Dᵀ with D the gradients of T and each E_k."""
    return condensed_qp.jerk_curvature(
        scaling.jerk_weight, current.duration, current.energy_total, current.jerk_rms
    )


def _jacobian_entries(
    layout: _Layout,
    terms: kernel.SpanTerms,
    spans: np.ndarray,
    joints: np.ndarray,
    rows: np.ndarray,
    factor: np.ndarray,
    scale: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Column indices and values (M, 7) of the scaled gradients of kernel rows (span, joint, row) × factor."""
    columns = np.concatenate([spans[:, None], layout.local[spans, joints]], axis=1)
    values = (
        np.concatenate([terms.d_h[spans, joints, rows][:, None], terms.d_state[spans, rows]], axis=1) * factor[:, None]
    )
    values = values * np.where(columns >= 0, scale[np.maximum(columns, 0)], 0.0)
    return columns, values


def _continuity(layout: _Layout, current: _Iterate, scaling: _Scaling, scale: np.ndarray):
    """The C⁴ equations at every inner knot: A (E, n + 1) scaled and their residuals (E,), with the factor that
    maps each equation's multiplier onto its two spans' kernel rows."""
    n_spans, k = layout.n_spans, layout.dof
    terms = current.terms
    knots = np.repeat(np.arange(1, n_spans), k)
    joints = np.tile(np.arange(k), n_spans - 1)
    mean_span = 0.5 * (current.spans[knots - 1] + current.spans[knots])
    equations = []
    for end_row, start_row, factor in (
        (kernel.JERK_END, kernel.JERK_START, 1 / scaling.jerk[joints]),
        (kernel.SNAP_END, kernel.SNAP_START, mean_span / scaling.jerk[joints]),
    ):
        left_cols, left_vals = _jacobian_entries(
            layout, terms, knots - 1, joints, np.full_like(knots, end_row), factor, scale
        )
        right_cols, right_vals = _jacobian_entries(
            layout, terms, knots, joints, np.full_like(knots, start_row), -factor, scale
        )
        residual = (terms.rows[knots - 1, joints, end_row] - terms.rows[knots, joints, start_row]) * factor
        equations.append(
            (
                np.concatenate([left_cols, right_cols], 1),
                np.concatenate([left_vals, right_vals], 1),
                residual,
                factor,
                end_row,
                start_row,
            )
        )
    return knots, joints, equations


_NO_FLAGS = np.zeros((0, 0, 0))  # `kernel.screened_rows`' stand-in for no multipliers
_NO_MASK = np.zeros((0, 0, 0), dtype=bool)  # ... and for no rows added


@dataclass  # not frozen, as `_Iterate`
class _Screen:
    """The hull rows a QP holds: those near activity (≥ `screen_threshold` of their limit), active in the last
    QP, or `extra` (left out before and then driven outside by the step). active (S, K, R_hull); the rest (M,)
    per held row: its span, joint, hull row index, kernel row and the side (±1) it is bounded on."""

    active: np.ndarray
    s_idx: np.ndarray
    k_idx: np.ndarray
    r_idx: np.ndarray
    hull_rows: np.ndarray
    sign: np.ndarray
    knots: np.ndarray  # (S + 1, K, 2) the inner knots' velocity and acceleration bounds held (the condensed QP's)

    @classmethod
    def create(
        cls, scaling: _Scaling, current: _Iterate, multipliers: np.ndarray | None, settings: SolverSettings,
        extra: tuple[np.ndarray, np.ndarray] | None,
    ) -> _Screen:
        active, knots, s_idx, k_idx, r_idx, sign = kernel.screened_rows(
            current.hull, current.knot_ratios, _NO_FLAGS if multipliers is None else multipliers,
            _NO_MASK if extra is None else extra[0], _NO_MASK if extra is None else extra[1], scaling.row_exists,
            settings.screen_threshold,
        )
        return cls(active, s_idx, k_idx, r_idx, kernel.HULL_ROWS[r_idx], sign, knots)

    @property
    def held_knot_states(self) -> np.ndarray:
        """(2(S − 1)K,) which of the QP's knot-state variables it holds, in their order: the inner knots'
        velocities, then their accelerations, each knot-major."""
        return self.knots[1:-1].transpose(2, 0, 1).ravel()


@dataclass(frozen=True)
class _QpData:
    """One QP around an iterate in the scaled variables x (n,), before a solver is chosen.

    blocks / index: the exact span Hessian (`_hessian_blocks`); gradient (n,); a_eq (E, n), b_eq (E,): the
    linearised continuity; g_matrix (M, n), g_upper (M,): the screened hull rows, each one-sided (its `sign`
    says which side) at (s_idx, k_idx, hull_rows); lower / upper (n,): the variable box.
    """

    scale: np.ndarray
    gradient: np.ndarray
    blocks: np.ndarray
    index: np.ndarray
    a_eq: sp.csc_matrix
    b_eq: np.ndarray
    g_matrix: sp.csc_matrix
    g_upper: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    sign: np.ndarray
    s_idx: np.ndarray
    k_idx: np.ndarray
    hull_rows: np.ndarray
    active: np.ndarray
    knots: np.ndarray
    joints: np.ndarray
    equation_rows: list[tuple[np.ndarray, int, int]]  # per block of equations: (factor, end row, start row)


def _qp_data(
    scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None, screen: _Screen
) -> _QpData:
    n = layout.n_vars
    scale = _variable_scale(scaling, layout, current)
    gradient = _gradient(scaling, layout, current) * scale
    weights = _row_weights(scaling, multipliers, current)
    blocks, index = _hessian_blocks(scaling, layout, current, weights, scale)

    knots, joints, equations = _continuity(layout, current, scaling, scale)
    eq_rows, eq_cols, eq_vals, eq_rhs = [], [], [], []
    for block, (cols, vals, residual, _f, _e, _s) in enumerate(equations):
        row_index = block * knots.size + np.arange(knots.size)
        keep = cols >= 0
        eq_rows.append(np.broadcast_to(row_index[:, None], cols.shape)[keep])
        eq_cols.append(cols[keep])
        eq_vals.append(vals[keep])
        eq_rhs.append(-residual)
    a_eq = sp.csc_matrix(
        (np.concatenate(eq_vals), (np.concatenate(eq_rows), np.concatenate(eq_cols))), shape=(2 * knots.size, n)
    )

    active, s_idx, k_idx, r_idx, hull_rows, sign = (
        screen.active, screen.s_idx, screen.k_idx, screen.r_idx, screen.hull_rows, screen.sign
    )
    cols, vals = _jacobian_entries(
        layout, current.terms, s_idx, k_idx, hull_rows, sign * scaling.row_scale[k_idx, r_idx], scale
    )
    keep = cols >= 0
    g_rows = np.broadcast_to(np.arange(s_idx.size)[:, None], cols.shape)[keep]
    g_matrix = sp.csc_matrix((vals[keep], (g_rows, cols[keep])), shape=(s_idx.size, n))
    lower, upper = _variable_bounds(scaling, layout, current)
    return _QpData(
        scale, gradient, blocks, index, a_eq, np.concatenate(eq_rhs), g_matrix,
        _BOUND - sign * current.hull[s_idx, k_idx, r_idx], lower, upper, sign, s_idx, k_idx, hull_rows, active,
        knots, joints, [(factor, end_row, start_row) for (_c, _v, _r, factor, end_row, start_row) in equations],
    )


def _solve_qp(
    scaling: _Scaling,
    layout: _Layout,
    current: _Iterate,
    multipliers: np.ndarray | None,
    settings: SolverSettings,
    extra_rows: tuple[np.ndarray, np.ndarray] | None = None,
    reuse: _CondensedReuse | None = None,
) -> _Step | None:
    """One QP around `current` over the rows `_Screen` holds, condensed onto the spans and free positions (dense,
    DAQP) for short paths and sparse (PIQP) for long ones; None when the QP solver fails. `reuse`: what the last
    condensed QP around the same iterate left (its objective and active set)."""
    screen = _Screen.create(scaling, current, multipliers, settings, extra_rows)
    if settings.banded_from and layout.n_spans >= settings.banded_from and layout.free_knots.size == 0:
        reciprocal = layout.n_spans <= settings.shrink_curve_up_to
        step = _banded_step(scaling, layout, current, multipliers, screen, reuse, reciprocal)
        if step is not None:
            return step
    independent = layout.n_spans + layout.free_knots.size * layout.dof
    condense_below = settings.condense_free_below if layout.free_knots.size else settings.condense_below
    if independent <= condense_below:
        step = _condensed_step(scaling, layout, current, multipliers, screen, reuse)
        if step is not None:
            return step
    step = _sparse_step(scaling, layout, current, multipliers, screen, settings.reduced_hessian_up_to)
    if step is None and condense_below < independent <= _CONDENSE_AT_MOST:
        step = _condensed_step(scaling, layout, current, multipliers, screen)  # PIQP stalls on some
    return step


def _sparse_step(
    scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None, screen: _Screen,
    reduced_up_to: int,
) -> _Step | None:
    """The full-space QP by PIQP. With one span per waypoint interval and up to `reduced_up_to` spans its Hessian is
    the banded reduced one (`_banded_reduced_hessian`), otherwise the span blocks eigen-clipped one by one."""
    data = _qp_data(scaling, layout, current, multipliers, screen)
    elastic = current.violation > 0.0
    n = layout.n_vars + (1 if elastic else 0)
    reduced: _CondensedSystem | None = None
    if 1 < layout.n_spans <= reduced_up_to and layout.free_knots.size == 0:
        reduced = _CondensedSystem.create(scaling, layout, current, multipliers)
        hessian = _banded_reduced_hessian(layout, reduced, n)
    else:
        hessian = _assembled(_clipped(data.blocks), data.index, n)
    solved = _sparse_solution(layout, data, hessian, elastic)
    if solved is None:
        return None
    x, hull_multiplier, equality_multiplier, change = solved
    step_multipliers = np.zeros((layout.n_spans, layout.dof, kernel.N_ROWS))
    step_multipliers[data.s_idx, data.k_idx, data.hull_rows] = hull_multiplier * data.sign
    count = data.knots.size
    for block, (factor, end_row, start_row) in enumerate(data.equation_rows):
        part = equality_multiplier[block * count : (block + 1) * count] * factor
        np.add.at(step_multipliers, (data.knots - 1, data.joints, np.full_like(data.knots, end_row)), part)
        np.add.at(step_multipliers, (data.knots, data.joints, np.full_like(data.knots, start_row)), -part)
    largest = float(np.max(np.abs(hull_multiplier), initial=0.0))
    every_knot = np.ones((layout.n_spans + 1, layout.dof, 2), dtype=bool)  # the knot states are the box's
    if reduced is not None:
        step_u = x[layout.u_columns]
        curvature = float(step_u @ reduced.hessian @ step_u)
    else:
        local = np.append(x, 0.0)[data.index]  # each block's variables, 0 where fixed (index −1)
        curvature = float(np.einsum("skij,ski,skj->", data.blocks, local, local))
    return _Step(
        x, data.scale, float(data.gradient @ x), change, step_multipliers, largest, data.active, every_knot, curvature
    )


_REDUCED_BAND = 6  # spans: the reduced Hessian's couplings kept in the sparse QP (`_banded_reduced_hessian`)


def _banded_reduced_hessian(layout: _Layout, system: _CondensedSystem, n: int) -> sp.csc_matrix:
    """The upper triangle of the sparse QP's Hessian (n, n) on a spline of one span per waypoint interval, from the
    condensed system's exact reduced Hessian over the spans, eigen-clipped as a whole (as the condensed QP does),
    then cut to the couplings of spans at most `_REDUCED_BAND` apart; each row's dropped |entries| are added to its
    diagonal, which keeps the cut matrix at least the clipped one (D − E is diagonally dominant), so it is convex.
    The knot states get no curvature of their own: the continuity equations make them functions of the spans, so
    on the QP's feasible set its objective is the condensed one, less the far couplings. Measured on 20 tool paths of
    200 waypoints against the per-block clipping: median SQP iterations 13 → 11 at one span an interval (17 → 11.5
    with the planner's knots) for the same PIQP time a QP, where the dense reduced Hessian in PIQP doubled that time
    (bench/RESULTS.md, session 14)."""
    clipped = condensed_qp.clipped(system.hessian, _CLIP_FLOOR)
    index = np.arange(layout.n_spans)
    far = np.abs(index[:, None] - index[None, :]) > _REDUCED_BAND
    kept = np.where(far, 0.0, clipped)
    kept[np.diag_indices_from(kept)] += np.abs(np.where(far, clipped, 0.0)).sum(axis=1)
    rows, cols = np.nonzero(np.triu(kept))
    columns = layout.u_columns
    diagonal = np.arange(n)
    return sp.csc_matrix(
        (
            np.concatenate([kept[rows, cols], np.full(n, 1e-9)]),
            (np.concatenate([columns[rows], diagonal]), np.concatenate([columns[cols], diagonal])),
        ),
        shape=(n, n),
    )


# A QP that needs more iterations is degenerate: its primal-feasible point is taken. The 2-span retries' QPs of long
# tool paths took 25 interior-point iterations or ran to the cap; with 30 instead of 60 (interleaved A/B, session 17)
# the plans of 22 tool paths of 200 waypoints took 0.79× the time in all, 20 of 128 waypoints 0.80×, each
# objective within +6.4e-5 (relative) of the cap of 60's or lower; the 1,000-waypoint path's QPs never reach 30
# (unchanged). At 20, one 200-waypoint plan came out 1.45 % higher
_PIQP_MAX_ITERATIONS = 30


def _sparse_solution(
    layout: _Layout, data: _QpData, hessian: sp.csc_matrix, elastic: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """The full-space QP by PIQP with the convex `hessian` (upper triangle, n + 1 with `elastic`): x (n,), hull
    and continuity multipliers, and the model's change of the objective. With `elastic`, one variable σ ≥ 0
    (priced ELASTIC_PRICE) relaxes every hull row; without, the iterate is inside every row, so x = 0 is feasible."""
    n = layout.n_vars
    m = data.g_upper.size
    g_matrix, a_eq = data.g_matrix, data.a_eq
    cost, lower, upper = data.gradient, data.lower, data.upper
    if elastic:
        g_matrix = sp.hstack([g_matrix, sp.csc_matrix(-np.ones((m, 1)))], format="csc")
        a_eq = sp.hstack([a_eq, sp.csc_matrix((a_eq.shape[0], 1))], format="csc")
        cost, lower, upper = np.append(cost, ELASTIC_PRICE), np.append(lower, 0.0), np.append(upper, np.inf)
    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.settings.max_iter = _PIQP_MAX_ITERATIONS
    solver.settings.eps_abs = solver.settings.eps_rel = 1e-6  # the SQP stops at 1e-6 of the objective
    solver.settings.reg_lower_limit = 1e-8  # below it the KKT factorisation lost the dual on long paths
    solver.setup(hessian, cost, a_eq, data.b_eq, g_matrix, np.full(m, -np.inf), data.g_upper, lower, upper)
    status = solver.solve()
    result = solver.result
    # At its iteration cap with the constraints met, PIQP's point is a usable step whose dual has not converged (a
    # degenerate set of near-active rows, seen on 200-waypoint paths with free knots): the line search judges it.
    usable = status == piqp.PIQP_MAX_ITER_REACHED and result.info.primal_res <= solver.settings.eps_abs
    if status != piqp.PIQP_SOLVED and not usable:
        return None
    x = np.asarray(result.x)
    if not np.all(np.isfinite(x)):
        return None
    change = float(cost[:n] @ x[:n] + x @ (hessian @ x) - 0.5 * hessian.diagonal() @ x**2)
    return x[:n], np.asarray(result.z_u), np.asarray(result.y), change


@dataclass
class _CondensedReuse:
    """What a condensed QP leaves for the next one around the same iterate and multipliers (a screened step's
    re-solve with rows added): its objective, and DAQP's multipliers by constraint (`_constraint_keys`)."""

    system: _CondensedSystem | None = None
    hessian_u: np.ndarray | None = None
    held: tuple[_Screen, np.ndarray] | None = None  # the last QP's rows and knot-state bounds
    dual: np.ndarray | None = None
    banded: _BandedSystem | None = None  # the banded QP's objective (`_banded_step`)


def _constraint_keys(layout: _Layout, n_u: int, screen: _Screen, held: np.ndarray) -> np.ndarray:
    """One increasing integer per DAQP constraint, the same for the same constraint in every QP around an iterate:
    the n_u + 1 bounds, then each held hull row by (span, joint, row), then each held knot-state bound."""
    hull = (screen.s_idx * layout.dof + screen.k_idx) * len(kernel.HULL_ROWS) + screen.r_idx
    knots = layout.n_spans * layout.dof * len(kernel.HULL_ROWS) + np.flatnonzero(held)
    return np.concatenate([np.arange(n_u + 1), n_u + 1 + hull, n_u + 1 + knots])


def _condensed_step(
    scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None, screen: _Screen,
    reuse: _CondensedReuse | None = None,
) -> _Step | None:
    """The QP condensed onto the independent variables u (`condensed_qp`): the knot velocities and
    accelerations follow from the continuity equations. The reduced Hessian WᵀHW (exact, with the jerk term's
    global part) is eigen-clipped as a whole, so the step is Newton's where the problem is convex; DAQP (dual
    active set) solves the dense QP. None when DAQP fails (the caller falls back to the sparse QP). With `reuse`
    from a QP around the same iterate, its objective is taken and DAQP starts from its active set."""
    reuse = reuse or _CondensedReuse()
    if reuse.system is None or reuse.hessian_u is None:
        reuse.system = _CondensedSystem.create(scaling, layout, current, multipliers)
        floor = _CLIP_FLOOR if scaling.problem.at_rest else _CLIP_FLOOR_MOVING
        reuse.hessian_u = condensed_qp.clipped(reuse.system.hessian, floor)
    system, hessian_u = reuse.system, reuse.hessian_u
    row_derivatives = _row_derivatives(scaling, current, screen)
    box_lower, box_upper = _variable_bounds(scaling, layout, current)
    knots = layout.knot_states
    held = screen.held_knot_states
    rows, upper, lower = condensed_qp.qp_arrays(
        current.spans, system.sensitivity, system.offset, layout.free_slot, screen.s_idx, screen.k_idx,
        row_derivatives, screen.sign * current.hull[screen.s_idx, screen.k_idx, screen.r_idx],
        scaling.velocity, scaling.acceleration, box_lower[layout.u_columns], box_upper[layout.u_columns],
        box_lower[knots], box_upper[knots], held, _BOUND,
    )
    n_u = system.hessian.shape[0]
    start = None
    if reuse.held is not None and reuse.dual is not None:
        keys, last_keys = (_constraint_keys(layout, n_u, *constraints) for constraints in ((screen, held), reuse.held))
        found = np.minimum(np.searchsorted(last_keys, keys), last_keys.size - 1)
        start = np.where(last_keys[found] == keys, reuse.dual[found], 0.0)
    qp_hessian, qp_cost = condensed_qp.elastic_qp(
        hessian_u, system.cost, _ELASTIC_CURVATURE, _ELASTIC_LEAST, ELASTIC_PRICE
    )
    solved = _dense_qp(qp_hessian, qp_cost, rows, upper, lower, start)
    if solved is None:
        return None
    step_u, dual = solved[0][:-1], solved[1]
    reuse.held, reuse.dual = (screen, held), dual
    knot_states = condensed_qp.knot_state_steps(system.sensitivity, system.offset, step_u)  # (K, n_z)
    change = float(system.cost @ step_u + 0.5 * step_u @ hessian_u @ step_u)
    return _condensed_outcome(
        scaling, layout, current, screen, held, row_derivatives, system, step_u, knot_states, dual[n_u + 1 :],
        change, float(step_u @ system.hessian @ step_u),
    )


_NO_FACTOR = np.zeros((0, 0))  # `condensed_qp.step_multipliers`' stand-ins for a one-span spline's factor
_NO_PIVOTS = np.zeros(0, dtype=np.int64)


def _condensed_outcome(
    scaling: _Scaling, layout: _Layout, current: _Iterate, screen: _Screen, held: np.ndarray,
    row_derivatives: np.ndarray, system: _CondensedSystem | _BandedSystem, step_u: np.ndarray,
    knot_states: np.ndarray, row_multipliers: np.ndarray, change: float, curvature: float, reciprocal: bool = False,
) -> _Step:
    """The step of a condensed QP's solution `step_u` (n_u,), dense or banded: its knot states' steps
    `knot_states` (K, n_z), its rows' multipliers (the M held hull rows, then the held knot-state bounds `held`
    names), the model's change of the objective and the exact curvature along it (`reciprocal`: the step shrinks its
    spans along 1 / (1 − αu), whose own curvature is added); the continuity equations' multipliers are recovered from
    the KKT conditions (`condensed_qp.step_multipliers`)."""
    factor = system.factor
    assert factor is not None or layout.n_spans == 1
    step_multipliers, _, largest = condensed_qp.step_multipliers(
        kernel.N_ROWS, screen.s_idx, screen.k_idx, screen.hull_rows, screen.sign, row_multipliers, held,
        scaling.inner_knot_state_limits(layout.n_spans - 1), _NO_FACTOR if factor is None else factor.lu,
        _NO_PIVOTS if factor is None else factor.pivots, system.row_scale, current.spans, system.blocks,
        system.local_gradients, step_u, knot_states, layout.free_slot, row_derivatives,
    )
    x = condensed_qp.full_step(step_u, layout.n_spans, knot_states, scaling.velocity, scaling.acceleration)
    slope = float(system.gradient @ step_u) + system.offset_slope
    if reciprocal:
        curvature += _shrink_curvature(system.gradient[: layout.n_spans], step_u[: layout.n_spans])
    return _Step(
        x, _variable_scale(scaling, layout, current), slope, change, step_multipliers, largest, screen.active,
        screen.knots, curvature, reciprocal_shrink=reciprocal,
    )


@dataclass(frozen=True)
class _BandedSystem:
    """The banded condensed QP's objective around an iterate (`banded_qp`): the truncated sensitivity X (K, n_z,
    2·REACH + 2) and offset o (K, n_z); the QP's convex Hessian B_θ + δI + G Φ′ Gᵀ as its band (S, 2w + 1), the
    gradients G (S, K + 1) of T and each E_k and the coefficients Φ′ (K + 1, K + 1); the exact B and Φ (for the
    exact curvature along the step); the linear term, gradient and offset slope; and what the multipliers are
    recovered from."""

    sensitivity: np.ndarray
    offset: np.ndarray
    band: np.ndarray
    energy_gradients: np.ndarray
    coupling: np.ndarray
    exact_band: np.ndarray
    jerk_curvature: np.ndarray
    cost: np.ndarray
    gradient: np.ndarray
    offset_slope: float
    blocks: np.ndarray
    local_gradients: np.ndarray
    factor: condensed_qp.ContinuityFactor
    row_scale: np.ndarray

    @classmethod
    def create(
        cls, scaling: _Scaling, current: _Iterate, multipliers: np.ndarray | None, floor: float
    ) -> _BandedSystem:
        """The system around `current`; `floor`: δ relative to B's largest |eigenvalue| (the clip floor)."""
        terms = current.terms
        n_spans, k = current.energy.shape
        energy_weight, through_duration = _objective_weights(scaling, current)
        blocks, local_gradients, energy_gradients = condensed_qp.local_terms(
            _row_weights(scaling, multipliers, current), terms.dd_h, terms.dd_h_state, terms.energy_dd_h,
            terms.energy_dd_h_state, terms.energy_dd_state, terms.energy_d_h, terms.energy_d_state, energy_weight,
        )
        band, row_scale = kernel.continuity_band(terms.d_state)
        factor = condensed_qp.ContinuityFactor(band)
        rhs = condensed_qp.sensitivity_rhs(
            current.spans, terms.d_state, terms.d_h, terms.rows, row_scale, np.full(n_spans + 1, -1),
            banded_qp.PERIOD, banded_qp.PERIOD,
        )
        probes = factor.solve(rhs, overwrite=True)
        sensitivity, offset = banded_qp.truncated_sensitivity(probes, n_spans, k)
        exact, cost, gradients, gradient, offset_slope = banded_qp.reduced_objective(
            current.spans, sensitivity, offset, blocks, local_gradients, energy_gradients, through_duration
        )
        convex = exact.copy()
        if not banded_qp.positive_definite(exact):
            values, vectors = banded_qp.negative_eigenpairs(blocks, terms.energy_dd_state)
            negative = banded_qp.negative_band(current.spans, sensitivity, offset, values, vectors)
            convex, _ = banded_qp.convexified(exact, negative)
        convex[:, banded_qp.HALF_WIDTH] += floor * banded_qp.largest_eigenvalue(exact)
        phi = _jerk_curvature(scaling, current)
        return cls(
            sensitivity, offset, convex, gradients, banded_qp.convex_coupling(convex, gradients, phi, _COUPLING_MARGIN),
            exact, phi, cost, gradient, offset_slope, blocks, local_gradients, factor, row_scale,
        )

    def model_product(self, u: np.ndarray) -> np.ndarray:
        """The QP's Hessian times u (S,)."""
        return banded_qp.band_product(self.band, u) + self.energy_gradients @ (
            self.coupling @ (self.energy_gradients.T @ u)
        )

    def exact_curvature(self, u: np.ndarray) -> float:
        """uᵀ (B + G Φ Gᵀ) u: the reduced Hessian's exact curvature along u, without the convexification."""
        along = self.energy_gradients.T @ u
        return float(u @ banded_qp.band_product(self.exact_band, u) + along @ self.jerk_curvature @ along)


_INACTIVE_MULTIPLIER = 1e-7  # relative to the largest: below it an interior point's multiplier is taken as zero
_COUPLING_MARGIN = 1e-4  # the jerk coupling keeps the QP's Hessian at least this fraction of the convexified B


def _banded_step(
    scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None, screen: _Screen,
    reuse: _CondensedReuse | None = None, reciprocal: bool = False,
) -> _Step | None:
    """The condensed QP of a spline with one span per waypoint interval, banded (`banded_qp`): `_condensed_step`'s
    QP up to the sensitivities' truncation and the convexification (`_BandedSystem`), solved by the banded interior
    point; with `reciprocal` its shrinking spans move along 1 / (1 − αu). None where the interior point fails (the
    caller falls back to the sparse QP)."""
    reuse = reuse or _CondensedReuse()
    if reuse.banded is None:
        floor = _CLIP_FLOOR if scaling.problem.at_rest else _CLIP_FLOOR_MOVING
        reuse.banded = _BandedSystem.create(scaling, current, multipliers, floor)
    system = reuse.banded
    row_derivatives = _row_derivatives(scaling, current, screen)
    box_lower, box_upper = _variable_bounds(scaling, layout, current)
    knots = layout.knot_states
    held = screen.held_knot_states
    hull_values, along_offset = banded_qp.hull_rows(
        current.spans, system.sensitivity, system.offset, screen.s_idx, screen.k_idx, row_derivatives
    )
    knot_starts, knot_values, knot_offsets = banded_qp.knot_rows(
        system.sensitivity, system.offset, held, scaling.velocity, scaling.acceleration
    )
    m = screen.s_idx.size
    hull_upper = _BOUND - screen.sign * current.hull[screen.s_idx, screen.k_idx, screen.r_idx] - along_offset
    starts = np.concatenate([screen.s_idx - 1 - banded_qp.REACH, knot_starts])
    values = np.concatenate([hull_values, knot_values])
    row_lower = np.concatenate([np.full(m, -np.inf), box_lower[knots][held] - knot_offsets])
    row_upper = np.concatenate([hull_upper, box_upper[knots][held] - knot_offsets])
    elastic = np.concatenate([np.full(m, -1.0), np.zeros(knot_starts.size)])
    sigma_curvature = condensed_qp.elastic_curvature(
        system.band[:, banded_qp.HALF_WIDTH], _ELASTIC_CURVATURE, _ELASTIC_LEAST
    )
    first = np.minimum(row_upper, -row_lower) < _LAZY_SLACK
    duals = np.zeros(starts.size)  # the hull rows' multipliers in the last QP (≥ 0: each row has one side)
    if multipliers is not None:  # and the rows active in the last QP
        last = multipliers[screen.s_idx, screen.k_idx, screen.hull_rows]
        duals[:m] = np.maximum(last * screen.sign, 0.0)
        first[:m] |= last != 0.0
    solution = _banded_lazy_solution(
        system, starts, values, elastic, row_lower, row_upper, box_lower[layout.u_columns],
        box_upper[layout.u_columns], sigma_curvature, first, duals,
    )
    if solution is None:
        return None
    step_u = solution.x
    # an interior point leaves every inactive row a multiplier of about μ / slack: those are zero, as DAQP has them
    row_multipliers = solution.row_multipliers
    largest = max(1.0, float(np.abs(row_multipliers).max(initial=0.0)))
    row_multipliers = np.where(np.abs(row_multipliers) > _INACTIVE_MULTIPLIER * largest, row_multipliers, 0.0)
    knot_states = banded_qp.knot_state_steps(system.sensitivity, system.offset, step_u)
    change = float(system.cost @ step_u + 0.5 * step_u @ system.model_product(step_u))
    return _condensed_outcome(
        scaling, layout, current, screen, held, row_derivatives, system, step_u, knot_states, row_multipliers,
        change, system.exact_curvature(step_u), reciprocal,
    )


def _banded_lazy_solution(
    system: _BandedSystem, starts: np.ndarray, values: np.ndarray, elastic: np.ndarray, row_lower: np.ndarray,
    row_upper: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray, sigma_curvature: float, first: np.ndarray,
    duals: np.ndarray,
) -> banded_qp.BandedSolution | None:
    """The banded QP over every given row, its rows held lazily: those `first` (m,) names from the start, from the
    multipliers `duals` (m,) the rows had in the last QP (`banded_qp.interior_point`'s duals; where that start fails,
    from the interior point's own), and each other row from the iterate that breaks it on (`interior_point`'s
    `held`). Held so, against rounds of solves that each add the rows the last solution broke (sessions 21–24), the
    recorded QPs of 5 tool paths of 200 waypoints took 868 interior-point iterations instead of 1,332, those of a
    1,000-waypoint path 986 instead of 1,251 (bench/RESULTS.md, session 25). A solution that breaks a row all the
    same (an interior point stopped at its acceptable tolerance) is solved again with every row held."""
    qp = banded_qp.BandedQp(
        system.band, system.energy_gradients, system.coupling, system.cost, ELASTIC_PRICE, sigma_curvature, u_lower,
        u_upper, starts, values, elastic, row_lower, row_upper,
    )
    tolerance = _BANDED_QP_TOLERANCE
    solution = banded_qp.interior_point(qp, tolerance, duals=duals, held=first)
    if solution is None and duals.any():
        solution = banded_qp.interior_point(qp, tolerance, held=first)
    if solution is None:
        return banded_qp.interior_point(qp, tolerance)
    if solution.converged:  # every row left out was tested at the solution
        return solution
    row_values = banded_qp.rows_product(starts, values, solution.x) + elastic * solution.sigma
    if np.all((row_values <= row_upper + _LAZY_TOLERANCE) & (row_values >= row_lower - _LAZY_TOLERANCE)):
        return solution
    return banded_qp.interior_point(qp, tolerance)


# The banded interior point's tolerance in the SQP (its primal and dual residuals and gap, `interior_point`): 1e-6,
# DAQP's primal tolerance and the interior point's acceptable level, where up to session 25 it was 1e-8. Paired on
# the same tool paths (bench/RESULTS.md, session 26): median time ratio 0.947 and 0.973 at 200 waypoints (20 + 20),
# 0.968 at 400 (8) and 0.951 at 1,000 (6), the same SQP iterations on all but 4 of the 54 paths; the plans within
# 3.3e-4 but one 1,000-waypoint path, which converged in 31 iterations instead of stalling at 51, 0.24 % higher
_BANDED_QP_TOLERANCE = 1e-6


# Rows with less slack than this at x = 0 (limit units) enter the first solve, DAQP's or the banded interior point's.
# The interior point's cost grows with its rows as DAQP's does: against 0.05 there (its value up to session 21), 20 /
# 10 / 6 tool paths of 200 / 400 / 1,000 waypoints paired in one process took a median 0.92 / 0.82 / 0.79 of the
# time, objectives within 3e-5 (at 1,000 waypoints the same iterations; bench/RESULTS.md, session 22)
_LAZY_SLACK = 0.005
_LAZY_ROUNDS = 8  # rounds of adding the rows a solution violates, before every row is given to DAQP at once
_LAZY_TOLERANCE = 1e-6  # a row left out counts as kept up to this (DAQP's own primal tolerance)


def _dense_qp(
    hessian: np.ndarray, cost: np.ndarray, rows: np.ndarray, upper: np.ndarray, lower: np.ndarray,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """min ½xᵀHx + cᵀx over lower ≤ (x, rows·x) ≤ upper by DAQP: the solution x (n,) and the multipliers (n + m,)
    of the simple bounds, then of the rows (m, n); None when DAQP fails. `start` (n + m,): multipliers whose
    nonzero entries name the constraints DAQP's first round starts active (their rows held from the start).

    The rows go to DAQP lazily: first those with less than `_LAZY_SLACK` of slack at x = 0, then, round by round,
    those the last solution violates, each round's working set started from the last one's active set. A solution
    that keeps every row solves the full QP (the rows left out are inactive there, their multipliers 0), so the
    answer is the same; DAQP's time grows with the rows it holds (each of its iterations evaluates every held
    row), most of them far from their bound (a screened row needs only half its limit): measured against every
    row at once (bench/RESULTS.md, session 15), the same plans in 0.91× the time at 48 waypoints, 0.83× at 96,
    0.79× at 24 waypoints with 2 spans an interval, with a first slack of 0.2. Starting from the rows within 0.005
    of their bound (at x = 0 the iterate's tight rows) took 0.77 / 0.64 / 0.64 / 0.54 / 0.54× the time of 0.2 on
    the QPs of 12 / 24 / 48 / 96 / 200-waypoint plans replayed (0.65× at 24 waypoints with 2 spans), in 1.2–1.8
    rounds a QP where 0.2 took 1.05–1.4 (session 17)."""
    n, m = hessian.shape[0], rows.shape[0]
    working = np.minimum(upper[n:], -lower[n:]) < _LAZY_SLACK  # (m,) the rows DAQP holds
    if start is None:
        multipliers = np.zeros(n + m)  # the last round's, over every bound and row
    else:
        multipliers = start.copy()
        working |= multipliers[n:] != 0
    for _ in range(_LAZY_ROUNDS):
        solved = _daqp(hessian, cost, *condensed_qp.lazy_round(rows, upper, lower, multipliers, working))
        if solved is None:
            return None
        x, held_multipliers = solved
        condensed_qp.scatter_held(multipliers, held_multipliers, working)
        if not condensed_qp.hold_broken_rows(rows @ x, upper[n:], lower[n:], working, _LAZY_TOLERANCE):
            return x, multipliers
    return _daqp(hessian, cost, *condensed_qp.lazy_round(rows, upper, lower, multipliers, np.ones(m, dtype=bool)))


def _daqp(
    hessian: np.ndarray, cost: np.ndarray, rows: np.ndarray, upper: np.ndarray, lower: np.ndarray,
    sense: np.ndarray,
) -> tuple[np.ndarray, np.ndarray] | None:
    """One DAQP solve: x and the multipliers of the simple bounds then the rows; None when it fails. The working set
    starts at the bounds and rows `sense` (int32) flags: 1 active (upper side), 3 active at the lower side
    (`condensed_qp.lazy_round` makes them from multipliers). The first QP around a new iterate starts empty: starting
    it from the last SQP iteration's active rows was no faster (median 1.03× the time on 6 tool paths of 48 waypoints
    in session 8; 1.015× at 48 and 0.935× at 200 waypoints with the lazy rows, session 15)."""
    arguments = (hessian, cost, rows, upper, lower, sense)
    x, _, exitflag, info = daqp.solve(*arguments)
    if exitflag < 0:  # a degenerate active set cycles: proximal iterations resolve it (measured on 48 waypoints)
        x, _, exitflag, info = daqp.solve(*arguments, eps_prox=1e-6)
    if exitflag < 0:
        return None
    return np.asarray(x), np.asarray(info["lam"])


def _row_derivatives(scaling: _Scaling, current: _Iterate, screen: _Screen) -> np.ndarray:
    """(M, 7): each held hull row's gradient in its span's local variables (h, p0, v0, a0, p1, v1, a1), in
    limit units and signed to its bounded side."""
    terms = current.terms
    return kernel.row_gradients(
        terms.d_h, terms.d_state, scaling.row_scale, screen.s_idx, screen.k_idx, screen.r_idx, screen.sign
    )


@dataclass  # not frozen, as `_Iterate`
class _CondensedSystem:
    """The condensed QP's objective around an iterate (`condensed_qp`): the sensitivity X (K, n_z, n_u) and
    offset o (K, n_z) of the knot states, the exact reduced Hessian (n_u, n_u; the QP clips it), the linear term `cost`
    (n_u,), the objective's gradient in u (n_u,) and its change along the offset, and the pieces the KKT
    multipliers are recovered from."""

    spans: np.ndarray
    sensitivity: np.ndarray
    offset: np.ndarray
    hessian: np.ndarray
    cost: np.ndarray
    gradient: np.ndarray
    offset_slope: float
    blocks: np.ndarray
    local_gradients: np.ndarray
    factor: condensed_qp.ContinuityFactor | None
    row_scale: np.ndarray

    @classmethod
    def create(
        cls, scaling: _Scaling, layout: _Layout, current: _Iterate, multipliers: np.ndarray | None
    ) -> _CondensedSystem:
        terms = current.terms
        free_slot, n_u = layout.free_slot, layout.u_columns.size
        energy_weight, through_duration = _objective_weights(scaling, current)
        (
            blocks, local_gradients, energy_gradients, lu, pivots, singular, row_scale, sensitivity, offset, hessian,
            cost, gradients, gradient, offset_slope,
        ) = condensed_qp.condensed_objective(
            current.spans, terms.d_state, terms.d_h, terms.rows, _row_weights(scaling, multipliers, current),
            terms.dd_h, terms.dd_h_state, terms.energy_dd_h, terms.energy_dd_h_state, terms.energy_dd_state,
            terms.energy_d_h, terms.energy_d_state, energy_weight, free_slot, n_u, through_duration,
        )
        factor = condensed_qp.ContinuityFactor.of_factors(lu, pivots, singular) if layout.n_spans > 1 else None
        reduced = hessian + gradients @ _jerk_curvature(scaling, current) @ gradients.T
        return cls(
            current.spans, sensitivity, offset, reduced, cost, gradient,
            offset_slope, blocks, local_gradients, factor, row_scale,
        )


def _variable_bounds(scaling: _Scaling, layout: _Layout, current: _Iterate) -> tuple[np.ndarray, np.ndarray]:
    """Box of the scaled step (n,): a trust region on the spans, the limits on knot states (`condensed_qp.step_box`)."""
    return condensed_qp.step_box(
        current.spans, current.knot_ratios, current.positions[layout.free_knots], scaling.joint_lower,
        scaling.joint_upper, MIN_SPAN_S, MAX_STEP_GROWTH, MAX_POSITION_STEP, _BOUND,
    )


def _line_search(
    scaling: _Scaling, layout: _Layout, current: _Iterate, step: _Step, full_step: _Iterate, penalty: float,
    longest: float,
) -> tuple[_Iterate, float] | None:
    """Backtrack on the l1 merit f + ρ·violation from the full step: the accepted iterate and its step fraction;
    None when no step of ≥ 2⁻¹² decreases it.

    Each trial is first scaled uniformly in time to the best scale that keeps the velocity, acceleration and jerk
    limits (exact for those three): iterates stay feasible but for position, a full step is not refused for the
    second-order overshoot of a linearised limit (the Maratos effect), and the global direction that the
    per-span Hessian models too convex (all spans together, through J's sqrt(E/T)) is minimised exactly."""
    merit = current.objective + penalty * current.violation
    slope = step.slope - penalty * current.violation
    alpha = 1.0
    while alpha >= 2.0**-12:
        trial = _trial(scaling, layout, current, step, alpha, full_step if alpha == 1.0 else None, penalty)
        trial_merit = trial.objective + penalty * trial.violation
        if trial_merit <= merit + 1e-4 * alpha * min(slope, 0.0):
            longer = _longer_step(step, longest) if alpha == 1.0 else None
            if longer is not None:
                extended = _trial(scaling, layout, current, step, longer, None, penalty)
                if extended.objective + penalty * extended.violation < trial_merit:
                    return extended, longer
            return trial, alpha
        alpha *= 0.5
    return None


_LONGER_FROM = 1.5  # an extension is tried where the exact model's step along the QP's is at least this long


def _longer_step(step: _Step, longest: float) -> float | None:
    """The step fraction beyond the full step that minimises the exact (not convexified) quadratic model along
    the QP's direction, −slope / xᵀHx, at most `longest`; None where that is below `_LONGER_FROM` (or `longest`
    is) or the exact curvature is not positive. The QP's Hessian has its negative eigenvalues clipped, which can
    overstate the curvature along the step many times (measured on a 200-waypoint path: xᵀHx 2.7e-4 exact,
    matching the objective's second difference, against 3.5e-3 clipped): its full step then falls short of the
    minimum along its own direction and the iteration converges linearly, each step gaining about twice its
    prediction. The line search tries the longer step once and keeps it only where it lowers the merit."""
    if step.curvature <= 0.0 or longest < _LONGER_FROM:
        return None
    fraction = -step.slope / step.curvature
    return min(fraction, longest) if fraction >= _LONGER_FROM else None


def _trial(
    scaling: _Scaling, layout: _Layout, current: _Iterate, step: _Step, alpha: float, projected: _Iterate | None,
    penalty: float,
) -> _Iterate:
    """The projected iterate a fraction `alpha` along `step` (`projected` when already made), then scaled in time
    by `_time_scaled`. With moving ends the scale is searched on the trajectory's three parts (`time_scaling`) and
    the knots interpolated again; that scaled iterate replaces the unscaled one only where it lowers the merit
    f + `penalty`·violation (far outside the limits the least-violating scale can cost more than it saves)."""
    trial = projected if projected is not None else _project(scaling, *_stepped(layout, current, step, alpha))
    if not scaling.problem.at_rest:
        factor = _moving_ends_scaling(scaling, trial.spans, trial.positions).best_scale()
        factor = max(factor, MIN_SPAN_S / float(trial.spans.min()))
        if abs(factor - 1.0) <= 1e-12:
            return trial
        rescaled = _project(scaling, trial.spans * factor, trial.positions)
        merits = [x.objective + penalty * x.violation for x in (rescaled, trial)]
        return rescaled if merits[0] <= merits[1] else trial
    return _time_scaled(scaling, trial)


def moving_ends_scaling(problem: PlanProblem, knot_times: np.ndarray, knot_positions: np.ndarray) -> MovingEndsScaling:
    """The time scaling with moving ends (`time_scaling.MovingEndsScaling`, every limit at 1) of the trajectory
    through `knot_positions` (S + 1, K) [rad] at `knot_times` (S + 1,) [s] in `problem`'s end states, from the
    engine's kernel (`_moving_ends_scaling`): what `evaluate` rescales and repairs moving plans with."""
    return _moving_ends_scaling(
        _Scaling.of(problem), np.diff(np.asarray(knot_times, dtype=float)), np.asarray(knot_positions, dtype=float), 1.0
    )


def _moving_ends_scaling(
    scaling: _Scaling, spans: np.ndarray, knot_positions: np.ndarray, bound: float = _BOUND
) -> MovingEndsScaling:
    """The time scaling with moving ends (`time_scaling`) of the trajectory through `knot_positions` (S + 1, K)
    [rad] on `spans` (S,) [s], from the kernel: its three
    parts' knot states from one banded solve (the rest part's K columns, the end velocities', the end
    accelerations'), their hull rows from `kernel.span_hull` and their jerk energy products M_ij from
    `kernel.energy_products`. Built from scipy's interpolation of the parts, the scaling took most of a line-search
    trial's time with moving ends (session 18)."""
    dof = knot_positions.shape[1]
    positions = np.zeros((knot_positions.shape[0], 3 * dof))
    positions[:, :dof] = knot_positions
    end_velocities, end_accelerations = np.zeros((2, 3 * dof)), np.zeros((2, 3 * dof))
    end_velocities[:, dof : 2 * dof] = scaling.end_velocities
    end_accelerations[:, 2 * dof :] = scaling.end_accelerations
    velocities, accelerations = kernel.knot_derivatives(spans, positions, end_velocities, end_accelerations)
    # (3, S + 1, K) each: the parts' knot states, part by part
    states = [np.ascontiguousarray(x.reshape(x.shape[0], 3, dof).transpose(1, 0, 2))
              for x in (positions, velocities, accelerations)]
    hulls = [
        kernel.span_hull(
            spans, states[0][i], states[1][i], states[2][i], scaling.centre if i == 0 else np.zeros(dof),
            scaling.row_scale, scaling.row_exists, scaling.velocity, scaling.acceleration, bound,
        )[1]
        for i in range(3)
    ]
    energy = kernel.energy_products(spans, *states)  # (3, 3, K): M_ij
    stacked = np.stack(hulls)  # (3, S, K, R_hull)
    rows = [stacked[..., index].reshape(3, -1) for index in _HULL_ROWS_BY_KIND]  # each part's (S, K, r) in order
    # the kernel's position, velocity and acceleration rows are a span's inner ordinates; its end ordinates are the
    # knot states (the positions do not scale: only the rest part has them)
    knots = np.where(scaling.bounded, (knot_positions - scaling.centre) * scaling.row_scale[:, 0], 0.0).ravel()
    ends = [np.stack([knots, np.zeros_like(knots), np.zeros_like(knots)]),
            (states[1] / scaling.velocity).reshape(3, -1), (states[2] / scaling.acceleration).reshape(3, -1)]
    for kind, end in enumerate(ends):
        rows[kind] = np.concatenate([rows[kind], end], axis=1)
    return MovingEndsScaling.from_parts(scaling.problem, rows, energy, float(spans.sum()), bound)


def _time_scaled(scaling: _Scaling, iterate: _Iterate) -> _Iterate:
    """`iterate` (at rest at both ends) with every span × s, the uniform time scale that minimises the objective
    along the one direction the per-span Hessian models worst: λ·J/s³ + (1 − λ)·T·s is least at
    s = (3λJ / ((1 − λ)T))^¼, and s may not go below the smallest scale that keeps every velocity, acceleration
    and jerk row inside, nor put a span below the minimum (a path that does not move). The same path: knot
    velocities / s, accelerations / s², its figures scaled (`kernel.time_scaled_point`)."""
    factor, spans, velocities, accelerations, *figures, duration = kernel.time_scaled_point(
        iterate.spans, iterate.velocities, iterate.accelerations, iterate.states, iterate.hull, iterate.energy,
        iterate.knot_ratios, iterate.maxima, iterate.jerk_rms, iterate.duration, scaling.jerk_weight, _SQRT_EPS,
        _BOUND, MIN_SPAN_S,
    )
    if abs(factor - 1.0) <= 1e-12:
        return iterate
    return _iterate_of(spans, iterate.positions, velocities, accelerations, duration, figures)
