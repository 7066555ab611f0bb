"""What a benchmark run records: its held-out cases and one row per method and case (`run` fills them,
`report` reads them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Case:
    """A held-out case: waypoints (I, K) [rad], its jerk weight λ and the tool motion it was sampled from."""

    waypoints: np.ndarray
    jerk_weight: float
    motion: str


@dataclass
class Row:
    """One method on one case (results.json; the contract's fields first)."""

    method: str
    waypoints: int
    case: int
    planning_ms: float
    objective: float
    duration: float
    jerk: float
    feasible: bool
    max_limit_ratio: dict[str, float]
    jerk_weight: float
    waypoint_deviation: float
    detail: str
