"""core.vectors.all_finite, the per-cycle finiteness test of the supervisor, the horizon and the walls."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from core.vectors import all_finite

ANY = st.floats(allow_nan=True, allow_infinity=True, width=64)
CELL_SIZED = st.floats(-1e300, 1e300)  # far beyond any pose, step or force; sums of six cannot overflow


@given(st.lists(ANY, max_size=12))
def test_a_nan_or_an_infinity_anywhere_is_never_finite(values: list[float]) -> None:
    if not all(math.isfinite(v) for v in values):
        assert not all_finite(values)


@given(st.lists(CELL_SIZED, max_size=12))
def test_values_of_any_cell_size_are_finite(values: list[float]) -> None:
    assert all_finite(values)


def test_an_overflowing_sum_errs_toward_refusing() -> None:
    assert not all_finite((1.7e308, 1.7e308))  # each finite; read as not finite, never the reverse
    assert not all_finite((1.0, math.inf, -math.inf))  # inf - inf is NaN: still caught
