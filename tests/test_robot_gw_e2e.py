"""robot_gw as a real process against the KUKA stand-in (a real process too), over loopback UDP and Zenoh.

The test plays the supervisor: a liveliness token alive/safety_walls, a SafetyStatus heartbeat at
50 Hz, and ApprovedCommands answering each RobotState. The stand-in's report (its own pose
integration) says whether the robot moved.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common.bus import query_one
from common.messages import ApprovedCommand, Health, Keys, RobotState, SafetyStatus, decode, encode
from common.procs import free_port
from tests import procs

DELTA = (0.00002, 0.0, 0.0, 0.0, 0.0, math.radians(0.001))  # 0.02 mm in x, 0.001 deg about z per cycle
DELTA_RSI_X_MM = 0.02
DELTA_RSI_A_DEG = 0.001
EPOCH = 1_700_000_000_000_000_000
STARTUP_TIMEOUT_S = 60.0  # how long robot_gw may take to declare its token (not a timing claim)
HORIZON = 2  # steps after its own IPOC that each answer approves, as safety_walls does


def wait_token(session: zenoh.Session, key: str, timeout: float = 60.0) -> None:
    """Block until a liveliness token on ``key`` is visible (a loaded machine imports slowly)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for reply in session.liveliness().get(key, timeout=0.5):
            if reply.ok is not None:
                return
        time.sleep(0.1)
    raise AssertionError(f"no liveliness token {key} within {timeout} s")


class Gateway:
    """robot_gw started as ``python -m services.robot_gw``."""

    def __init__(self, cell: str, endpoint: str, hub: zenoh.Session, *extra: str) -> None:
        self.port = free_port(socket.SOCK_DGRAM)
        self.proc = procs.start("services.robot_gw", "--cell", cell, "--connect", endpoint,
                                "--rsi-bind", f"127.0.0.1:{self.port}", *extra)
        try:  # start-up only: importing numpy and zenoh alone took 8 s at load 21 on this machine
            wait_token(hub, Keys(cell).alive("robot_gw"), timeout=STARTUP_TIMEOUT_S)
        except AssertionError:
            self.proc.kill()
            print(self.proc.communicate()[1])
            raise
        time.sleep(0.3)  # let the gateway's subscriptions reach the hub

    def health(self, hub: zenoh.Session, cell: str) -> Health:
        data = query_one(hub, Keys(cell).health("robot_gw"), timeout=3.0)
        assert data is not None, "robot_gw did not answer its health query"
        return decode(data, Health)

    def stop(self) -> tuple[int, str, str]:
        return procs.stop(self.proc)

    @classmethod
    @contextlib.contextmanager
    def running(cls, cell: str, endpoint: str, hub: zenoh.Session) -> Iterator[Gateway]:
        """robot_gw for one test; it must be alive to the end and exit cleanly on SIGTERM."""
        gw = cls(cell, endpoint, hub)
        try:
            yield gw
        finally:
            code, _out, err = gw.stop()
            assert code == 0, err[-3000:]


class FakeSupervisor:
    """Plays safety_walls: token, heartbeat, and one ApprovedCommand per RobotState (per ``mode``)."""

    def __init__(self, session: zenoh.Session, cell: str, mode: str = "answer", *, token: bool = True,
                 heartbeat: bool = True, latched: bool = False, delta: tuple = DELTA) -> None:
        self.keys = Keys(cell)
        self.mode = mode
        self.delta = delta
        self.latched = latched
        self.seq = 0
        self.sent = 0
        self.states = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()  # a callback's put and close()'s undeclare never overlap
        self.token = session.liveliness().declare_token(self.keys.alive("safety_walls")) if token else None
        self.cmd_pub = session.declare_publisher(self.keys.approved, express=True,
                                                 priority=zenoh.Priority.REAL_TIME)
        self.status_pub = session.declare_publisher(self.keys.safety_status)
        self.hb = threading.Thread(target=self._heartbeat, daemon=True) if heartbeat else None
        if self.hb:
            self.hb.start()
        self.sub = session.declare_subscriber(
            self.keys.robot_state, zenoh.handlers.Callback(self._on_state, indirect=False))

    def _heartbeat(self) -> None:
        n = 0
        while not self._stop.wait(0.02):
            n += 1
            self.status_pub.put(encode(SafetyStatus(seq=n, stamp_ns=time.time_ns(), ok=not self.latched,
                                                    latched=self.latched, epoch=EPOCH)))

    def _on_state(self, sample: zenoh.Sample) -> None:
        with self._lock:
            if not self._stop.is_set():
                self._answer(sample)

    def _answer(self, sample: zenoh.Sample) -> None:
        st = decode(sample.payload.to_bytes(), RobotState)
        self.states += 1
        mode = self.mode
        ipoc = st.ipoc
        if mode == "answer":
            self.seq += 1
            seq = self.seq
        elif mode == "stale":
            self.seq += 1
            seq, ipoc = self.seq, st.ipoc - 10 * 4
        elif mode == "duplicate":
            seq = 1  # the same (epoch, seq) again and again: only the first may move the robot
        elif mode == "replay":
            seq = max(1, 1000 - self.states)  # an older seq every cycle after the first
        else:
            raise ValueError(mode)
        # a late answer is still covered (and a late copy is still judged a copy, not stale)
        plan = (self.delta,) * HORIZON if mode in ("answer", "duplicate", "replay") else ()
        self.cmd_pub.put(encode(ApprovedCommand(seq=seq, stamp_ns=time.time_ns(), ipoc=ipoc,
                                                delta=self.delta, epoch=EPOCH, command_seq=seq, plan=plan,
                                                last_ipoc=ipoc + 4 * len(plan))))
        self.sent += 1

    def close(self) -> None:
        with self._lock:
            self._stop.set()
        if self.hb:
            self.hb.join()
        for e in (self.sub, self.cmd_pub, self.status_pub, self.token):
            if e is not None:
                e.undeclare()


def run_robot(port: int, tmp: Path, duration: float, *extra: str) -> tuple[int, dict, str]:
    """The stand-in for ``duration`` s; returns (exit code, report, stdout), after the gateway settled."""
    report = tmp / f"kuka-{time.monotonic_ns()}.json"
    res = procs.run("sim.kuka", "--gateway", f"127.0.0.1:{port}", "--duration", str(duration),
                    "--poscorr-mm", "500", "--poscorr-deg", "90", "--report", str(report), *extra,
                    timeout=duration + 60)
    time.sleep(0.3)  # the gateway refreshes its latency figures in idle slack
    return res.returncode, json.loads(report.read_text()), res.stdout + res.stderr


def run_robot_with(sup: FakeSupervisor, port: int, tmp: Path, duration: float,
                   *extra: str) -> tuple[int, dict, str]:
    """``run_robot`` while ``sup`` answers (its subscriptions settle first; it is closed after)."""
    time.sleep(0.3)
    try:
        return run_robot(port, tmp, duration, *extra)
    finally:
        sup.close()


@pytest.fixture
def gateway(cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session) -> Iterator[Gateway]:
    with Gateway.running(cell, zenoh_endpoint, zenoh_hub) as gw:
        yield gw


# A functional test asserts its function (no motion, at most once, the robot's Sen Type); the cycle
# only has to have run. Late replies are scheduling on this shared 2-core machine, not the function
# under test: they are printed, never asserted (timing goals: bench/bench_robot_gw.py, RESULTS.md).
# The floor: a quarter of the cycles the run asks for, which a loaded machine always meets, and
# no RSI timeout (100 late replies in a row, 0.4 s without an answer, is a gateway that stopped).
MIN_CYCLE_FRACTION = 0.25
MIN_APPLIED_FRACTION = 0.1
CYCLE_S = 0.004


def assert_cycle_ran(rc: int, rep: dict, out: str, duration: float) -> None:
    assert rc == 0, out
    assert not rep["timed_out"] and rep["stopped_reason"] == "duration", out
    assert rep["cycles"] >= MIN_CYCLE_FRACTION * duration / CYCLE_S, out
    if rep["late"]:
        print(f"NOTE: {rep['late']} late cycle(s) {rep['late_cycles']} of {rep['cycles']} "
              f"(max {rep['max_consecutive_late']} in a row)")


@pytest.mark.slow
def test_commands_flow_for_10s_at_4ms_and_the_robot_moves_as_commanded(
        gateway: Gateway, zenoh_hub: zenoh.Session, cell: str, tmp_path: Path) -> None:
    sup = FakeSupervisor(zenoh_hub, cell, "answer")
    rc, rep, out = run_robot_with(sup, gateway.port, tmp_path, 10.0, "--vary", "--field-extras")
    h = gateway.health(zenoh_hub, cell)
    out += f"\nrobot_gw latency_ms {h.latency_ms}\nrobot_gw counters {h.counters}"
    print(out)
    assert_cycle_ran(rc, rep, out, 10.0)
    # every cycle an approval covered (its own IPOC, or a later one of its horizon when the next was
    # late) reached the robot once, unless its reply arrived after the deadline (a late arrival, or
    # after the next packet: a stale reply; the robot ignores both, as a real KUKA would)
    applied = h.counters["cycles_applied"] + h.counters["cycles_continued"]
    moved = rep["nonzero_corrections"]
    assert applied - rep["late_arrivals"] - rep["stale_replies"] <= moved <= applied
    # Commands must flow at all for the test to mean anything; how many arrive within the wait
    # budget is timing (this test's supervisor is a Python thread on a shared machine), so the floor
    # is one a loaded 2-core machine always meets (one saw 49 % at load 11); figures in RESULTS.md.
    assert applied >= MIN_APPLIED_FRACTION * rep["cycles"], f"{applied} of {rep['cycles']} had their command"
    assert h.counters["commands_applied"] <= h.counters["commands_received"]
    # the on-time figure counts only approvals computed for the reply's own IPOC
    same = h.counters["applied_same_ipoc"]
    assert MIN_APPLIED_FRACTION * rep["cycles"] <= same == h.counters["cycles_applied"]
    # The robot moved by exactly what was applied: x in mm, A (about z) in degrees.
    assert rep["total_correction"][0] == pytest.approx(moved * DELTA_RSI_X_MM, rel=1e-9, abs=1e-6)
    assert rep["total_correction"][3] == pytest.approx(moved * DELTA_RSI_A_DEG, rel=1e-9, abs=1e-6)
    assert rep["total_correction"][1:3] == [0.0, 0.0] and rep["total_correction"][4:] == [0.0, 0.0]
    assert rep["final_rsol"][0] == pytest.approx(rep["start_pose"][0] + moved * DELTA_RSI_X_MM)
    # every packet answered once, except one a newer packet had already overtaken in the socket
    # (robot_gw answers the newest only; a loaded host does that, CI saw 8 in 2,387)
    assert h.counters["packets"] == rep["cycles"] == h.counters["replies"] + h.counters["stale_dropped"]
    assert h.counters["malformed"] == 0 and h.counters["non_finite_values"] == 0
    print("robot_gw latency", h.latency_ms, "applied", applied, "of", rep["cycles"])


@pytest.mark.slow
def test_no_commands_for_10s_all_holds_and_the_robot_does_not_move(
        gateway: Gateway, zenoh_hub: zenoh.Session, cell: str, tmp_path: Path) -> None:
    rc, rep, out = run_robot(gateway.port, tmp_path, 10.0)
    h = gateway.health(zenoh_hub, cell)
    out += f"\nrobot_gw latency_ms {h.latency_ms}"
    print(out)
    assert_cycle_ran(rc, rep, out, 10.0)
    assert rep["nonzero_corrections"] == 0
    assert rep["final_pose"] == rep["start_pose"] and rep["final_rsol"] == rep["start_pose"]
    assert h.counters["packets"] == rep["cycles"] == h.counters["replies"] + h.counters["stale_dropped"]
    assert h.counters["holds"] == h.counters["replies"]  # every reply a hold
    assert h.counters["commands_applied"] == 0


BAD = {
    "stale": dict(mode="stale"),
    "over_limit": dict(delta=(0.010, 0, 0, 0, 0, 0)),  # 10 mm in one cycle
    "over_limit_rotation": dict(delta=(0, 0, 0, 0, 0, math.radians(2.0))),
    "nan": dict(delta=(math.nan, 0, 0, 0, 0, 0)),
    "no_token": dict(token=False),
    "no_heartbeat": dict(heartbeat=False),
    "latched": dict(latched=True),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_commands_never_move_the_robot(case: str, gateway: Gateway, zenoh_hub: zenoh.Session,
                                           cell: str, tmp_path: Path) -> None:
    sup = FakeSupervisor(zenoh_hub, cell, **BAD[case])
    rc, rep, out = run_robot_with(sup, gateway.port, tmp_path, 2.0)
    assert_cycle_ran(rc, rep, out, 2.0)
    assert sup.sent > 100, "the fake supervisor did not see the robot state"
    assert rep["nonzero_corrections"] == 0, out
    assert rep["final_rsol"] == rep["start_pose"] and rep["final_pose"] == rep["start_pose"]
    h = gateway.health(zenoh_hub, cell)
    assert h.counters["commands_applied"] == 0
    rejected = sum(v for k, v in h.counters.items() if k.startswith("rejected_"))
    assert rejected > 100, dict(h.counters)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["duplicate", "replay"])
def test_duplicated_or_replayed_commands_move_the_robot_at_most_once(
        mode: str, gateway: Gateway, zenoh_hub: zenoh.Session, cell: str, tmp_path: Path) -> None:
    sup = FakeSupervisor(zenoh_hub, cell, mode)
    rc, rep, out = run_robot_with(sup, gateway.port, tmp_path, 2.0)
    assert_cycle_ran(rc, rep, out, 2.0)
    assert sup.sent > 100
    h = gateway.health(zenoh_hub, cell)
    assert h.counters["commands_applied"] <= 1, dict(h.counters)  # the first approval; never its copies
    # ... executed over its own horizon at most (its IPOC and HORIZON more), then braked to rest
    assert rep["nonzero_corrections"] <= 1 + HORIZON, out
    assert rep["total_correction"][0] == pytest.approx(rep["nonzero_corrections"] * DELTA_RSI_X_MM)
    # every copy reached the judgement (a copy that arrives late is still within its horizon)
    assert h.counters["rejected_duplicate"] > 100, dict(h.counters)


@pytest.mark.slow
def test_kill_9_of_the_gateway_makes_the_robot_time_out_and_stop(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session, tmp_path: Path) -> None:
    gw = Gateway(cell, zenoh_endpoint, zenoh_hub)
    report = tmp_path / "kuka.json"
    robot = procs.start("sim.kuka", "--gateway", f"127.0.0.1:{gw.port}", "--duration", "20",
                        "--report", str(report))
    time.sleep(1.5)
    gw.proc.send_signal(signal.SIGKILL)
    gw.proc.communicate()
    t_kill = time.monotonic()
    out, err = robot.communicate(timeout=15)
    elapsed = time.monotonic() - t_kill
    rep = json.loads(report.read_text())
    assert robot.returncode == 3, out + err  # the stand-in's exit code for an RSI timeout
    assert rep["timed_out"] and rep["stopped_reason"] == "timeout" and "RSITimeout" in rep["error"]
    assert rep["max_consecutive_late"] == 100  # KUKA's usual Timeout: 100 late cycles in a row
    assert elapsed < 5.0  # 100 cycles of 4 ms, plus process exit
    assert rep["final_rsol"] == rep["start_pose"]  # no command ever flowed: the robot held still


@pytest.mark.slow
def test_malformed_packets_are_counted_and_dropped_and_the_next_good_one_is_answered(
        gateway: Gateway, zenoh_hub: zenoh.Session, cell: str) -> None:
    from tests.test_rsi_codec import BILLION_LAUGHS, DEEP, EXTERNAL, OVERSIZE

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.3)
    addr = ("127.0.0.1", gateway.port)
    try:
        for bad in (b"\x00\xffgarbage", BILLION_LAUGHS, EXTERNAL, DEEP, OVERSIZE, b"<Rob><IPOC>1"):
            sock.sendto(bad, addr)
            with pytest.raises(TimeoutError):
                sock.recv(65536)  # no IPOC, no reply
        sock.sendto(b"<Rob><IPOC>42</IPOC></Rob>", addr)  # readable IPOC, no RIst: a hold
        assert sock.recv(65536) == (b'<Sen Type="ImFree"><RKorr X="0.0000" Y="0.0000" Z="0.0000" A="0.0000"'
                                    b' B="0.0000" C="0.0000"/><IPOC>42</IPOC></Sen>')
        from tests.test_rsi_codec import ROB_1
        sock.sendto(ROB_1, addr)
        assert sock.recv(65536).endswith(b"<IPOC>357</IPOC></Sen>")
    finally:
        sock.close()
    time.sleep(0.3)
    h = gateway.health(zenoh_hub, cell)
    assert h.counters["malformed"] == 7 and h.counters["malformed_replied"] == 1
    assert h.counters["replies"] == 2 and h.counters["packets"] == 8


@pytest.mark.slow
def test_sen_type_and_extras_from_the_robots_rsi_config(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session, tmp_path: Path) -> None:
    from tests.test_rsi_codec import RSI_CONFIG

    cfg = tmp_path / "RSI_EthernetConfig.xml"
    cfg.write_text(RSI_CONFIG.replace("ImFree", "HrcCell"))
    gw = Gateway(cell, zenoh_endpoint, zenoh_hub, "--rsi-config", str(cfg))
    try:
        rc, rep, out = run_robot(gw.port, tmp_path, 1.0, "--sen-type", "HrcCell")
        assert_cycle_ran(rc, rep, out, 1.0)
        rc, rep, out = run_robot(gw.port, tmp_path, 1.0)  # the robot expects ImFree: RSI stops at once
        assert rc == 4 and rep["stopped_reason"] == "wrong_sen_type" and rep["cycles"] == 1
    finally:
        code, _o, err = gw.stop()
    assert code == 0, err
