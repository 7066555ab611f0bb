"""The SQP refinement: CasADi `sqpmethod` over the waypoint intervals, one solver per problem shape.

Decision variables: the I − 1 waypoint intervals h [s], as multiples of the start's, and one slack on the
position constraints (an exact l1 penalty, so a start that leaves a position range still gives feasible QPs).
The control points follow from the interpolation system (`spline.knot_states`, symbolic), so every iterate
passes every waypoint and is at rest at both ends. Constraints: the Bézier ordinates (`spline.hull_ordinates`)
of every span's position (bounded joints), velocity, acceleration and jerk, each scaled by its limit into
[−1, 1]; by the convex-hull property they bound the trajectory at every instant.
Objective: λ·J + (1 − λ)·T with J's span integrals exact (q''' is quadratic on a span).

A solver is built once per (I, which joints are bounded) with waypoints, limits and λ as parameters and cached,
so the build cost (reported apart as `build_ms`) is paid once per waypoint count in a process.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from trajplan.core.problem import PlanProblem
from trajplan.core.spline import hull_ordinates, knot_states, span_bezier, span_jerk_energy

MIN_INTERVAL_S = 1e-3
# An interval may grow to this multiple of its start: the starts are already time-scaled to be optimal, and an
# unbounded step from a start that violates a position limit was seen to run the intervals off to 1e17 s.
MAX_GROWTH = 100.0
# Constraints are imposed on [−(1 − δ), 1 − δ] so that a solution accepted at the primal tolerance still keeps
# every limit: position cannot be repaired afterwards by time scaling, velocity to jerk can.
_BOUND = 1.0 - 2e-6
POSITION_PENALTY = 1e5  # objective units per unit of position slack (limit-relative)
_BOTH, _UPPER, _LOWER = 0, 1, 2  # which side of a constraint row is bounded
# J = Σ sqrt(S_k/T + ε): ε keeps the gradient finite for a joint that does not move (S_k ≡ 0). It only shifts the
# optimiser's objective by at most K·sqrt(ε); reported figures are recomputed exactly from the spline.
_SQRT_EPS = 1e-10


@dataclass(frozen=True)
class SolverSettings:
    """Options of the SQP; `max_iterations` caps the iterations of one solve."""

    max_iterations: int = 100
    tolerance: float = 1e-6  # primal: constraint violation, in units of the limits
    optimality_tolerance: float = 1e-4  # dual: stationarity; 1e-6 took ~15 % more iterations for < 1e-5 objective
    hessian: str = "limited-memory"  # BFGS; "exact" (CasADi's Hessian of the whole graph) was slower in every run
    # daqp (dual active set) rather than qpOASES: equally fast here, and a failed solve leaves no state behind,
    # whereas qpOASES hot-starts the next problem from a broken working set (measured: after one failure, 6 of
    # 7 following 48-waypoint solves ended after 1–4 iterations with Non_Regular_Sensitivities).
    qp_solver: str = "daqp"


@dataclass(frozen=True)
class SqpOutcome:
    """What one SQP solve returned. intervals: (I − 1,) [s]."""

    intervals: np.ndarray
    converged: bool
    iterations: int
    return_status: str
    solve_ms: float
    build_ms: float


@dataclass(frozen=True)
class _Solver:
    """A built solver and the bounds of its constraint rows."""

    function: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray


class SolverCache:
    """Builds and keeps one CasADi solver per problem shape. Not shared between processes (CasADi objects do
    not pickle); thread-safe within one."""

    def __init__(self, settings: SolverSettings | None = None) -> None:
        self.settings = settings or SolverSettings()
        self._solvers: dict[tuple[int, tuple[bool, ...]], _Solver] = {}
        self._lock = threading.Lock()

    def get(self, n_waypoints: int, bounded: tuple[bool, ...]) -> tuple[_Solver, float]:
        """The solver for this shape and the milliseconds spent building it now (0 when cached)."""
        key = (n_waypoints, bounded)
        with self._lock:
            solver = self._solvers.get(key)
            if solver is not None:
                return solver, 0.0
            start = time.perf_counter()
            solver = _build_solver(n_waypoints, bounded, self.settings)
            self._solvers[key] = solver
            return solver, (time.perf_counter() - start) * 1e3

    def prebuild(self, n_waypoints: int, bounded: tuple[bool, ...]) -> float:
        """Build the solver for this shape ahead of use; returns the build milliseconds (0 when cached)."""
        return self.get(n_waypoints, bounded)[1]

    def solve(self, problem: PlanProblem, initial_intervals: np.ndarray, position_excess: float = 0.0) -> SqpOutcome:
        """Refine `initial_intervals` (I − 1,) [s] for `problem`. position_excess: how far the start's position
        hull exceeds the limits (its ratio − 1, ≤ 0 when inside), which sizes the slack's start."""
        bounded = tuple(bool(b) for b in problem.limits.bounded)
        solver, build_ms = self.get(problem.n_waypoints, bounded)
        scale = np.maximum(np.asarray(initial_intervals, dtype=float), MIN_INTERVAL_S)
        slack0 = max(position_excess, 0.0) + 1e-6
        start = time.perf_counter()
        result = solver.function(
            x0=np.append(np.ones_like(scale), slack0),
            p=np.concatenate([_parameters(problem), scale]),
            lbx=np.append(MIN_INTERVAL_S / scale, 0.0),
            ubx=np.append(np.full_like(scale, MAX_GROWTH), np.inf),
            lbg=solver.lbg,
            ubg=solver.ubg,
        )
        solve_ms = (time.perf_counter() - start) * 1e3
        stats = solver.function.stats()
        x = np.asarray(result["x"], dtype=float).ravel()
        return SqpOutcome(
            intervals=x[:-1] * scale,
            converged=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", 0)),
            return_status=str(stats.get("return_status", "")),
            solve_ms=solve_ms,
            build_ms=build_ms,
        )


def _parameters(problem: PlanProblem) -> np.ndarray:
    limits = problem.limits
    bounded = limits.bounded
    return np.concatenate(
        [
            problem.waypoints.ravel(),
            limits.velocity,
            limits.acceleration,
            limits.jerk,
            limits.position_lower[bounded],
            limits.position_upper[bounded],
            [problem.jerk_weight],
        ]
    )


def _build_solver(n_waypoints: int, bounded: tuple[bool, ...], settings: SolverSettings) -> _Solver:
    dof = len(bounded)
    n_bounded = sum(bounded)
    bounded_idx = [k for k in range(dof) if bounded[k]]
    # The decision variables are the intervals relative to the start's, h = x ⊙ scale with x₀ = 1: BFGS begins
    # from the identity, which suits x far better than h (intervals span 10 ms to seconds).
    # The last decision variable is a slack σ ≥ 0 on the position constraints, priced at POSITION_PENALTY per
    # unit (an exact l1 penalty): from a start whose path leaves a position range every QP stays feasible,
    # and σ = 0 at any solution that keeps the limits.
    x = ca.SX.sym("x", n_waypoints)
    scale = ca.SX.sym("scale", n_waypoints - 1)
    h = x[: n_waypoints - 1] * scale
    slack = x[n_waypoints - 1]
    way = ca.SX.sym("waypoints", n_waypoints * dof)
    vmax, amax, jmax = (ca.SX.sym(name, dof) for name in ("vmax", "amax", "jmax"))
    lower, upper = ca.SX.sym("lower", n_bounded), ca.SX.sym("upper", n_bounded)
    lam = ca.SX.sym("lam")
    params = ca.vertcat(way, vmax, amax, jmax, lower, upper, lam, scale)

    rows = [ca.reshape(way[i * dof : (i + 1) * dof], 1, dof) for i in range(n_waypoints)]
    times = [ca.SX(0.0)]
    for i in range(n_waypoints - 1):
        times.append(times[-1] + h[i])
    velocities, accelerations = knot_states(times, rows)
    states = ca.vertcat(*[ca.reshape(x, -1, 1) for x in velocities[1:-1] + accelerations[1:-1]])
    # The constraints and objective are local in (h, knot states); only the knot states depend on h globally.
    # Writing them over a free symbol for the knot states lets the Jacobian be assembled by the chain rule
    # (sparse local Jacobians times the dense d(states)/dh), far cheaper than differentiating the whole graph.
    state_sym = ca.SX.sym("states", states.numel())
    n_inner = n_waypoints - 2
    zero = ca.SX.zeros(1, dof)
    vel = [zero] + [ca.reshape(state_sym[i * dof : (i + 1) * dof], 1, dof) for i in range(n_inner)] + [zero]
    acc_offset = n_inner * dof
    acc = (
        [zero]
        + [ca.reshape(state_sym[acc_offset + i * dof : acc_offset + (i + 1) * dof], 1, dof) for i in range(n_inner)]
        + [zero]
    )
    inv_v, inv_a, inv_j = (ca.reshape(1 / limit, 1, dof) for limit in (vmax, amax, jmax))
    centre = ca.reshape((upper + lower) / 2, 1, n_bounded)
    inv_half = ca.reshape(2 / (upper - lower), 1, n_bounded)

    constraints: list[ca.SX] = []
    kinds: list[int] = []
    energy = ca.SX.zeros(1, dof)
    for s in range(n_waypoints - 1):
        b, d, e, f = span_bezier(h[s], rows[s], vel[s], acc[s], rows[s + 1], vel[s + 1], acc[s + 1])
        energy = energy + span_jerk_energy(h[s], f)
        b, d, e, f = hull_ordinates(b, d, e, f)
        first = s == 0
        # Span ends are shared with the neighbouring span (C4 continuity): constrain each once. Position ends
        # are waypoints, already checked against the limits.
        if n_bounded:
            for ordinate in b[1:-1]:
                relative = (ca.horzcat(*[ordinate[0, k] for k in bounded_idx]) - centre) * inv_half
                constraints.append(relative - slack)
                kinds += [_UPPER] * n_bounded
                constraints.append(relative + slack)
                kinds += [_LOWER] * n_bounded
        for ordinates, inv, keep_first in ((d, inv_v, False), (e, inv_a, False), (f, inv_j, first)):
            start = 0 if keep_first else 1
            end = len(ordinates) if ordinates is f or s == n_waypoints - 2 else len(ordinates) - 1
            constraints += [ordinate * inv for ordinate in ordinates[start:end]]
            kinds += [_BOTH] * (dof * (end - start))
    duration = h[0]
    for i in range(1, n_waypoints - 1):
        duration = duration + h[i]
    jerk = ca.sum2(ca.sqrt(energy / duration + _SQRT_EPS))
    local_f = lam * jerk + (1 - lam) * duration + POSITION_PENALTY * slack
    local_g = ca.vertcat(*[ca.reshape(c, -1, 1) for c in constraints])

    local = ca.Function(
        "local_terms",
        [x, state_sym, params],
        [local_f, local_g, ca.gradient(local_f, x), ca.gradient(local_f, state_sym),
         ca.jacobian(local_g, x), ca.jacobian(local_g, state_sym)],
    )
    state_fun = ca.Function("knot_states", [x, params], [states, ca.jacobian(states, x)])
    objective, g = (ca.substitute(expression, state_sym, states) for expression in (local_f, local_g))

    hm, pm = ca.MX.sym("x", x.numel()), ca.MX.sym("p", params.numel())
    state_m, state_jac = state_fun(hm, pm)
    f_m, g_m, f_h, f_x, g_h, g_x = local(hm, state_m, pm)
    jac_fg = ca.Function(
        "nlp_jac_fg",
        [hm, pm],
        [f_m, f_h + ca.mtimes(state_jac.T, f_x), g_m, g_h + ca.mtimes(g_x, state_jac)],
        ["x", "p"],
        ["f", "grad_f_x", "g", "jac_g_x"],
    )
    nlp = {"x": x, "p": params, "f": objective, "g": g}
    opts: dict[str, Any] = {
        "hessian_approximation": settings.hessian,
        "max_iter": settings.max_iterations,
        "tol_pr": settings.tolerance,
        "tol_du": settings.optimality_tolerance,
        "qpsol": settings.qp_solver,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "error_on_fail": False,
        "jac_fg": jac_fg,
    }
    if settings.qp_solver == "qpoases":
        opts["qpsol_options"] = {"printLevel": "none", "error_on_fail": False}
    else:
        opts["qpsol_options"] = {"error_on_fail": False}
    if settings.hessian == "exact":
        opts["convexify_strategy"] = "regularize"
    kind = np.array(kinds)
    lbg = np.where(kind == _UPPER, -np.inf, -_BOUND)
    ubg = np.where(kind == _LOWER, np.inf, _BOUND)
    with _quiet_stdout():
        function = ca.nlpsol(f"trajplan_sqp_{n_waypoints}", "sqpmethod", nlp, opts)
    return _Solver(function, lbg, ubg)


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """qpOASES prints its licence banner on the C-level stdout when a solver is made; the CLI's stdout carries
    JSON, so that fd points to /dev/null meanwhile."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
