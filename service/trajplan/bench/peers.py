"""The peers trajplan is compared with, each planning a `PlanProblem` into a judged `Trajectory`.

- `iptp`: MoveIt's iterative parabolic time parameterisation (velocity-limited segment times, stretched until the
  parabolic waypoint accelerations respect the limits), executed the way a ros_control joint trajectory
  controller does: quintic Hermite segments through the waypoint positions, velocities and accelerations.
- `totg`: Kunz & Stilman (2012): straight segments joined by circular blends (bounded deviation), then the
  time-optimal phase-plane velocity profile under velocity and acceleration limits by forward and backward
  integration on a fine path grid.
- `toppra`: the PyPI package on a cubic spline through the waypoints with velocity and acceleration limits.
- `ruckig`: the PyPI package's free edition (no intermediate waypoints offline): a jerk-limited rest-to-rest
  motion to every waypoint in turn.
- `nsga2`: pymoo's NSGA-II on trajplan's own decision variables (the waypoint intervals) with objectives T and J
  and trajplan's limit constraints; the reported point is the final front's best for the case's λ.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

from trajplan.bench.judge import Trajectory
from trajplan.core.evaluate import Evaluation, evaluate
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import span_bezier
from trajplan.core.warm_start import heuristic_start

# ----------------------------------------------------------------------------------------------------- IPTP


def iptp(problem: PlanProblem, max_passes: int = 200) -> Trajectory:
    """Iterative parabolic time parameterisation (MoveIt 1), quintic Hermite execution."""
    limits = problem.limits
    q = problem.waypoints
    step = np.diff(q, axis=0)
    times = np.maximum(np.max(np.abs(step) / limits.velocity, axis=1), 1e-3)
    for _ in range(max_passes):
        changed = False
        for i in range(len(times) + 1):
            # parabolic acceleration at waypoint i between the segments before and after it (rest at the ends)
            before = step[i - 1] / times[i - 1] if i > 0 else np.zeros(problem.dof)
            after = step[i] / times[i] if i < len(times) else np.zeros(problem.dof)
            span = (times[i - 1] if i > 0 else 0.0) + (times[i] if i < len(times) else 0.0)
            accel = 2 * (after - before) / span
            excess = float(np.max(np.abs(accel) / limits.acceleration))
            if excess > 1 + 1e-9:
                factor = np.sqrt(excess) * (1 + 1e-6)
                if i > 0:
                    times[i - 1] *= factor
                if i < len(times):
                    times[i] *= factor
                changed = True
        if not changed:
            break
    segment_velocity = step / times[:, None]
    velocity = np.zeros_like(q)
    acceleration = np.zeros_like(q)
    velocity[1:-1] = (segment_velocity[:-1] + segment_velocity[1:]) / 2
    acceleration[1:-1] = 2 * (segment_velocity[1:] - segment_velocity[:-1]) / (times[:-1, None] + times[1:, None])
    return hermite_trajectory(q, velocity, acceleration, times)


def hermite_trajectory(q: np.ndarray, v: np.ndarray, a: np.ndarray, intervals: np.ndarray) -> Trajectory:
    """Piecewise quintic through positions, velocities and accelerations (I, K) at the waypoints."""
    knots = np.concatenate([[0.0], np.cumsum(intervals)])
    pieces = []
    for s, h in enumerate(intervals):
        b = np.stack(span_bezier(h, q[s], v[s], a[s], q[s + 1], v[s + 1], a[s + 1])[0])
        pieces.append(BSpline(np.r_[[knots[s]] * 6, [knots[s + 1]] * 6], b, 5))

    def evaluate_at(t: np.ndarray, order: int) -> np.ndarray:
        index = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(intervals) - 1)
        out = np.empty((len(t), q.shape[1]))
        for s in np.unique(index):
            mask = index == s
            out[mask] = pieces[s](t[mask], order)
        return out

    return Trajectory(float(knots[-1]), evaluate_at, max_order=3)


# ----------------------------------------------------------------------------------------------------- TOTG


class BlendedPath:
    """Straight segments between waypoints joined by circular blends of bounded deviation (Kunz & Stilman §III).

    Arc length s ∈ [0, length]; `at(s)` gives q(s), q'(s), q''(s), each (N, K).
    """

    def __init__(self, waypoints: np.ndarray, max_deviation: float) -> None:
        points = waypoints[np.r_[True, np.any(np.abs(np.diff(waypoints, axis=0)) > 1e-9, axis=1)]]
        self.pieces: list[tuple[str, float, tuple[np.ndarray, ...]]] = []  # kind, length, data
        if len(points) < 2:
            self.pieces.append(("line", 0.0, (points[0], np.zeros_like(points[0]))))
            return
        directions, lengths = [], []
        for p0, p1 in zip(points[:-1], points[1:], strict=True):
            d = p1 - p0
            lengths.append(float(np.linalg.norm(d)))
            directions.append(d / lengths[-1])
        blend_lengths = [0.0] * len(points)
        for i in range(1, len(points) - 1):
            cos_angle = float(np.clip(directions[i - 1] @ directions[i], -1.0, 1.0))
            angle = np.arccos(cos_angle)
            if angle < 1e-6:
                continue
            by_deviation = max_deviation * np.sin(angle / 2) / (1 - np.cos(angle / 2))
            blend_lengths[i] = min(lengths[i - 1] / 2, lengths[i] / 2, by_deviation)
        cursor = points[0]
        for i in range(len(points) - 1):
            end = points[i + 1] - directions[i] * blend_lengths[i + 1]
            line_length = float(np.linalg.norm(end - cursor))
            self.pieces.append(("line", line_length, (cursor.copy(), directions[i])))
            cursor = end
            if i + 1 < len(points) - 1 and blend_lengths[i + 1] > 0:
                angle = np.arccos(np.clip(directions[i] @ directions[i + 1], -1.0, 1.0))
                radius = blend_lengths[i + 1] / np.tan(angle / 2)
                x = directions[i]
                toward = directions[i + 1] - directions[i]
                y = toward / np.linalg.norm(toward)
                centre = cursor + y * radius
                # unit vectors in the blend plane from the centre: start point is centre − radius·y
                self.pieces.append(("arc", radius * angle, (centre, -y, x, np.array(radius))))
                cursor = points[i + 1] + directions[i + 1] * blend_lengths[i + 1]
        self.offsets = np.concatenate([[0.0], np.cumsum([p[1] for p in self.pieces])])
        self.length = float(self.offsets[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        index = np.clip(np.searchsorted(self.offsets, s, side="right") - 1, 0, len(self.pieces) - 1)
        dof = len(self.pieces[0][2][0])
        q, dq, ddq = (np.zeros((len(s), dof)) for _ in range(3))
        for i in np.unique(index):
            mask = index == i
            local = s[mask] - self.offsets[i]
            kind, _, data = self.pieces[i]
            if kind == "line":
                start, direction = data
                q[mask] = start + local[:, None] * direction
                dq[mask] = direction
            else:
                centre, u, w, radius_array = data
                radius = float(radius_array)
                phi = local / radius
                q[mask] = centre + radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
                dq[mask] = -np.sin(phi)[:, None] * u + np.cos(phi)[:, None] * w
                ddq[mask] = -(np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w) / radius
        return q, dq, ddq


def _acceleration_bounds(dq: np.ndarray, ddq: np.ndarray, x: np.ndarray, amax: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per grid point, the range of s̈ with |q' s̈ + q'' ṡ²| ≤ a for every joint at ṡ² = x. Returns (low, high)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        bound1 = (-amax - ddq * x[:, None]) / dq
        bound2 = (amax - ddq * x[:, None]) / dq
    low = np.where(np.abs(dq) > 1e-12, np.minimum(bound1, bound2), -np.inf).max(axis=1)
    high = np.where(np.abs(dq) > 1e-12, np.maximum(bound1, bound2), np.inf).min(axis=1)
    return low, high


def _max_velocity_squared(dq: np.ndarray, ddq: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Largest ṡ² per grid point allowed by the velocity limits and by a non-empty s̈ range (bisection, all
    curved points at once)."""
    with np.errstate(divide="ignore"):
        by_velocity = np.min(np.where(np.abs(dq) > 1e-12, (vmax / np.abs(dq)) ** 2, np.inf), axis=1)
    limit = np.minimum(by_velocity, 1e6)
    curved = np.flatnonzero(np.any(np.abs(ddq) > 1e-12, axis=1))
    if curved.size == 0:
        return by_velocity
    cdq, cddq = dq[curved], ddq[curved]
    lo, hi = np.zeros(curved.size), limit[curved].copy()
    top_ok = _feasible(cdq, cddq, hi, amax)
    for _ in range(50):
        mid = (lo + hi) / 2
        ok = _feasible(cdq, cddq, mid, amax)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    result = by_velocity.copy()
    result[curved] = np.where(top_ok, result[curved], lo)
    return result


def _feasible(dq: np.ndarray, ddq: np.ndarray, x: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """(N,) bool: whether some s̈ satisfies every joint's acceleration limit at ṡ² = x."""
    low, high = _acceleration_bounds(dq, ddq, x, amax)
    still = np.all(np.where(np.abs(dq) <= 1e-12, np.abs(ddq) * x[:, None] <= amax, True), axis=1)
    return (low <= high + 1e-12) & still


def totg(problem: PlanProblem, max_deviation: float = 0.05, grid_step: float = 2e-3) -> Trajectory:
    """Time-optimal trajectory generation along a blended path (velocity and acceleration limits)."""
    limits = problem.limits
    path = BlendedPath(problem.waypoints, max_deviation)
    n = max(200, int(np.ceil(path.length / grid_step)) + 1)
    s = np.linspace(0.0, path.length, n)
    ds = s[1] - s[0]
    _, dq, ddq = path.at(s)
    x_max = _max_velocity_squared(dq, ddq, limits.velocity, limits.acceleration)
    # Path curvature jumps where a line meets a blend: each grid interval must satisfy both of its ends.
    x_max = np.minimum(x_max, np.minimum(np.r_[x_max[1:], np.inf], np.r_[np.inf, x_max[:-1]]))
    amax = limits.acceleration
    x = np.empty(n)
    x[0] = 0.0
    for i in range(n - 1):  # forward: accelerate as hard as both ends of the interval allow
        pair = slice(i, i + 2)
        _, high = _acceleration_bounds(dq[pair], ddq[pair], np.full(2, x[i]), amax)
        x[i + 1] = min(x_max[i + 1], max(0.0, x[i] + 2 * ds * max(float(high.min()), 0.0)))
    x[-1] = 0.0
    for i in range(n - 1, 0, -1):  # backward: brake as hard as both ends allow
        pair = slice(i - 1, i + 1)
        low, _ = _acceleration_bounds(dq[pair], ddq[pair], np.full(2, x[i]), amax)
        x[i - 1] = min(x[i - 1], x[i] - 2 * ds * min(float(low.max()), 0.0))
    speed = np.sqrt(np.maximum(x, 0.0))
    dt = 2 * ds / np.maximum(speed[:-1] + speed[1:], 1e-12)
    t_grid = np.concatenate([[0.0], np.cumsum(dt)])
    sdd = np.diff(x) / (2 * ds)

    def evaluate_at(t: np.ndarray, order: int) -> np.ndarray:
        index = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, n - 2)
        tau = t - t_grid[index]
        # constant s̈ on each grid interval
        s_t = np.minimum(s[index] + speed[index] * tau + 0.5 * sdd[index] * tau**2, path.length)
        sd_t = np.maximum(speed[index] + sdd[index] * tau, 0.0)
        q, dq_t, ddq_t = path.at(s_t)
        if order == 0:
            return q
        if order == 1:
            return dq_t * sd_t[:, None]
        return dq_t * sdd[index][:, None] + ddq_t * (sd_t**2)[:, None]

    # The grid integration follows the maximum velocity curve without Kunz & Stilman's switching-point search,
    # which overshoots the acceleration limit by a few per cent on some blends; a uniform time scaling (exact for
    # velocity and acceleration) removes the overshoot at that cost in duration.
    probe = np.linspace(0.0, float(t_grid[-1]), max(2000, int(t_grid[-1] * 1000)))
    scale = max(
        1.0,
        float(np.max(np.abs(evaluate_at(probe, 1)) / limits.velocity)),
        float(np.sqrt(np.max(np.abs(evaluate_at(probe, 2)) / limits.acceleration))),
    )

    def scaled_at(t: np.ndarray, order: int) -> np.ndarray:
        return evaluate_at(np.asarray(t) / scale, order) / scale**order

    return Trajectory(float(t_grid[-1]) * scale, scaled_at, max_order=2)


# ----------------------------------------------------------------------------------------------------- toppra


def toppra_plan(problem: PlanProblem) -> Trajectory:
    """TOPP-RA on a cubic spline through the waypoints (chord-length parameter), velocity and acceleration limits."""
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    toppra.setup_logging("WARNING")
    limits = problem.limits
    chord = np.linalg.norm(np.diff(problem.waypoints, axis=0), axis=1)
    ss = np.concatenate([[0.0], np.cumsum(np.maximum(chord, 1e-6))])
    path = toppra.SplineInterpolator(ss / ss[-1], problem.waypoints, bc_type="clamped")
    velocity = constraint.JointVelocityConstraint(np.stack([-limits.velocity, limits.velocity], axis=1))
    acceleration = constraint.JointAccelerationConstraint(
        np.stack([-limits.acceleration, limits.acceleration], axis=1)
    )
    instance = algo.TOPPRA([velocity, acceleration], path, parametrizer="ParametrizeConstAccel")
    trajectory = instance.compute_trajectory(0, 0)
    if trajectory is None:
        raise RuntimeError("toppra found no parameterisation")
    return Trajectory(
        float(trajectory.duration), lambda t, order: np.asarray(trajectory(t, order)), max_order=2
    )


# ----------------------------------------------------------------------------------------------------- ruckig


def ruckig_plan(problem: PlanProblem) -> Trajectory:
    """Ruckig (free edition): a time-optimal jerk-limited rest-to-rest motion to each waypoint in turn."""
    import ruckig

    limits = problem.limits
    dof = problem.dof
    segments = []
    for start, target in zip(problem.waypoints[:-1], problem.waypoints[1:], strict=True):
        parameters = ruckig.InputParameter(dof)
        parameters.current_position = start.tolist()
        parameters.current_velocity = [0.0] * dof
        parameters.current_acceleration = [0.0] * dof
        parameters.target_position = target.tolist()
        parameters.target_velocity = [0.0] * dof
        parameters.target_acceleration = [0.0] * dof
        parameters.max_velocity = limits.velocity.tolist()
        parameters.max_acceleration = limits.acceleration.tolist()
        parameters.max_jerk = limits.jerk.tolist()
        trajectory = ruckig.Trajectory(dof)
        result = ruckig.Ruckig(dof).calculate(parameters, trajectory)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"ruckig failed: {result}")
        segments.append(trajectory)
    starts = np.concatenate([[0.0], np.cumsum([seg.duration for seg in segments])])

    def evaluate_at(t: np.ndarray, order: int) -> np.ndarray:
        index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segments) - 1)
        out = np.empty((len(t), dof))
        for row, (i, time) in enumerate(zip(index, t, strict=True)):
            out[row] = segments[i].at_time(float(min(time - starts[i], segments[i].duration)))[order]
        return out

    return Trajectory(float(starts[-1]), evaluate_at, max_order=2)


# ----------------------------------------------------------------------------------------------------- NSGA-II


def nsga2_plan(problem: PlanProblem, population: int = 40, generations: int = 60, seed: int = 0) -> Trajectory:
    """NSGA-II's final front (`nsga2_front`), the returned point minimising λ·J + (1 − λ)·T over its feasible
    members (the least infeasible when none is)."""
    lam = problem.jerk_weight
    best = min(
        nsga2_front(problem, population, generations, seed),
        key=lambda e: (not e.within_limits, lam * e.jerk + (1 - lam) * e.duration),
    )
    return spline_trajectory(best.spline)


def nsga2_front(problem: PlanProblem, population: int = 40, generations: int = 60, seed: int = 0) -> list[Evaluation]:
    """NSGA-II over the waypoint intervals: objectives (T, J), constraints hull ratio − 1 ≤ 0 per limit kind;
    `population` × `generations` evaluations. Returns the final front's members, evaluated (the heuristic start
    alone when the run returns none).

    The population starts around the heuristic start (the paper's "preliminary feasible set"); intervals range
    over [0.2, 5] × the heuristic's.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import ElementwiseProblem
    from pymoo.optimize import minimize

    start = heuristic_start(problem).intervals
    kinds = ("position", "velocity", "acceleration", "jerk")

    class IntervalProblem(ElementwiseProblem):
        def __init__(self) -> None:
            super().__init__(n_var=len(start), n_obj=2, n_ieq_constr=4, xl=0.2 * start, xu=5.0 * start)

        def _evaluate(self, x: np.ndarray, out: dict, *args: object, **kwargs: object) -> None:
            figures = evaluate(problem, x)
            out["F"] = [figures.duration, figures.jerk]
            out["G"] = [figures.hull_ratio[k] - 1.0 for k in kinds]

    rng = np.random.default_rng(seed)
    initial = start[None, :] * np.exp(rng.normal(0.0, 0.2, (population, len(start))))
    initial[0] = start
    algorithm = NSGA2(pop_size=population, sampling=np.clip(initial, 0.2 * start, 5.0 * start))
    result = minimize(IntervalProblem(), algorithm, ("n_gen", generations), seed=seed, verbose=False)
    candidates = np.atleast_2d(result.X) if result.X is not None else start[None, :]
    return [evaluate(problem, x) for x in candidates]


def spline_trajectory(spline: BSpline) -> Trajectory:
    """A trajplan B-spline as a judged trajectory (analytic derivatives up to jerk)."""
    return Trajectory(float(spline.t[-1]), lambda t, order: spline(t, order), max_order=3)
