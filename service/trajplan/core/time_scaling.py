"""Uniform time scaling of a trajectory whose ends are not at rest.

At rest, scaling every knot time by s keeps the control points: velocity scales by 1/s, acceleration by 1/s²,
jerk by 1/s³ (`evaluate.time_scaled`, closed form). With given end velocities and accelerations it cannot: they
must stay what the request says. The interpolating spline is linear in its data, so it is the sum of three parts
(`spline.interpolate_parts`): the rest-to-rest spline through the positions, and the splines through zeros with
only the end velocities, resp. only the end accelerations. On knot times × s those parts are exactly the
unscaled ones with positions × 1, s and s² (q(t) = R(t/s) + s·V(t/s) + s²·A(t/s) keeps q'(0) = V'(0) and
q''(0) = A''(0)). So every Bézier ordinate of the k-th derivative is s^−k (P_R + s·P_V + s²·P_A), and the jerk
energy of joint k is s^−5 Σ_ij s^(i+j) M_ij,k: the limit ratios and the objective of any scale follow from one
interpolation, and the best scale is found by a search on s without solving again.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from trajplan.core.feasibility import LIMIT_KINDS
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import hull_ordinates, interpolate_parts, jerk_gram_rows, spline_spans

_GRID = 2.0 ** np.linspace(-8.0, 8.0, 33)  # scales tried around the rest part's own feasible scale
_SECTIONS = 16  # scales tried at once inside a bracket, each round of the refinement
_REFINE_ROUNDS = 5  # each narrows a bracket to 1/17 (the feasibility edge) or 1/8 (the objective's minimum)


class MovingEndsScaling:
    """The limit ratios and objective of the trajectory through `knot_positions` (S + 1, K) [rad] at
    `knot_times` (S + 1,) [s] × s, with `problem`'s end states, as functions of the scale s. A scale keeps the
    limits when every ratio is at most `bound`. Built from the three parts interpolated (`interpolate_parts`), or
    from their hull ordinates and energies (`from_parts`: the engine's kernel gives them, no spline is built)."""

    def __init__(
        self, problem: PlanProblem, knot_times: np.ndarray, knot_positions: np.ndarray, bound: float = 1.0
    ) -> None:
        parts = interpolate_parts(knot_times, knot_positions, problem.states)
        self._setup(problem, knot_times, [spline_spans(part, knot_times) for part in parts], bound)

    @classmethod
    def from_parts(
        cls, problem: PlanProblem, hull: Sequence[np.ndarray], energy: np.ndarray, duration: float,
        bound: float = 1.0,
    ) -> MovingEndsScaling:
        """The same from the three parts' hull ordinates, already over their limits: hull[kind] (3, N) for
        position (the rest part's from the range's centre), velocity, acceleration and jerk, and the parts' jerk
        energy products M_ij (3, 3, K) [rad²/s⁵] (the engine's kernel gives them without building a spline)."""
        scaling = cls.__new__(cls)
        scaling._arrays(problem, [np.ascontiguousarray(rows, dtype=float) for rows in hull], energy, duration, bound)
        return scaling

    def _setup(
        self, problem: PlanProblem, knot_times: np.ndarray, spans: list[tuple[list[Any], ...]], bound: float
    ) -> None:
        """spans: each part's Bézier ordinates (`spline_spans`)."""
        limits = problem.limits
        bounded = limits.bounded
        lower = np.where(bounded, limits.position_lower, -1.0)
        upper = np.where(bounded, limits.position_upper, 1.0)
        centre = np.where(bounded, (upper + lower) / 2, 0.0)
        half = np.where(bounded, (upper - lower) / 2, np.inf)
        inverse = [1 / half, 1 / limits.velocity, 1 / limits.acceleration, 1 / limits.jerk]
        hulls = [hull_ordinates(*part) for part in spans]
        hull = []
        for kind in range(4):
            rows = [np.stack(hulls[i][kind]) for i in range(3)]  # each (n, S, K)
            if kind == 0:
                rows[0] = rows[0] - centre
            hull.append(np.stack([(row * inverse[kind]).reshape(-1) for row in rows]))
        h = np.diff(knot_times)[:, None]
        gram = [jerk_gram_rows(part[3]) for part in spans]
        energy = np.array(
            [[sum((h * gram[i][r] * gram[j][r]).sum(axis=0) for r in range(3)) for j in range(3)] for i in range(3)]
        )
        self._arrays(problem, hull, energy, float(knot_times[-1] - knot_times[0]), bound)

    def _arrays(
        self, problem: PlanProblem, hull: list[np.ndarray], energy: np.ndarray, duration: float, bound: float
    ) -> None:
        # hull[kind] (3, N): every hull ordinate of that derivative, part by part, over its limit, so that the ratio
        # at scale s is max |row0 + s·row1 + s²·row2| / s^kind; energy (3, 3, K): M_ij per joint
        # the rest part's own feasible scale (closed form): where the search is centred
        rest = [np.max(np.abs(hull[kind][0]), initial=0.0) for kind in (1, 2, 3)]
        reference = feasible_time_scale(rest[0], rest[1], rest[2])
        self._reference = float(reference) if reference > 0 else 1.0
        self._rows = np.ascontiguousarray(np.concatenate(hull, axis=1))  # (3, N) every kind's, kind by kind
        self._ends = np.array(list(itertools.accumulate((rows.shape[1] for rows in hull), initial=0)))  # (5,)
        self._energy = energy
        self._duration = duration
        self._bound = bound
        self._jerk_weight = problem.jerk_weight

    def ratios(self, scale: float) -> dict[str, float]:
        """Largest hull |value| / limit per limit kind at time scale `scale` (position: from the range's centre
        over half the range, bounded joints only)."""
        return dict(zip(LIMIT_KINDS, self._ratio_table(np.array([scale]))[:, 0].tolist(), strict=True))

    def _ratio_table(self, scales: np.ndarray) -> np.ndarray:
        """`ratios` for many scales (G,) at once: (4, G), rows in LIMIT_KINDS order."""
        return _scaled_maxima(self._rows, self._ends, np.ascontiguousarray(scales, dtype=float))

    def objective(self, scale: float) -> float:
        """λ·J + (1 − λ)·T at time scale `scale`."""
        return float(self._objectives(np.array([scale]))[0])

    def _objectives(self, scales: np.ndarray) -> np.ndarray:
        """`objective` for many scales (G,) at once."""
        return _scaled_objectives(self._energy, self._duration, self._jerk_weight, np.ascontiguousarray(scales, float))

    def _keeps_limits(self, scale: float) -> bool:
        return bool(_keeps(self._rows, self._ends, self._bound, scale))

    def best_scale(self) -> float:
        """The scale with the least objective among those keeping every limit, found on a geometric grid and
        refined between its neighbours (the objective's minimum and the feasibility edge, each by rounds of
        `_SECTIONS` scales at once); when no scale keeps every limit, the one that exceeds them least. Compiled
        (`_best_scale`): every line-search trial with moving ends searches its scale."""
        return float(_best_scale(
            self._rows, self._ends, self._energy, self._duration, self._bound, self._jerk_weight,
            self._reference * _GRID,
        ))

    def nearest_feasible_scale(self, scale: float = 1.0) -> float | None:
        """The scale closest to `scale` (within ±1 %) that keeps every limit, None when there is none."""
        if self._keeps_limits(scale):
            return scale
        for other in (scale * 1.01, scale * 0.99):
            if self._keeps_limits(other):
                return float(_feasibility_edge(self._rows, self._ends, self._bound, other, scale))
        return None


@njit(cache=True)
def _scaled_objectives(energy: np.ndarray, duration: float, jerk_weight: float, scales: np.ndarray) -> np.ndarray:
    """λ·J + (1 − λ)·T at each scale s (G,): J = Σ_k sqrt(E_k(s) / (T·s)), E_k(s) = s^−5 Σ_ij s^(i+j) M_ij,k
    (energy (3, 3, K)), T·s the duration."""
    out = np.empty(scales.size)
    for g in range(scales.size):
        s = scales[g]
        scaled_duration = duration * s
        jerk = 0.0
        for k in range(energy.shape[2]):
            value = 0.0
            for i in range(3):
                for j in range(3):
                    value += s ** (i + j) * energy[i, j, k]
            jerk += np.sqrt(max(value * s**-5.0, 0.0) / scaled_duration)
        out[g] = jerk_weight * jerk + (1 - jerk_weight) * scaled_duration
    return out


@njit(cache=True)
def _scaled_excess(rows: np.ndarray, ends: np.ndarray, bound: float, scales: np.ndarray) -> np.ndarray:
    """The summed excess of the ratios over `bound` at each scale (G,): 0 where a scale keeps every limit."""
    table = _scaled_maxima(rows, ends, scales)
    out = np.zeros(scales.size)
    for kind in range(4):
        for g in range(scales.size):
            out[g] += max(table[kind, g] - bound, 0.0)
    return out


@njit(cache=True)
def _keeps(rows: np.ndarray, ends: np.ndarray, bound: float, scale: float) -> bool:
    """Whether every ratio at `scale` is at most `bound` (`_scaled_excess` is 0 there), stopping at the first row
    that breaks it."""
    for kind in range(4):
        power = scale**kind
        for i in range(ends[kind], ends[kind + 1]):  # divided as `_scaled_maxima` divides: the same verdict
            if abs(rows[0, i] + scale * (rows[1, i] + scale * rows[2, i])) / power > bound:
                return False
    return True


@njit(cache=True)
def _feasibility_edge(rows: np.ndarray, ends: np.ndarray, bound: float, inside: float, outside: float) -> float:
    """Between a scale that keeps every limit and one that does not: the edge, on the inside (to 17^-5 of the
    bracket, in log s)."""
    fractions = np.arange(1, _SECTIONS + 1) / (_SECTIONS + 1)
    for _ in range(_REFINE_ROUNDS):
        scales = inside * (outside / inside) ** fractions
        first_out = _SECTIONS
        for i in range(_SECTIONS):  # in order from the inside: the first scale that breaks a limit ends the round
            if not _keeps(rows, ends, bound, scales[i]):
                first_out = i
                break
        if first_out > 0:
            inside = scales[first_out - 1]
        if first_out < _SECTIONS:
            outside = scales[first_out]
    return inside


@njit(cache=True)
def _objective_minimum(energy: np.ndarray, duration: float, jerk_weight: float, low: float, high: float) -> float:
    """The objective's minimum over [low, high] (unimodal there, in log s), to (1/8)^5 of the bracket."""
    a, b = np.log(low), np.log(high)
    for _ in range(_REFINE_ROUNDS):
        points = np.linspace(a, b, _SECTIONS + 1)
        best = int(np.argmin(_scaled_objectives(energy, duration, jerk_weight, np.exp(points))))
        a, b = points[max(best - 1, 0)], points[min(best + 1, _SECTIONS)]
    return float(np.exp((a + b) / 2))


@njit(cache=True)
def _best_scale(
    rows: np.ndarray, ends: np.ndarray, energy: np.ndarray, duration: float, bound: float, jerk_weight: float,
    grid: np.ndarray,
) -> float:
    """`MovingEndsScaling.best_scale` on its arrays (`grid`: the scales tried first). The least excess comes first,
    so where a grid scale keeps every limit only which ones do matters (`_keeps`, which stops at the first row
    over its limit); the excess itself is summed only where none does."""
    objectives = _scaled_objectives(energy, duration, jerk_weight, grid)
    kept = np.array([_keeps(rows, ends, bound, scale) for scale in grid])
    feasible = bool(kept.any())
    excess = np.where(kept, 0.0, 1.0) if feasible else _scaled_excess(rows, ends, bound, grid)
    best = 0
    for i in range(1, grid.size):
        if (excess[i], objectives[i]) < (excess[best], objectives[best]):
            best = i
    candidates = [grid[best]]
    if feasible:
        for side in (best - 1, best + 1):
            if 0 <= side < grid.size and not kept[side]:
                candidates.append(_feasibility_edge(rows, ends, bound, grid[best], grid[side]))
        low, high = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
        candidates.append(_objective_minimum(energy, duration, jerk_weight, low, high))
    if not feasible:  # the grid's least-excess scale, the only candidate
        return candidates[0]
    scales = np.array(candidates)
    scored_objectives = _scaled_objectives(energy, duration, jerk_weight, scales)
    chosen = (np.inf, np.inf)
    for i in range(scales.size):
        if _keeps(rows, ends, bound, scales[i]) and (scored_objectives[i], scales[i]) < chosen:
            chosen = (scored_objectives[i], scales[i])
    return chosen[1]


@njit(cache=True)
def _scaled_maxima(rows: np.ndarray, ends: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(4, G): for each derivative kind (its rows between `ends[kind]` and `ends[kind + 1]`) and scale s (G,), the
    largest |rows[0] + s·rows[1] + s²·rows[2]| / s^kind (`MovingEndsScaling._ratio_table`, and the search's excess
    where no grid scale keeps every limit; elsewhere the search asks `_keeps`, which stops at the first row over)."""
    out = np.zeros((4, scales.size))
    for kind in range(4):
        for g in range(scales.size):
            s = scales[g]
            largest = 0.0
            for i in range(ends[kind], ends[kind + 1]):
                value = abs(rows[0, i] + s * (rows[1, i] + s * rows[2, i]))
                if value > largest:
                    largest = value
            out[kind, g] = largest / s**kind
    return out


@njit(cache=True)
def feasible_time_scale(velocity: float, acceleration: float, jerk: float) -> float:
    """The least uniform time scale s that brings a trajectory's largest velocity, acceleration and jerk, each as a
    ratio to its limit, to 1 (all intervals × s divide them by s, s², s³): max(v, √a, ∛j)."""
    return max(velocity, np.sqrt(acceleration), np.cbrt(jerk))


@njit(cache=True)
def best_time_scale(jerk: float, duration: float, jerk_weight: float) -> float:
    """The uniform time scale s minimising λ·J/s³ + (1 − λ)·T·s, ignoring the limits: (3λJ / ((1 − λ)T))^¼
    (0 when λ or J is 0). jerk J [rad/s³], duration T [s] of the unscaled trajectory. Compiled: the engine's
    kernel calls it too (`span_kernel.time_scaled_point`)."""
    if jerk_weight == 0.0 or jerk == 0.0:
        return 0.0
    return float((3 * jerk_weight * jerk / ((1 - jerk_weight) * duration)) ** 0.25)
