"""A response with samples is encoded a slice at a time (so the event loop is not held): byte for byte what
json.dumps gives."""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st
from trajplan.api.routes import encode_front, encode_in_slices

_ROWS = st.lists(st.lists(st.floats(allow_nan=False), min_size=1, max_size=3), max_size=40)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(allow_nan=False), max_size=40), _ROWS, _ROWS, st.integers(1, 7))
def test_sliced_encoding_is_json_dumps(t: list[float], position: list, jerk: list, rows_per_slice: int) -> None:
    result = {"status": "optimal", "knots": [0.0, 1.0], "samples": {"t": t, "position": position, "jerk": jerk}}
    encoded = encode_in_slices(result, rows_per_slice)
    assert encoded == json.dumps(result).encode()
    assert json.loads(encoded) == result


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.lists(st.floats(allow_nan=False), max_size=10), st.booleans()), min_size=1, max_size=4))
def test_a_front_is_encoded_as_json_dumps(plans: list[tuple[list[float], bool]]) -> None:
    result = {
        "plans": [{"duration": 1.0} | ({"samples": {"t": t}} if sampled else {}) for t, sampled in plans],
        "front": [{"jerk_weight": 0.5, "duration": 1.0, "jerk": 2.0}],
    }
    assert encode_front(result) == json.dumps(result).encode()
