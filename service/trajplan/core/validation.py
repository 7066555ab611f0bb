"""Checks of raw request values shared by the problem's parts."""

from __future__ import annotations

import numpy as np

from trajplan.errors import InvalidRequest


def finite_number(value: object, field: str) -> float:
    """`value` as a float; raises InvalidRequest naming `field` unless it is a finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidRequest(field, f"must be a number, got {type(value).__name__}")
    number = float(value)
    if not np.isfinite(number):
        raise InvalidRequest(field, f"must be finite, got {number}")
    return number
