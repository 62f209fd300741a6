"""The real robot_gw process under hostile datagrams over real UDP on loopback (issue 8).

Mutated real packets (declarations and encodings, BOMs, entities, deep nesting, huge, negative and
20-digit IPOCs, non-UTF-8 bytes, truncation; sim/rsi_fuzz.py) interleaved with a valid 4 ms stream:
the process lives, every valid packet is answered, every answer is a reply the controller accepts.
No timing floor: a reply counts whenever it arrives (timing figures are in bench/RESULTS.md).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest
import zenoh

from common.procs import udp_drops_at
from services.robot_gw.intake import KINDS
from sim.kuka import correction_of, read_sen, write_rob
from sim.rsi_fuzz import run_stream
from tests.test_robot_gw_e2e import Gateway

POSE = (1200.0, 0.0, 1500.0, 0.0, 90.0, 0.0)


@pytest.fixture
def gateway(cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session) -> Iterator[Gateway]:
    with Gateway.running(cell, zenoh_endpoint, zenoh_hub) as gw:  # alive to the end, a clean exit
        yield gw


@pytest.fixture
def robot() -> Iterator[socket.socket]:
    """The robot's end of RSI: a UDP socket on loopback that waits up to 1 s for each reply."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(1.0)
        yield sock


def exchange(sock: socket.socket, port: int, data: bytes) -> bytes | None:
    """Send one datagram to the gateway; its reply, or None if none came within 1 s."""
    sock.sendto(data, ("127.0.0.1", port))
    try:
        return sock.recv(65536)
    except TimeoutError:
        return None


@pytest.mark.slow
def test_a_declared_encoding_it_cannot_use_is_answered_with_a_hold_and_the_cycle_goes_on(
        gateway: Gateway, robot: socket.socket, zenoh_hub: zenoh.Session, cell: str) -> None:
    for i in range(3):
        reply = exchange(robot, gateway.port, write_rob(1000 + 4 * i, POSE))
        assert reply is not None and read_sen(reply).ipoc == str(1000 + 4 * i)
    for n, name in enumerate(("bogus", "rot13", "hex", "zlib")):
        ipoc = 1012 + 4 * n
        bad = f"<?xml version='1.0' encoding='{name}'?>".encode() + write_rob(ipoc, POSE)
        reply = exchange(robot, gateway.port, bad)
        assert reply is not None, f"no answer to encoding={name!r}"
        r = read_sen(reply)
        assert r.ipoc == str(ipoc) and correction_of(r, "RKorr") == (0.0,) * 6  # a hold, this IPOC
    reply = exchange(robot, gateway.port, write_rob(1028, POSE))
    assert reply is not None and read_sen(reply).ipoc == "1028"
    assert gateway.proc.poll() is None
    c = gateway.health(zenoh_hub, cell).counters
    assert c["malformed"] == 4 and c["malformed_encoding"] == 4 and c["malformed_replied"] == 4
    assert c["replies"] == 8 and c["cycle_errors"] == 0 and c["malformed_internal"] == 0


@pytest.mark.slow
def test_fuzzed_datagrams_in_a_valid_4ms_stream_never_stop_the_gateway(
        gateway: Gateway, zenoh_hub: zenoh.Session, cell: str) -> None:
    drops_before = udp_drops_at(gateway.port) or 0
    rep = run_stream(("127.0.0.1", gateway.port), n_fuzz=4000, per_cycle=4, seed=8)
    drops = (udp_drops_at(gateway.port) or 0) - drops_before
    assert gateway.proc.poll() is None, "robot_gw died"
    h = gateway.health(zenoh_hub, cell)
    c = h.counters
    print(f"valid {rep.valid_sent} answered {rep.valid_answered}; fuzz {rep.fuzz_sent}, answered "
          f"{rep.fuzz_replies}; kernel drops {drops}; mutations {rep.used}\ncounters {c}")
    assert rep.bad_replies == 0, rep.bad_examples  # every answer is one the controller accepts
    assert rep.nonzero_fuzz_replies == 0  # no supervisor: nothing but holds
    # Every valid packet is answered; the only excuses are a datagram the kernel dropped before
    # robot_gw could read it (its receive buffer full while the machine stalled), a reply dropped at
    # this test's own socket while the test process was descheduled, and a valid packet that had a
    # newer valid one queued behind it when robot_gw read the socket (past its deadline: not
    # answered, counted stale_dropped), each counted apart.
    excused = drops + rep.client_drops + c["stale_dropped"]
    assert len(rep.unanswered) <= excused, (
        f"unanswered {rep.unanswered[:20]}, kernel drops {drops}, stale {c['stale_dropped']}")
    if excused:
        print(f"NOTE: the kernel dropped {drops} datagrams at robot_gw's socket, {rep.client_drops} at ours")
    assert c["cycle_errors"] == 0 and c["malformed_internal"] == 0
    assert c["packets"] == rep.valid_sent + rep.fuzz_sent - drops
    assert c["malformed"] > rep.fuzz_sent // 2  # most mutations are refused ...
    assert rep.fuzz_replies >= c["malformed_replied"] > 0  # ... some still answered with a hold
    assert sum(c[f"malformed_{k}"] for k in KINDS) == c["malformed"]
    assert c["ipoc_gap_max_cycles"] >= 0 and c["foreign"] == 0


@pytest.mark.slow
def test_once_locked_to_the_first_valid_sender_other_sources_are_dropped_and_counted(
        gateway: Gateway, robot: socket.socket, zenoh_hub: zenoh.Session, cell: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.2", 0))  # Linux routes all of 127/8 to loopback
        other.settimeout(1.0)
        assert exchange(robot, gateway.port, write_rob(4000, POSE)) is not None
        assert exchange(other, gateway.port, write_rob(4004, POSE)) is None  # a second sender's pose
        assert exchange(robot, gateway.port, write_rob(4008, POSE)) is not None
    c = gateway.health(zenoh_hub, cell).counters
    assert c["foreign"] == 1 and c["robot_source_locked"] == 1 and c["packets"] == 2
    assert "127.0.0.2" in gateway.health(zenoh_hub, cell).last_error


@pytest.mark.slow
def test_a_far_future_ipoc_is_one_gap_event_with_its_size_reported_apart(
        gateway: Gateway, robot: socket.socket, zenoh_hub: zenoh.Session, cell: str) -> None:
    for ipoc in (1000, 1004, 1012, 375_000_000_000, 1016, 1020):
        assert exchange(robot, gateway.port, write_rob(ipoc, POSE)) is not None
    time.sleep(0.1)
    c = gateway.health(zenoh_hub, cell).counters
    assert c["ipoc_gaps"] == 2 and c["ipoc_missed_cycles"] == 1 and c["ipoc_jumps"] == 1
    assert c["ipoc_gap_max_cycles"] == -(-(375_000_000_000 - 1012) // 4) - 1
    assert c["ipoc_backwards"] == 1
