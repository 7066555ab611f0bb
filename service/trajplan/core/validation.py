"""Checks of raw request values shared by the problem's parts."""

from __future__ import annotations

import numpy as np

from trajplan.errors import InvalidRequest


def finite_number(value: object, field: str) -> float:
    """`value` as a float; raises InvalidRequest naming `field` unless it is a finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidRequest(field, f"must be a number, got {type(value).__name__}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range
        raise InvalidRequest(field, "must be finite, got an integer beyond the float range") from None
    if not np.isfinite(number):
        raise InvalidRequest(field, f"must be finite, got {number}")
    return number
