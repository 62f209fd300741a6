"""The ATI stand-in speaks RDT as the ATI manuals say (docs/RDT.md), checked with hand-written structs."""

from __future__ import annotations

import socket
import struct
import time
import urllib.request
from collections.abc import Callable

import pytest

from sim.ati import AtiStandIn, FaultPlan, constant

REQ = ">HHI"
REC = ">IIIiiiiii"


def client(ati: AtiStandIn) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect(("127.0.0.1", ati.rdt_port))
    s.settimeout(1.0)
    return s


def ask(s: socket.socket, command: int, count: int = 0) -> None:
    s.send(struct.pack(REQ, 0x1234, command, count))


def records(s: socket.socket, n: int) -> list[list[tuple[int, ...]]]:
    out = []
    for _ in range(n):
        data = s.recv(4096)
        assert len(data) % 36 == 0
        out.append([struct.unpack_from(REC, data, i) for i in range(0, len(data), 36)])
    return out


@pytest.mark.parametrize("command", [0x0001, 0x0002])
def test_realtime_stream_honours_sample_count(command: int) -> None:
    with AtiStandIn(rate_hz=2000, wrench_at=constant((1.5, -2.0, 3.0, 0.25, -0.5, 0.125))) as ati:
        s = client(ati)
        ask(s, command, 5)
        got = records(s, 5)
        with pytest.raises(TimeoutError):
            s.settimeout(0.2)
            s.recv(4096)  # exactly sample_count records, then nothing
        assert [d[0][0] for d in got] == [1, 2, 3, 4, 5] and all(len(d) == 1 for d in got)
        assert got[0][0][3:] == (1_500_000, -2_000_000, 3_000_000, 250_000, -500_000, 125_000)
        fts = [d[0][1] for d in got]
        assert fts == sorted(fts) and len(set(fts)) == 5
        s.close()


def test_buffered_mode_packs_records_and_a_newer_command_overrides() -> None:
    with AtiStandIn(rate_hz=4000, buffer_size=10) as ati:
        s = client(ati)
        ask(s, 0x0003, 0)
        first = records(s, 3)
        assert [len(d) for d in first] == [10, 10, 10]
        assert [r[0] for d in first for r in d] == list(range(1, 31))
        ft_before = first[-1][-1][1]
        ask(s, 0x0002, 0)  # overrides: a new request, rdt_sequence from 1, ft_sequence keeps counting
        deadline = time.monotonic() + 2
        while True:
            (rec,) = [r for d in records(s, 1) for r in d][-1:]
            if rec[0] == 1 or time.monotonic() > deadline:
                break
        assert rec[0] == 1 and rec[1] > ft_before
        ask(s, 0x0000)
        time.sleep(0.1)
        assert not ati.streaming
        s.close()


def test_bias_and_latch_commands_do_not_stop_the_stream() -> None:
    with AtiStandIn(rate_hz=2000, wrench_at=constant((5.0, 0, 0, 0, 0, 0))) as ati:
        ati.latched = True
        s = client(ati)
        ask(s, 0x0002)
        (rec,), = records(s, 1)[-1:]
        assert rec[2] & (1 << 16) and rec[3] == 5_000_000
        ask(s, 0x0042)
        ask(s, 0x0041)
        time.sleep(0.05)
        tail = [r for d in records(s, 20) for r in d][-1]
        assert tail[3] == 0 and not tail[2] & (1 << 16)
        assert ati.sent["bias_commands"] == 1 and ati.sent["latch_resets"] == 1 and ati.streaming
        s.close()


def test_faults_are_injected_exactly_and_reported() -> None:
    plan = FaultPlan(drop=frozenset({2}), duplicate=frozenset({4}), reorder=frozenset({5}),
                     error=frozenset({7}), malformed=frozenset({8}), lose_starts=1)
    with AtiStandIn(rate_hz=2000, faults=plan) as ati:
        s = client(ati)
        ask(s, 0x0002, 10)
        with pytest.raises(TimeoutError):
            s.settimeout(0.2)
            s.recv(4096)  # the first start is "lost"
        ask(s, 0x0002, 10)
        s.settimeout(1.0)
        seen, lengths = [], []
        for _ in range(11):
            data = s.recv(4096)
            lengths.append(len(data))
            if len(data) == 36:
                seen.append(struct.unpack(REC, data))
        assert [r[0] for r in seen] == [1, 3, 4, 4, 6, 5, 7, 8, 9, 10]
        assert lengths.count(37) == 1
        assert [r[2] >> 31 for r in seen if r[0] == 7] == [1]
        assert dict(ati.injected) == {"lost_starts": 1, "dropped": 1, "duplicated": 1, "reordered": 1,
                                      "errors": 1, "malformed": 1}
        s.close()


def test_http_pages() -> None:
    with AtiStandIn(counts_per_force=4448, force_units="lbf", torque_units="lbf-in") as ati:
        url = f"http://127.0.0.1:{ati.http_port}"
        opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        api = opener.open(url + "/netftapi2.xml?index=0", timeout=2).read().decode()
        cal = opener.open(url + "/netftcalapi.xml", timeout=2).read().decode()
        assert "<cfgcpf>4448</cfgcpf>" in api and "<scfgfu>lbf</scfgfu>" in api
        assert "<scfgtu>lbf-in</scfgtu>" in api and "<calcpf>4448</calcpf>" in cal
        ati.http_status = 500
        with pytest.raises(urllib.error.HTTPError):
            opener.open(url + "/netftapi2.xml", timeout=2)


SO_TIMESTAMPNS = 35  # Linux (asm-generic/socket.h); not exported by Python's socket module
TIMESPEC = struct.Struct("@qq")


def stamped(s: socket.socket, until: Callable[[list[tuple[int, tuple[int, ...]]]], bool]
            ) -> list[tuple[int, tuple[int, ...]]]:
    """(kernel receive time_ns, record) for every record, read until ``until(got)``: the kernel's
    stamp, so that a test process scheduled late does not move the arrival."""
    got: list[tuple[int, tuple[int, ...]]] = []
    while not until(got):
        data, anc, _, _ = s.recvmsg(4096, socket.CMSG_SPACE(TIMESPEC.size))
        sec, nsec = next(TIMESPEC.unpack(d[:TIMESPEC.size]) for lvl, typ, d in anc
                         if lvl == socket.SOL_SOCKET and typ == SO_TIMESTAMPNS)
        for i in range(0, len(data), 36):
            got.append((sec * 1_000_000_000 + nsec, struct.unpack_from(REC, data, i)))
    return got


def test_stall_holds_records_and_commands_then_bursts_and_acts_late() -> None:
    """The stall the gateway must survive: nothing of the hold arrives before its end, then the
    held records in order, more of the old request, and only then the new request from
    rdt_sequence 1, ft_sequence going on. Arrivals are the kernel's stamps (no timing floors)."""
    with AtiStandIn(rate_hz=2000) as ati:
        s = client(ati)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        ask(s, 0x0002)
        records(s, 20)
        report = ati.stall(0.1, act_delay_s=0.02)
        ask(s, 0x0002)  # the restart request, held by the link
        got = stamped(s, lambda g: report.done and sum(r[0] == 1 for _, r in g) and
                      len(g) - next(i for i, (_, r) in enumerate(g) if r[0] == 1) >= 10)
        s.close()
    seqs = [r[0] for _, r in got]
    restart = seqs.index(1)  # first record of the new request
    old, new = got[:restart], got[restart:]
    assert report.commands_held == 1 and ati.injected["held_commands"] == 1
    assert ati.commands[-1] == (0x0002, 0) and ati.sent["stream_requests"] == 2
    assert report.records_held >= 1 and report.done
    assert [r[0] for _, r in old] == list(range(old[0][1][0], old[-1][1][0] + 1))  # in order, no gap
    # The last records_held + records_after of the old request came after the release; the ones
    # before them came before it (they were sent before the hold).
    tail = report.records_held + report.records_after
    assert len(old) >= tail
    assert all(ns >= report.release_ns for ns, _ in old[-tail:])
    assert all(ns < report.release_ns for ns, _ in old[:-tail])
    # The new request restarts rdt_sequence; ft_sequence goes on from the old one.
    assert [r[0] for _, r in new[:10]] == list(range(1, 11))
    assert new[0][1][1] > old[-1][1][1]
