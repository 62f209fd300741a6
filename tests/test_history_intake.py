"""The recorder's intake bounds its memory by what is not yet written: a LateJoiner's live samples
reach the bounded queue on Zenoh's own thread (no unbounded channel in front of it), and a queue
that is full drops, counted. Over real Zenoh sessions on loopback."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import zenoh

from common.history import LateJoiner
from services.recorder.shell import SAMPLE, Intake


def os_thread_name() -> str:
    """The calling thread's name as the OS has it (Zenoh's runtime threads: rx-0, net-0, ...)."""
    return Path(f"/proc/self/task/{threading.get_native_id()}/comm").read_text().strip()


def test_live_samples_land_in_the_bounded_queue_on_zenohs_thread(zenoh_hub: zenoh.Session,
                                                                 zenoh_client: zenoh.Session) -> None:
    intake = Intake(limit=100)
    threads: set[str] = set()

    def push(sample: zenoh.Sample) -> None:
        threads.add(os_thread_name())
        intake.on_sample(sample)

    joiner = LateJoiner(zenoh_client, "hist/intake/**", push).declare()
    try:
        time.sleep(0.5)  # the subscription reaches the hub
        pub = zenoh_hub.declare_publisher("hist/intake/x")
        for i in range(2000):  # far more than the queue holds, and no writer draining it
            pub.put(i.to_bytes(4, "little"))
        deadline = time.monotonic() + 20
        while len(intake.queue) + intake.drops < 2000 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        for e in joiner.entities:
            e.undeclare()  # type: ignore[attr-defined]
    assert len(intake.queue) == 100 and intake.drops == 1900, (len(intake.queue), intake.drops)
    assert all(kind == SAMPLE for *_, kind in intake.queue)
    # run inline by Zenoh's runtime (rx-N), not by a Python handler thread behind a channel
    assert threads and all(t.startswith(("rx-", "net-")) for t in threads), threads
