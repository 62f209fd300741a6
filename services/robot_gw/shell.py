"""robot_gw's cycle: one KUKA RSI packet in, one reply out, in time, with the approved correction or a brake.

Receive the newest <Rob> datagram (older ones still queued are dropped: their deadline has passed and
a reply to them would only be late), account what the robot reports it executed (its <Delay> and
the IPOC gaps), publish the RobotState (with the step the robot executed in the previous cycle),
wait (within a budget) for the approved command of this IPOC, let the gate decide (this IPOC's
approval, the newest approval's horizon, or a braking ramp), encode and send the <Sen> reply to
the packet's source. The codec (rsi.py) and the decision (gate.py) are pure; this module wires them
to the UDP socket; services/robot_gw/__main__.py wires it to Zenoh through the service runner.
"""

from __future__ import annotations

import gc
import select
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from common.bus import HealthState, LatestBox, Stopper
from common.cyclecheck import CycleGuard, report_to
from common.messages import ApprovedCommand, RobotState, SafetyStatus, decoder, encode
from common.udp import ANC_SIZE, kernel_arrival_ns, stamp_arrivals
from core.units import MS_PER_NS, NS_PER_S, RAD_PER_DEG

from .config import RobotGwConfig
from .gate import (
    APPLIED,
    AT_REST,
    BRAKING,
    BRAKING_EVENTS,
    CONTINUED,
    DROPPED_BY_ROBOT,
    NEW_EPOCHS,
    NO_COMMAND,
    RAMP_LIMITED,
    REJECT_REASONS,
    EpochWatch,
    Gate,
    SupervisorView,
)
from .intake import Intake, Invalid, IpocClock
from .rsi import (
    M_PER_MM,
    RECV_BUFFER_BYTES,
    RobPacket,
    SenEncoder,
    parse_rsi_config,
    render_extra,
)

_RECV_POLL_MS = 100  # how often an idle loop looks at the stop flag
MAX_DRAIN = 256  # datagrams read per wake-up at most (a flood cannot hold the loop)
_STATS_EVERY_CYCLES = 250  # refresh latency percentiles (in idle slack) this often
HELD = SupervisorView(present=False, heartbeat_age_s=None)  # the cycle check holds: judged as no supervisor
COUNTERS = (
    "packets", "stale_dropped", "replies", "holds", "malformed_replied", "send_errors", "recv_errors",
    "commands_received", "malformed_commands", "status_received",
    "malformed_status", "waited", "wait_timeouts", "applied_same_ipoc", "applied_previous_ipoc",
)


def split_host_port(text: str) -> tuple[str, int]:
    """'HOST:PORT' as (host, port), or ValueError."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{text!r} is not HOST:PORT")
    return host, int(port)


def make_encoder(cfg: RobotGwConfig) -> SenEncoder:
    """The reply encoder, from the robot's RSI config file if the config names one, else from the config."""
    path = cfg.rsi_config
    if path:
        try:
            rc = parse_rsi_config(Path(path).read_bytes(), allow_holdon=cfg.allow_holdon)
        except ValueError as exc:
            raise ValueError(f"rsi_config {path}: {exc}") from None
        sen_type, tag, extras = rc.sen_type, rc.correction_tag, rc.extras
    else:
        sen_type, tag = cfg.sen_type, cfg.correction_tag
        extras = tuple(render_extra(e.tag, e.text, dict(e.attributes)) for e in cfg.extras)
    return SenEncoder(sen_type, tag, extras, cfg.max_step_mm, cfg.max_step_deg, cfg.decimals)


def robot_holds_on(cfg: RobotGwConfig) -> bool:
    """Whether a late cycle repeats the last correction (HOLDON=1) instead of applying zero.

    From the robot's RSI config file when the config names one (parsed at start-up; make_encoder has
    refused it already unless allowed), else the integrator's ``allow_holdon``.
    """
    if cfg.rsi_config:
        return bool(parse_rsi_config(Path(cfg.rsi_config).read_bytes(), allow_holdon=True).holdon)
    return cfg.allow_holdon


class RobotGateway:
    """The RSI cycle: one call per datagram; owns the socket, the gate and the encoder; counts into health."""

    def __init__(self, cfg: RobotGwConfig, encoder: SenEncoder, sock: socket.socket,
                 publish: Callable[[bytes], object], health: HealthState,
                 log: Callable[..., None] | None = None) -> None:
        self.cfg = cfg
        self.enc = encoder
        self.sock = sock
        self.publish = publish
        self.health = health
        self.gate = Gate(
            ipoc_per_cycle=cfg.ipoc_per_cycle, max_age_cycles=cfg.max_age_cycles,
            max_step_mm=cfg.max_step_mm, max_step_deg=cfg.max_step_deg,
            heartbeat_stale_s=cfg.heartbeat_stale_s, require_ok=cfg.require_status_ok,
            ts=cfg.cycle_s, a_max=cfg.a_max, rot_a_max=cfg.rot_a_max, holdon=robot_holds_on(cfg),
        )
        self.approved: LatestBox[ApprovedCommand] = LatestBox()
        self.status: LatestBox[SafetyStatus] = LatestBox()
        self.epochs = EpochWatch()  # which supervisor run beats; a replaced one beating again holds
        self.arrived = threading.Event()
        self.supervisor_present = False
        self.budget_ns = int(cfg.wait_budget * cfg.cycle_s * NS_PER_S)
        self.seq = 0
        self.last_packet_mono: float | None = None  # when the robot's last packet was read
        # Packet intake (intake.py): source filter, contained parse, fault counters, the IPOC clock.
        self.intake = Intake(cfg.robot_ip, cfg.max_packet_bytes, note=self._note)
        self.ipocs = IpocClock(cfg.ipoc_per_cycle)
        # the cycle check (common.cyclecheck): hold until the IPOC stream matches the cell spec
        self.cycle = CycleGuard(health.service, cfg.cycle_s, cfg.ipoc_per_cycle, report_to(health, log=log))
        health.zero(*COUNTERS)
        self.c = health.counters  # the cycle counts straight into the health answer
        n = cfg.latency_window
        self.lat_reply = np.zeros(n)  # ms, kernel arrival -> reply sent
        self.lat_proc = np.zeros(n)  # ms, datagram in user space -> reply sent, minus waiting for the command
        self.lat_wake = np.zeros(n)  # ms, kernel arrival -> datagram in user space (scheduling)
        self.lat_e2e = np.zeros(n)  # ms, force sample read by sensor_gw -> reply sent (applied only)
        self.e2e_n = 0
        self.t_start = 0
        self.lat_n = 0
        self._approved_dec = decoder(ApprovedCommand)
        self._status_dec = decoder(SafetyStatus)
        np.percentile(self.lat_reply[:10], (50, 99, 99.9))  # the first call costs ~10 ms: not in a cycle

    # -- Zenoh callbacks: decode, store, signal; nothing else ------------------------------------
    def on_approved(self, sample: zenoh.Sample) -> None:
        """Store the newest approved command and wake the cycle."""
        try:
            cmd = self._approved_dec.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.c["malformed_commands"] += 1
            return
        self.approved.set(cmd)
        self.c["commands_received"] += 1
        self.arrived.set()

    def on_status(self, sample: zenoh.Sample) -> None:
        """Store the supervisor's newest heartbeat."""
        try:
            st = self._status_dec.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.c["malformed_status"] += 1
            return
        self.epochs.observe(st.epoch, time.monotonic())
        self.status.set(st)
        self.c["status_received"] += 1

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        """Track the supervisor's liveliness token."""
        self.supervisor_present = sample.kind == zenoh.SampleKind.PUT

    # -- the cycle --------------------------------------------------------------------------------
    def supervisor(self) -> SupervisorView:
        """A snapshot of what we know of the supervisor now."""
        st, _count, t_ns = self.status.get()
        if st is None:
            return SupervisorView(present=self.supervisor_present, heartbeat_age_s=None)
        now = time.monotonic_ns()
        return SupervisorView(
            present=self.supervisor_present,
            heartbeat_age_s=(now - t_ns) / NS_PER_S,
            latched=st.latched, ok=st.ok, epoch=st.epoch, conflict=self.epochs.conflict(now / NS_PER_S),
        )

    def handle(self, data: bytes | memoryview, addr: tuple, arrival_ns: int) -> None:
        """One datagram in, at most one reply out (none only if no IPOC could be read).

        ``arrival_ns`` is the kernel's arrival stamp (CLOCK_REALTIME); the time from it to this call
        is the process's wake-up latency, counted in the reply latency but not in the processing time.
        """
        self.t_start = time.time_ns()
        self.last_packet_mono = time.monotonic()
        self.c["packets"] += 1
        self.cycle_for(self.intake.read(bytes(data), addr[0]), addr, arrival_ns)  # read never raises

    def handle_backlog(self, batch: list[tuple[bytes, int, tuple]]) -> None:
        """Several datagrams were queued (robot_gw was late): answer only the newest valid <Rob>.

        The older valid ones are past their deadline (the robot has applied zero for them and sent
        the next): they are counted ``stale_dropped``, not published, not answered. Invalid ones are
        counted as always; one of them is answered (a hold) only when no valid packet is queued.
        """
        self.t_start = time.time_ns()
        self.last_packet_mono = time.monotonic()
        self.c["packets"] += len(batch)
        read = [(self.intake.read(data, addr[0]), arrival, addr) for data, arrival, addr in batch]
        valid = [r for r in read if not isinstance(r[0], Invalid)]
        if valid:
            pkt, arrival, addr = valid[-1]
            self.c["stale_dropped"] += len(valid) - 1
            self.intake.current = pkt  # type: ignore[assignment]  # the packet being handled
        else:
            answerable = [r for r in read if r[0].ipoc is not None] or read  # type: ignore[union-attr]
            pkt, arrival, addr = answerable[-1]
        self.cycle_for(pkt, addr, arrival)

    def cycle_for(self, pkt: RobPacket | Invalid, addr: tuple, arrival_ns: int) -> None:
        """The cycle for one packet (or its fail-safe answer if it is invalid)."""
        c = self.c
        if isinstance(pkt, Invalid):
            self.answer_invalid(pkt, addr, arrival_ns)
            return
        ipoc = pkt.ipoc_value
        self.ipocs.observe(ipoc)
        moving = self.cycle.observe(ipoc, arrival_ns)  # False: the cycle is not the cell spec's (yet)
        x, y, z, a, b, cc = pkt.rist
        self.seq += 1
        gate = self.gate
        gate.robot_report(ipoc, pkt.delay if pkt.has_delay else None)  # what it executed since
        self.publish(encode(RobotState(
            seq=self.seq, stamp_ns=time.time_ns(), ipoc=ipoc,
            pose=(x * M_PER_MM, y * M_PER_MM, z * M_PER_MM,
                  a * RAD_PER_DEG, b * RAD_PER_DEG, cc * RAD_PER_DEG),
            delay=pkt.delay, recv_ns=arrival_ns,
            last_step=gate.prev, last_step_ipoc=gate.prev_ipoc, last_step_source=gate.prev_source,
            last_wall_gain=gate.prev_gain,
            braking=gate.prev_braking, commanded=tuple(gate.commanded),  # type: ignore[arg-type]
        )))
        waited = 0
        box = self.approved
        cmd = box.get()[0]
        fresh = gate.is_new(cmd) and cmd.ipoc >= ipoc
        if moving and gate.supervisor_reason(self.supervisor()) is None and not fresh:
            # The budget counts from the kernel's arrival stamp (CLOCK_REALTIME), the wait itself on the
            # monotonic clock: a wall-clock step between the two can neither stretch the wait (a step
            # back used to make it wait for an approval without bound) nor skip it for good.
            late_ns = min(max(time.time_ns() - arrival_ns, 0), self.budget_ns)
            t0 = time.monotonic_ns()
            deadline = t0 + self.budget_ns - late_ns
            c["waited"] += 1
            while True:
                remaining = deadline - time.monotonic_ns()
                if remaining <= 0:
                    c["wait_timeouts"] += 1
                    break
                self.arrived.clear()
                cmd = box.get()[0]
                if gate.is_new(cmd) and cmd.ipoc >= ipoc:
                    break
                self.arrived.wait(remaining / NS_PER_S)
                cmd = box.get()[0]
                if gate.is_new(cmd) and cmd.ipoc >= ipoc:
                    break
            waited = time.monotonic_ns() - t0
        outcome, corr = gate.decide(ipoc, cmd, self.supervisor()) if moving else gate.decide(ipoc, None, HELD)
        if outcome == AT_REST:
            self._send(self.enc.hold(pkt.ipoc), addr, arrival_ns, waited, hold=True)
            return
        self._send(self.enc.encode(corr, pkt.ipoc), addr, arrival_ns, waited, hold=False)
        if outcome == APPLIED:  # the headline figure: this cycle's own approved command
            c["applied_same_ipoc"] += 1
        elif outcome == CONTINUED and gate.age_cycles == 1:  # the previous IPOC's: still fresh
            c["applied_previous_ipoc"] += 1
        cur = gate.current
        if outcome != BRAKING and cur is not None and cur.wrench_recv_ns:
            i = self.e2e_n % self.lat_e2e.shape[0]
            self.lat_e2e[i] = (time.time_ns() - cur.wrench_recv_ns) * MS_PER_NS
            self.e2e_n += 1

    def answer_invalid(self, bad: Invalid, addr: tuple, arrival_ns: int) -> None:
        """An invalid packet (intake's verdict): with a readable IPOC, answer fail-safe; else drop."""
        if bad.ipoc is None:
            return
        self.c["malformed_replied"] += 1
        outcome, corr = self.gate.brake()  # doubt: never a zero step from motion, a ramp to rest
        if outcome == AT_REST:
            self._send(self.enc.hold(bad.ipoc), addr, arrival_ns, 0, hold=True)
        else:
            self._send(self.enc.encode(corr, bad.ipoc), addr, arrival_ns, 0, hold=False)

    def contain(self, exc: Exception, addr: tuple, arrival_ns: int, answered_before: int) -> None:
        """The cycle raised after parsing: count it, and answer the packet if nothing was sent yet."""
        bad = self.intake.failed(exc)
        if self.c["replies"] + self.c["send_errors"] == answered_before:
            self.answer_invalid(bad, addr, arrival_ns)

    def _note(self, message: str) -> None:
        self.health.last_error = message

    def _send(self, reply: bytes, addr: tuple, arrival_ns: int, waited_ns: int, hold: bool) -> None:
        try:
            self.sock.sendto(reply, addr)
        except OSError as exc:
            self.c["send_errors"] += 1
            self.health.last_error = f"reply to {addr[0]}:{addr[1]} failed: {exc.strerror or exc}"
            return
        done = time.time_ns()
        c = self.c
        c["replies"] += 1
        if hold:
            c["holds"] += 1
        i = self.lat_n % self.lat_reply.shape[0]
        self.lat_reply[i] = (done - arrival_ns) * MS_PER_NS
        self.lat_proc[i] = (done - self.t_start - waited_ns) * MS_PER_NS
        self.lat_wake[i] = (self.t_start - arrival_ns) * MS_PER_NS
        self.lat_n += 1

    def refresh_health(self, _h: HealthState | None = None, *, percentiles: bool = True) -> None:
        """Copy counters (and latency percentiles, in idle slack only) into the health state."""
        h = self.health
        h.counters.update(self.intake.counters())
        h.counters.update(self.ipocs.counters())
        h.counters.update(self.cycle.counters())
        g = self.gate.counters
        h.counters["commands_applied"] = g["accepted"]
        h.counters["no_new_command"] = g[NO_COMMAND]
        h.counters["cycles_applied"] = g[APPLIED]
        h.counters["cycles_continued"] = g[CONTINUED]
        h.counters["cycles_braking"] = g[BRAKING]
        h.counters["cycles_at_rest"] = g[AT_REST]
        h.counters["braking_events"] = g[BRAKING_EVENTS]
        h.counters["ramp_limited"] = g[RAMP_LIMITED]
        h.counters["replies_dropped_by_robot"] = g[DROPPED_BY_ROBOT]
        h.counters["supervisor_epochs"] = g[NEW_EPOCHS]
        h.counters["supervisor_epoch_conflicts"] = self.epochs.conflicts
        for r in REJECT_REASONS:
            h.counters[f"rejected_{r}"] = g[r]
        h.counters["clamped_values"] = self.enc.clamped
        h.counters["non_finite_values"] = self.enc.non_finite
        h.counters["supervisor_present"] = int(self.supervisor_present)
        last = self.last_packet_mono  # -1: no packet yet; else ms since the robot's last packet
        h.counters["last_packet_age_ms"] = -1 if last is None else round((time.monotonic() - last) * 1000)
        n = min(self.lat_n, self.lat_reply.shape[0])
        ne = min(self.e2e_n, self.lat_e2e.shape[0])
        if n and percentiles:
            series = [("reply", self.lat_reply[:n]), ("processing", self.lat_proc[:n]),
                      ("wakeup", self.lat_wake[:n])]
            if ne:
                series.append(("e2e", self.lat_e2e[:ne]))
            for name, arr in series:
                p50, p99, p999 = np.percentile(arr, (50, 99, 99.9))
                h.latency_ms[name] = {"p50": float(p50), "p99": float(p99), "p999": float(p999),
                                      "max": float(arr.max()), "n": float(len(arr))}


def open_socket(bind: str) -> socket.socket:
    """The UDP socket the robot sends to, with kernel arrival stamps where the OS offers them."""
    host, port = split_host_port(bind)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stamp_arrivals(sock)
    sock.bind((host, port))
    sock.setblocking(False)  # the loop waits in poll() and then reads what is queued
    return sock


def drain(gw: RobotGateway, sock: socket.socket, buf: bytearray) -> list[tuple[bytes, int, tuple]]:
    """Every datagram from the robot the socket holds now, oldest first: (data, kernel arrival, addr)."""
    out = []
    for _ in range(MAX_DRAIN):
        try:
            n, anc, _flags, addr = sock.recvmsg_into((buf,), ANC_SIZE)
        except (BlockingIOError, InterruptedError):
            break
        except OSError as exc:  # e.g. ICMP port unreachable reported on a later call
            gw.c["recv_errors"] += 1
            gw.health.last_error = f"recv failed: {exc.strerror or exc}"
            continue
        if gw.intake.admits(addr[0]):  # the robot (robot_ip, or the first valid sender); else counted
            out.append((bytes(buf[:n]), kernel_arrival_ns(anc), addr))
    return out


def loop(gw: RobotGateway, sock: socket.socket, stopper: Stopper,
         keep_realtime: Callable[[], None] | None = None) -> None:
    """The real-time loop. The runner's policy keeps gc out of the cycle (frozen and disabled) and
    the GIL switch interval short; this loop collects in its idle slack (every ``gc_every_cycles``
    cycles, and whenever the robot is silent)."""
    buf = bytearray(RECV_BUFFER_BYTES)
    poller = select.poll()
    poller.register(sock, select.POLLIN)
    gc_every = gw.cfg.gc_every_cycles
    cycles = 0
    while not stopper.stopped:
        if not poller.poll(_RECV_POLL_MS):
            gc.collect(1)
            gw.refresh_health()
            continue
        batch = drain(gw, sock, buf)
        if not batch:
            continue
        data, arrival, addr = batch[-1]
        answered = gw.c["replies"] + gw.c["send_errors"]
        try:
            if len(batch) == 1:
                gw.handle(data, addr, arrival)
            else:  # robot_gw was late: only the newest valid packet is still worth an answer
                gw.handle_backlog(batch)
        except Exception as exc:  # no datagram may stop the cycle: counted by class, answered
            try:
                gw.contain(exc, addr, arrival, answered)
            except Exception as again:  # even the answer failed: count it, go on
                gw.intake.failed(again)
        cycles += 1
        if cycles % gc_every == 0:
            gc.collect(0)
        if cycles % _STATS_EVERY_CYCLES == 0:
            gw.refresh_health()
            if keep_realtime is not None:
                keep_realtime()  # threads Zenoh started since
    gc.enable()
