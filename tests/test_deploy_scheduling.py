"""The scheduling a service actually got, in its health answer (compose hosts differ in what they
grant: the rtprio limit, SYS_NICE, a real-time budget)."""

from __future__ import annotations

import os
import re
import threading

from common.bus import HealthState
from common.messages import Health, decode, encode
from common.runner import scheduling_now

FORM = re.compile(r"^SCHED_(OTHER nice -?\d+|FIFO \d+|RR \d+|BATCH nice -?\d+|IDLE nice -?\d+)"
                  r"( \(SCHED_FIFO \d+ asked: not permitted\))?$")


def test_scheduling_names_the_policy_the_os_reports() -> None:
    got = scheduling_now()
    assert FORM.match(got), got
    fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
    assert got.startswith("SCHED_FIFO") == fifo


def test_a_fifo_priority_asked_for_and_not_granted_is_said() -> None:
    out: list[str] = []

    def in_a_thread() -> None:  # a thread of our own, left at its normal policy
        out.append(scheduling_now(asked=40))
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(12))
        except OSError:
            out.append("refused")
            return
        out.append(scheduling_now(asked=12))

    t = threading.Thread(target=in_a_thread)
    t.start()
    t.join()
    if os.sched_getscheduler(0) != os.SCHED_FIFO:
        assert out[0].endswith("(SCHED_FIFO 40 asked: not permitted)"), out
    assert out[1] == "refused" or out[1] == "SCHED_FIFO 12", out


def test_health_carries_scheduling_and_old_answers_still_decode() -> None:
    h = HealthState("robot_gw")
    h.scheduling = "SCHED_FIFO 40"
    back = decode(encode(h.snapshot()), Health)
    assert back.scheduling == "SCHED_FIFO 40"
    old = Health(service="robot_gw", seq=1, stamp_ns=1, uptime_s=0.0)  # a sender without the field
    assert decode(encode(old), Health).scheduling == ""
