"""common.bus.LatencyWindow, the one latency statistic of every service, and HealthState's use of it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.bus import HealthState, LatencyWindow

latencies = st.lists(st.floats(min_value=0.0, max_value=1e4, allow_nan=False), max_size=300)


@given(latencies, st.integers(min_value=1, max_value=64))
def test_the_window_summarises_exactly_the_last_keep_values(values: list[float], keep: int) -> None:
    w = LatencyWindow(keep)
    for v in values:
        w.add(v)
    s = w.summary()
    last = values[-keep:]
    assert s["n"] == len(last)
    if not last:
        assert s == {"p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "n": 0.0}
        return
    assert s["max"] == max(last)
    p50, p99, p999 = np.percentile(np.asarray(last), (50, 99, 99.9))
    assert s["p50"] == pytest.approx(p50) and s["p99"] == pytest.approx(p99)
    assert s["p999"] == pytest.approx(p999)
    assert min(last) <= s["p50"] <= s["p99"] <= s["p999"] <= s["max"]


def test_clear_starts_a_new_window() -> None:
    w = LatencyWindow(8)
    for v in (5.0, 6.0, 7.0):
        w.add(v)
    w.clear()
    w.add(1.0)
    assert w.summary()["max"] == 1.0 and w.summary()["n"] == 1.0


def test_a_window_of_nothing_is_refused() -> None:
    with pytest.raises(ValueError):
        LatencyWindow(0)


def test_health_reports_windows_on_query_or_only_when_the_owner_summarises() -> None:
    h = HealthState("controller")
    w = h.window("compute", 10)
    assert h.window("compute", 99) is w  # one window per name
    assert "compute" not in h.snapshot().latency_ms  # nothing measured: not reported as zeros
    w.add(0.25)
    assert h.snapshot().latency_ms["compute"]["max"] == 0.25
    owner = HealthState("robot_gw")
    owner.summarise_on_query = False
    r = owner.window("reply", 10)
    r.add(1.5)
    assert "reply" not in owner.snapshot().latency_ms  # the cycle summarises in its idle slack
    owner.summarise()
    assert owner.snapshot().latency_ms["reply"]["p50"] == 1.5
