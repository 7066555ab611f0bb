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
        reference = max(rest[0], np.sqrt(rest[1]), np.cbrt(rest[2]))
        self._reference = float(reference) if reference > 0 else 1.0
        self._rows = np.ascontiguousarray(np.concatenate(hull, axis=1))  # (3, N) every kind's, kind by kind
        self._ends = np.cumsum([0] + [rows.shape[1] for rows in hull])  # (5,) where each kind's rows end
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
        powers = scales[:, None, None] ** np.add.outer(np.arange(3), np.arange(3))[None]  # (G, 3, 3)
        energy = np.maximum(np.einsum("gij,ijk->gk", powers, self._energy) * scales[:, None] ** -5.0, 0.0)
        duration = self._duration * scales
        jerk = np.sqrt(energy / duration[:, None]).sum(axis=1)
        return self._jerk_weight * jerk + (1 - self._jerk_weight) * duration

    def _excess(self, scales: np.ndarray) -> np.ndarray:
        """The summed excess of the ratios over the bound (G,): 0 where a scale keeps every limit."""
        return np.maximum(self._ratio_table(scales) - self._bound, 0.0).sum(axis=0)

    def _keys(self, scales: np.ndarray) -> list[tuple[float, float]]:
        """Order of preference: the least excess over the limits (summed over the kinds), then the objective."""
        return list(zip(self._excess(scales).tolist(), self._objectives(scales).tolist(), strict=True))

    def _keeps_limits(self, scale: float) -> bool:
        return bool(self._excess(np.array([scale]))[0] == 0.0)

    def best_scale(self) -> float:
        """The scale with the least objective among those keeping every limit, found on a geometric grid and
        refined between its neighbours (the objective's minimum and the feasibility edge, each by rounds of
        `_SECTIONS` scales at once); when no scale keeps every limit, the one that exceeds them least."""
        grid = self._reference * _GRID
        keys = self._keys(grid)
        best = min(range(len(grid)), key=keys.__getitem__)
        candidates = [float(grid[best])]
        feasible = keys[best][0] == 0.0
        if feasible:
            for side in (best - 1, best + 1):
                if 0 <= side < len(grid) and keys[side][0] != 0.0:
                    candidates.append(self._feasibility_edge(float(grid[best]), float(grid[side])))
            low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
            candidates.append(self._minimum(float(low), float(high)))
        scored = list(zip(self._keys(np.array(candidates)), candidates, strict=True))
        if feasible:
            scored = [item for item in scored if item[0][0] == 0.0]
        return min(scored)[1]

    def nearest_feasible_scale(self, scale: float = 1.0) -> float | None:
        """The scale closest to `scale` (within ±1 %) that keeps every limit, None when there is none."""
        if self._keeps_limits(scale):
            return scale
        for other in (scale * 1.01, scale * 0.99):
            if self._keeps_limits(other):
                return self._feasibility_edge(other, scale)
        return None

    def _feasibility_edge(self, inside: float, outside: float) -> float:
        """Between a scale that keeps every limit and one that does not: the edge, on the inside (to 17^-5 of
        the bracket, in log s)."""
        for _ in range(_REFINE_ROUNDS):
            scales = inside * (outside / inside) ** (np.arange(1, _SECTIONS + 1) / (_SECTIONS + 1))
            kept = self._excess(scales) == 0.0
            first_out = int(np.argmin(kept)) if not kept.all() else _SECTIONS
            inside = float(scales[first_out - 1]) if first_out > 0 else inside
            outside = float(scales[first_out]) if first_out < _SECTIONS else outside
        return inside

    def _minimum(self, low: float, high: float) -> float:
        """The objective's minimum over [low, high] (unimodal there, in log s), to (1/8)^5 of the bracket."""
        a, b = np.log(low), np.log(high)
        for _ in range(_REFINE_ROUNDS):
            points = np.linspace(a, b, _SECTIONS + 1)
            best = int(np.argmin(self._objectives(np.exp(points))))
            a, b = points[max(best - 1, 0)], points[min(best + 1, _SECTIONS)]
        return float(np.exp((a + b) / 2))


@njit(cache=True)
def _scaled_maxima(rows: np.ndarray, ends: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(4, G): for each derivative kind (its rows between `ends[kind]` and `ends[kind + 1]`) and scale s (G,), the
    largest |rows[0] + s·rows[1] + s²·rows[2]| / s^kind (`MovingEndsScaling._ratio_table`), compiled (the search
    calls it for every trial point of a line search)."""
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


def best_time_scale(jerk: float, duration: float, jerk_weight: float) -> float:
    """The uniform time scale s minimising λ·J/s³ + (1 − λ)·T·s, ignoring the limits: (3λJ / ((1 − λ)T))^¼
    (0 when λ or J is 0). jerk J [rad/s³], duration T [s] of the unscaled trajectory."""
    if jerk_weight == 0.0 or jerk == 0.0:
        return 0.0
    return float((3 * jerk_weight * jerk / ((1 - jerk_weight) * duration)) ** 0.25)
