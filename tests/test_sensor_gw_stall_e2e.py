"""sensor_gw after a link stall: the held burst of old-request records, the restart that reaches the
sensor late and the new request are told apart, publishing resumes and the counters are exact.

Real sensor_gw process, the ATI stand-in over real UDP on loopback (its stall is sim/ati.py's own
code: hold the link, release the burst, act on the held start request late), a real Zenoh session.
Ground truth comes from the stand-in (what it sent, per request, and what it held) and from the
kernel (datagrams dropped on the gateway's socket).
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from common.procs import udp_drops_towards
from core.units import NS_PER_S
from sim.ati import AtiStandIn, FaultPlan, constant
from tests.test_sensor_gw_e2e import Collector, health, sensor_gw_starter, wait_for

pytestmark = pytest.mark.slow

RATE_HZ = 1000.0
# The default silence timeout and retry (50 ms): the gateway asks for a new stream during the hold.
CONFIG = "health_window_s: 0.5\nsocket_rcvbuf_bytes: 4194304\n"
STALLS_MS = (100, 150, 200)  # the 80-200 ms, with room for a late silence check; the
# bench plays 80-200 ms
ACT_DELAY_S = 0.005
# Every record with a new ft_sequence is published (none skipped to a backlog any more, across
# stream restarts), so of the new request's records in the second after it began at least 95 % are,
# however late the gateway ran (the defect published none of them for 2 s; before batching, with a
# backlog skipped to the newest, it was 87 % against an independent sensor).
PUBLISHED_FLOOR = 0.95


@pytest.fixture
def gateway(tmp_path: Path, cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session
            ) -> Iterator[Callable[..., subprocess.Popen]]:
    """sensor_gw against a stand-in with this file's config; stopped by SIGTERM at the end."""
    with sensor_gw_starter(tmp_path, cell, zenoh_endpoint, zenoh_hub, CONFIG) as start:
        yield start


def test_stalls_resume_publishing_with_exact_counters(gateway, zenoh_hub, cell) -> None:
    with AtiStandIn(rate_hz=RATE_HZ, wrench_at=constant((5.0, 0.0, 20.0, 0.0, 0.0, 0.0)),
                    log_records=200_000) as ati:
        got = Collector(zenoh_hub, cell)
        proc = gateway(ati)
        wait_for(lambda: ati.sent["records"] > 1000, 20, "streaming")
        reports = []
        for ms in STALLS_MS:
            reports.append(ati.stall(ms / 1000, act_delay_s=ACT_DELAY_S))
            wait_for(lambda r=reports[-1]: r.done, 10, f"the {ms} ms stall to play out")
            time.sleep(1.2)  # the second after it, and a little more
        # Freeze the gateway's view: a last hold delivers nothing more, so its counters can be
        # compared with what the stand-in actually sent.
        final = ati.stall(60.0)
        time.sleep(1.0)  # what was in flight is read and counted
        h = health(zenoh_hub, cell)
        assert h is not None and proc.poll() is None
        delivered = ati.sent["records"]
        drops = udp_drops_towards(ati.rdt_port)
        requests = ati.sent_requests()
        sent = ati.sent_records()
        assert len(sent) == len(requests) < 200_000  # the whole run is in the log
        held_last = final.records_held
    c = h.counters
    assert not h.ok  # the link is held: silent, and health says so
    # The gateway asked for a new stream during the stalls (50 ms of silence in a 100-200 ms hold).
    assert any(r.commands_held for r in reports)
    assert drops is not None
    # Counters: every datagram the kernel did not drop reached the gateway, and nothing else.
    assert c["records"] == delivered - drops
    assert c["lost"] == drops  # lost = what did not arrive (0 unless the kernel dropped some)
    assert c["kernel_drops"] in (drops, -1)  # the gateway's own reading, refreshed every window
    assert (c["stale"], c["reordered"], c["duplicate"], c["superseded"], c["resyncs"]) == (0, 0, 0, 0, 0)
    old = sum(r.records_held + r.records_after for r in reports if r.commands_held) - drops
    # Silences outside the stalls (a stalled host), and stalls whose silence the gateway noticed
    # only after the release, make old-stream records the stand-in cannot see from its side
    # (those in flight when the gateway asked): bounded by one hold each. Otherwise: exact.
    extra = c["silences"] - len(reports) - 1 + sum(not r.commands_held for r in reports)
    if extra <= 0:
        assert c["old_stream"] == old
    else:
        assert abs(c["old_stream"] - old) <= extra * RATE_HZ * max(STALLS_MS) / 1000
    delivered_requests = {q for q in requests[:len(requests) - held_last]}
    assert c["runs"] == len(delivered_requests)  # one per request that delivered a record
    assert c["numbered"] == delivered
    assert c["malformed"] == 0
    # Publishing resumed after every stall, on the new request's records.
    wrenches = got.snapshot()
    by_request = dict(zip(((ft, seq) for seq, ft, *_ in sent), requests, strict=True))
    for r in reports:
        after = [w for w in wrenches if w.recv_ns >= r.release_ns]
        assert after, "nothing published after the stall"
        if not r.commands_held:
            continue  # the gateway noticed this silence only after the release: no new request here
        new_req = r.request_before + r.commands_held  # the last held start request acted upon
        new_sent = [(seq, ft, ns) for (seq, ft, *_rest, ns), q in zip(sent, requests, strict=True)
                    if q == new_req]
        assert new_sent and new_sent[0][0] == 1
        t0 = new_sent[0][2]
        second = {(ft, seq) for seq, ft, ns in new_sent if ns < t0 + NS_PER_S}
        published = {(w.ft_sequence, w.rdt_sequence) for w in wrenches} & second
        assert len(published) >= PUBLISHED_FLOOR * len(second), (len(published), len(second))
        assert all(by_request[k] == new_req for k in published)
    seqs = [w.ft_sequence for w in wrenches]
    assert seqs == sorted(seqs)  # never back in time, across every restart


def test_health_is_not_ok_while_far_fewer_records_are_published(gateway, zenoh_hub, cell) -> None:
    # Four records in five never reach the gateway: it publishes 20 % of what the sensor numbered.
    plan = FaultPlan(drop=frozenset(q for q in range(200, 40_000) if q % 5), every_request=True)
    with AtiStandIn(rate_hz=RATE_HZ, faults=plan) as ati:
        gateway(ati)
        wait_for(lambda: ati.sent["records"] > 2000, 20, "the lossy stretch")
        h = wait_for(lambda: (x := health(zenoh_hub, cell)) and x.counters.get("share_lows") and x, 10,
                     "health to report the low published share")
        assert not h.ok, h.counters
        assert h.counters["published_share_pct"] < 50 and "published" in h.last_error
        assert h.counters["lost"] > 1000
