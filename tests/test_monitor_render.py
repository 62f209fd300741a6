"""hrc monitor's screen: the cell's units (mm/s, deg/s) while its JSON keeps SI as sent."""

from __future__ import annotations

import io

from rich.console import Console

from core.vectors import AXES
from hrc.tools.monitor import render


def snapshot(**over: object) -> dict:
    snap = {
        "cell": "cell1", "alive": {"controller": True}, "health": {}, "rates_hz": {"robot/state": 250.0},
        "intention": dict.fromkeys(AXES, "acceleration"),
        "velocity": {"x": 0.1234, "y": 0.0, "z": -0.002, "rx": 0.0, "ry": 0.0, "rz": 0.01745329},
        "safety": None, "e2e_latency_ms": {"n": 0}, "arrival_age_ms": {"n": 0}, "messages": 10,
        "arrival_age_left_out": 0,
    }
    snap.update(over)
    return snap


def text(snap: dict) -> str:
    buf = io.StringIO()
    Console(file=buf, width=200).print(render(snap))
    return buf.getvalue()


def test_velocities_are_shown_in_mm_per_s_and_deg_per_s() -> None:
    out = text(snapshot())
    assert "velocity (mm/s, deg/s)" in out
    assert "+123.4" in out and "-2.0" in out and "+1.0" in out  # 0.1234 m/s, -2 mm/s, 1 deg/s


def test_approvals_with_old_stamps_are_said_to_be_left_out() -> None:
    out = text(snapshot(arrival_age_left_out=42))
    assert "42 approvals stamped over 10 s from their arrival left out" in " ".join(out.split())


def test_a_topics_rate_counts_only_the_arrivals_of_the_last_window_and_forgets_a_quiet_topic() -> None:
    import time

    from common.messages import Keys
    from hrc.tools.monitor import RATE_WINDOW_S, CellView

    view = CellView(Keys("cell1"))
    now = time.monotonic()
    for i in range(500):  # 250 Hz for 2 s, then 100 stamps from before the window
        view._arrived("robot/state", now - RATE_WINDOW_S + i * 0.004)
    old = now - 10.0
    for i in range(100):
        view._arrived("ft/wrench", old + i * 0.004)
    rates = view.snapshot()["rates_hz"]
    assert 248.0 <= rates["robot/state"] <= 250.0
    assert rates["ft/wrench"] == 0.0  # went quiet 9.6 s ago: nothing within the window
    assert len(view.arrivals["ft/wrench"]) == 0
