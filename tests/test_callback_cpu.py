"""The per-callback CPU account (common.bus.CallbackCpu) and the summary's cpu figures from it."""

from __future__ import annotations

import time

import pytest

from common.bus import HealthState
from common.messages import Health
from hrc.cell.summary import cpu_figures


def burn(ms: float) -> None:
    """Spend about ``ms`` of this thread's CPU (not sleep: a sleep costs no CPU)."""
    end = time.thread_time_ns() + int(ms * 1e6)
    while time.thread_time_ns() < end:
        pass


def test_a_callback_is_charged_its_cpu_not_its_sleep() -> None:
    h = HealthState("svc")
    busy = h.timed("busy", lambda _: burn(5.0))
    idle = h.timed("idle", lambda _: time.sleep(0.005))
    for _ in range(4):
        busy(None)
        idle(None)
    snap = h.snapshot()
    assert snap.calls == {"busy": 4, "idle": 4}
    assert 0.018 <= snap.cpu_s["busy"] <= 0.1
    assert snap.cpu_s["idle"] < 0.004  # four sleeps of 5 ms: asleep, not charged
    assert snap.cpu_s["process"] >= snap.cpu_s["busy"]


def test_a_raising_callback_is_still_counted_and_still_raises() -> None:
    h = HealthState("svc")

    def bad(_: object) -> None:
        raise ValueError("boom")

    timed = h.timed("bad", bad)
    with pytest.raises(ValueError, match="boom"):
        timed(None)
    assert h.snapshot().calls["bad"] == 1


def answer(uptime: float, cpu: dict[str, float], calls: dict[str, int]) -> Health:
    return Health(service="controller", seq=1, stamp_ns=1, uptime_s=uptime, cpu_s=cpu, calls=calls)


def test_the_summary_takes_the_window_between_rsi_on_and_the_end() -> None:
    base = {"controller": answer(5.0, {"process": 1.0, "on_state": 0.2}, {"on_state": 100})}
    end = {"controller": answer(15.0, {"process": 2.5, "on_state": 0.7}, {"on_state": 2600})}
    fig = cpu_figures(end, base, {})["controller"]
    assert fig["cores"] == pytest.approx(0.15)
    assert fig["callbacks"]["on_state"] == {"cores": pytest.approx(0.05), "calls": 2500,
                                            "us_per_call": pytest.approx(200.0)}


def test_a_restarted_or_silent_service_is_not_measured() -> None:
    base = {"controller": answer(5.0, {"process": 1.0}, {})}
    end = {"controller": answer(15.0, {"process": 2.5}, {})}
    assert cpu_figures(end, base, {"controller": 1}) == {}  # its counters started again
    assert cpu_figures(end, {}, {}) == {}  # no answer at RSI_ON
    old = {"controller": Health(service="controller", seq=1, stamp_ns=1, uptime_s=15.0)}
    assert cpu_figures(old, base, {}) == {}  # a sender without the field
