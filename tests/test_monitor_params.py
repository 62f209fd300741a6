"""hrc monitor's list of parameter changes over real Zenoh sessions: a monitor that joins late still
shows the last changes the publishers' history caches hold, live ones follow without repeats, the
newest last and at most PARAM_CHANGES_SHOWN; a malformed record is counted, not shown; the table
names who, what, old, new and when."""

from __future__ import annotations

import time
from datetime import UTC, datetime

import zenoh
from rich.console import Console

from common.bus import declare_history_publisher
from common.history import LateJoiner
from common.messages import Keys, ParamChange, encode
from hrc.tools import monitor

T0 = 1_797_000_000_000_000_000


def change(i: int, service: str) -> ParamChange:
    return ParamChange(name="limits.speed" if service == "safety_walls" else "translation.b_d", old=float(i),
                       new=float(i + 1), stamp_ns=T0 + i * 1_000_000_000, blend_s=0.0, by="operator",
                       service=service)


def wait_for(cond: object, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():  # type: ignore[operator]
        time.sleep(0.05)


def test_a_late_monitor_shows_the_cached_and_the_live_changes(zenoh_hub: zenoh.Session,
                                                              zenoh_client: zenoh.Session, cell: str) -> None:
    keys = Keys(cell)
    sup = declare_history_publisher(zenoh_hub, keys.safety_param_change, rate_hz=1.0)
    ctl = declare_history_publisher(zenoh_hub, keys.param_change, rate_hz=1.0)
    for i in range(3):  # before the monitor exists
        sup.put(encode(change(i, "safety_walls")))
    view = monitor.CellView(keys)
    joiner = LateJoiner(zenoh_client, keys.param_change_all, view.on_param_change, 3.0).declare()
    try:
        wait_for(lambda: len(view.snapshot()["parameter_changes"]) == 3)
        assert [c["old"] for c in view.snapshot()["parameter_changes"]] == [0.0, 1.0, 2.0]
        for i in range(3, 12):  # live, from both services; then a malformed one
            (ctl if i % 2 else sup).put(encode(change(i, "controller" if i % 2 else "safety_walls")))
        zenoh_hub.put(keys.safety_param_change, b"\x93 not a change")
        wait_for(lambda: view.snapshot()["parameter_changes"][-1]["old"] == 11.0 and view.malformed == 1)
    finally:
        joiner.undeclare()
        sup.undeclare()
        ctl.undeclare()
    snap = view.snapshot()
    shown = snap["parameter_changes"]
    assert [c["old"] for c in shown] == [float(i) for i in range(12 - monitor.PARAM_CHANGES_SHOWN, 12)]
    assert {c["service"] for c in shown} == {"controller", "safety_walls"} and view.malformed == 1
    at = datetime.fromtimestamp(T0 // 10**9 + 11, UTC).isoformat(timespec="milliseconds")
    assert shown[-1]["at"] == at.replace("+00:00", "Z")
    console = Console(record=True, width=200)
    console.print(monitor.render(snap))
    text = console.export_text()
    assert "parameter changes (newest last)" in text
    assert all(w in text for w in ("safety_walls", "limits.speed", "translation.b_d", "operator"))
