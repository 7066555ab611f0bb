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

import numpy as np

from trajplan.core.feasibility import LIMIT_KINDS
from trajplan.core.problem import PlanProblem
from trajplan.core.spline import hull_ordinates, interpolate_parts, jerk_gram_rows, spline_spans

_GRID = 2.0 ** np.linspace(-8.0, 8.0, 33)  # scales tried around the rest part's own feasible scale
_REFINE_STEPS = 20  # each narrows the bracket by ≥ 0.618 (0.618^20 ≈ 7e-5 of a √2 step)
_CHUNK = 8  # grid scales evaluated together (bounds the memory of long paths)


class MovingEndsScaling:
    """The limit ratios and objective of the trajectory through `knot_positions` (S + 1, K) [rad] at
    `knot_times` (S + 1,) [s] × s, with `problem`'s end states, as functions of the scale s. A scale keeps the
    limits when every ratio is at most `bound`."""

    def __init__(
        self, problem: PlanProblem, knot_times: np.ndarray, knot_positions: np.ndarray, bound: float = 1.0
    ) -> None:
        self._bound = bound
        parts = interpolate_parts(knot_times, knot_positions, problem.states)
        spans = [spline_spans(part, knot_times) for part in parts]
        # hull[kind][i]: part i's hull ordinates of derivative `kind`, (n, S, K)
        hulls = [hull_ordinates(*part) for part in spans]
        self._hull = [[np.stack(hulls[i][kind]) for i in range(3)] for kind in range(4)]
        h = np.diff(knot_times)[:, None]
        rows = [jerk_gram_rows(part[3]) for part in spans]
        self._energy = np.array(
            [[sum((h * rows[i][r] * rows[j][r]).sum(axis=0) for r in range(3)) for j in range(3)] for i in range(3)]
        )  # (3, 3, K): M_ij per joint
        self._duration = float(knot_times[-1] - knot_times[0])
        limits = problem.limits
        bounded = limits.bounded
        lower = np.where(bounded, limits.position_lower, -1.0)
        upper = np.where(bounded, limits.position_upper, 1.0)
        self._centre = np.where(bounded, (upper + lower) / 2, 0.0)
        half = np.where(bounded, (upper - lower) / 2, np.inf)
        self._inverse = [1 / half, 1 / limits.velocity, 1 / limits.acceleration, 1 / limits.jerk]
        self._jerk_weight = problem.jerk_weight

    def ratios(self, scale: float) -> dict[str, float]:
        """Largest hull |value| / limit per limit kind at time scale `scale` (position: from the range's centre
        over half the range, bounded joints only)."""
        return dict(zip(LIMIT_KINDS, self._ratio_table(np.array([scale]))[:, 0].tolist(), strict=True))

    def _ratio_table(self, scales: np.ndarray) -> np.ndarray:
        """`ratios` for many scales (G,) at once: (4, G), rows in LIMIT_KINDS order."""
        table = np.empty((4, scales.size))
        for kind in range(4):
            powers = scales[:, None, None, None] ** (np.arange(3) - kind)[None, :, None, None]  # (G, 3, 1, 1)
            for g in range(0, scales.size, _CHUNK):
                values = sum(powers[g : g + _CHUNK, i, None] * self._hull[kind][i] for i in range(3))
                if kind == 0:
                    values = values - self._centre
                table[kind, g : g + _CHUNK] = (np.abs(values) * self._inverse[kind]).reshape(values.shape[0], -1).max(1)
        return table

    def objective(self, scale: float) -> float:
        """λ·J + (1 − λ)·T at time scale `scale`."""
        powers = scale ** np.add.outer(np.arange(3), np.arange(3))[:, :, None]
        energy = np.maximum((powers * self._energy).sum(axis=(0, 1)) * scale**-5, 0.0)
        duration = self._duration * scale
        jerk = float(np.sqrt(energy / duration).sum())
        return self._jerk_weight * jerk + (1 - self._jerk_weight) * duration

    def _key(self, scale: float) -> tuple[float, float]:
        """Order of preference: the least excess over the limits (summed over the kinds), then the objective."""
        return self._keys(np.array([scale]))[0]

    def _keys(self, scales: np.ndarray) -> list[tuple[float, float]]:
        excess = np.maximum(self._ratio_table(scales) - self._bound, 0.0).sum(axis=0)
        return [(float(e), self.objective(float(s))) for e, s in zip(excess, scales, strict=True)]

    def _keeps_limits(self, scale: float) -> bool:
        return self._key(scale)[0] == 0.0

    def best_scale(self) -> float:
        """The scale with the least objective among those keeping every limit, found on a geometric grid and
        refined between its neighbours (golden section on the objective, bisection on the feasibility edge);
        when no scale keeps every limit, the one that exceeds them least."""
        reference = self._reference_scale()
        grid = reference * _GRID
        keys = self._keys(grid)
        best = min(range(len(grid)), key=keys.__getitem__)
        candidates = [float(grid[best])]
        feasible = keys[best][0] == 0.0
        if feasible:
            for side in (best - 1, best + 1):
                if 0 <= side < len(grid) and keys[side][0] != 0.0:
                    candidates.append(self._feasibility_edge(float(grid[best]), float(grid[side])))
            low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
            candidates.append(self._golden(float(low), float(high)))
        scored = [(self._key(s), s) for s in candidates]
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

    def _reference_scale(self) -> float:
        """The rest part's own feasible scale (closed form): where the search is centred."""
        parts = [np.max(np.abs(self._hull[kind][0]) * self._inverse[kind], initial=0.0) for kind in (1, 2, 3)]
        reference = max(parts[0], np.sqrt(parts[1]), np.cbrt(parts[2]))
        return float(reference) if reference > 0 else 1.0

    def _feasibility_edge(self, inside: float, outside: float) -> float:
        """Bisection between a scale that keeps every limit and one that does not: the edge, on the inside."""
        for _ in range(_REFINE_STEPS):
            middle = np.sqrt(inside * outside)
            if self._keeps_limits(middle):
                inside = middle
            else:
                outside = middle
        return float(inside)

    def _golden(self, low: float, high: float) -> float:
        """Golden-section search of the objective over [low, high] (in log s)."""
        ratio = (np.sqrt(5.0) - 1) / 2
        a, b = np.log(low), np.log(high)
        for _ in range(_REFINE_STEPS):
            c, d = b - ratio * (b - a), a + ratio * (b - a)
            if self.objective(float(np.exp(c))) <= self.objective(float(np.exp(d))):
                b = d
            else:
                a = c
        return float(np.exp((a + b) / 2))
