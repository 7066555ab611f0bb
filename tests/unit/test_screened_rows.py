"""`span_kernel.screened_rows`, the compiled screen of a QP's rows, against the rule it implements written in
numpy: a hull row is held where it exists and is ≥ the threshold, has a nonzero multiplier or was added; an inner
knot's velocity or acceleration bound where it is ≥ the threshold or was added; rows in row-major order, each
bounded on the side its value lies."""

from __future__ import annotations

import numpy as np
import pytest
from trajplan.core import span_kernel as kernel

THRESHOLD = 0.5


def _numpy_screen(hull, knot_ratios, multipliers, extra_hull, extra_knots, row_exists):
    active = np.abs(hull) >= THRESHOLD
    knots = np.abs(knot_ratios) >= THRESHOLD
    if multipliers is not None:
        active |= np.abs(multipliers[:, :, kernel.HULL_ROWS]) > 0
    if extra_hull is not None:
        active |= extra_hull
        knots |= extra_knots
    active &= row_exists[None]
    knots[[0, -1]] = False
    s_idx, k_idx, r_idx = np.nonzero(active)
    sign = np.where(hull[s_idx, k_idx, r_idx] >= 0, 1.0, -1.0)
    return active, knots, s_idx, k_idx, r_idx, sign


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("with_multipliers", [False, True])
@pytest.mark.parametrize("with_extra", [False, True])
def test_the_compiled_screen_holds_the_rows_the_rule_names(seed: int, with_multipliers: bool, with_extra: bool):
    rng = np.random.default_rng(seed)
    n_spans, dof, n_hull = int(rng.integers(1, 30)), int(rng.integers(1, 8)), kernel.HULL_ROWS.size
    hull = rng.uniform(-1.2, 1.2, (n_spans, dof, n_hull))
    hull[rng.random(hull.shape) < 0.1] = 0.0  # rows the kernel leaves at 0 (absent, or held by the left span)
    knot_ratios = rng.uniform(-1.2, 1.2, (n_spans + 1, dof, 2))
    row_exists = rng.random((dof, n_hull)) < 0.8
    multipliers = None
    if with_multipliers:
        multipliers = np.where(rng.random((n_spans, dof, kernel.N_ROWS)) < 0.1, rng.normal(size=1), 0.0)
    extra_hull = rng.random(hull.shape) < 0.05 if with_extra else None
    extra_knots = rng.random(knot_ratios.shape) < 0.05 if with_extra else None

    got = kernel.screened_rows(
        hull, knot_ratios, np.zeros((0, 0, 0)) if multipliers is None else multipliers,
        np.zeros((0, 0, 0), dtype=bool) if extra_hull is None else extra_hull,
        np.zeros((0, 0, 0), dtype=bool) if extra_knots is None else extra_knots, row_exists, THRESHOLD,
    )
    want = _numpy_screen(hull, knot_ratios, multipliers, extra_hull, extra_knots, row_exists)
    for name, g, w in zip(("active", "knots", "s_idx", "k_idx", "r_idx", "sign"), got, want, strict=True):
        np.testing.assert_array_equal(g, w, err_msg=name)
    assert got[0].sum() > 0 and got[1][1:-1].sum() > 0  # the cases hold rows of both kinds
