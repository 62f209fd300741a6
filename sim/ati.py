"""An ATI Net F/T / Axia80 stand-in: RDT over UDP and the calibration pages over HTTP.

Independent of the gateway on purpose: its own struct formats, its own XML writer, its own unit
table, all written from shared/protocols.md, so that a mistake in one side's reading of the
protocol shows up as a failing test instead of cancelling out.

RDT: an 8-byte request ``!HHL`` (0x1234, command, sample_count) arrives on the UDP port; the
stand-in streams 36-byte records ``!LLL6l`` back to the sender's address from that same port.
0x0000 stops; 0x0001 and 0x0002 stream one record per datagram; 0x0003 streams ``buffer_size``
records per datagram (1-40); 0x0041 clears the latched monitor bit; 0x0042 takes the current
reading as the bias (subtracted inside the sensor, as a real one does). A newer stream command
replaces the running one; rdt_sequence restarts at 1 with every stream command, ft_sequence counts
at the internal rate since the stand-in started. Records are paced by absolute deadlines.

Faults (a :class:`FaultPlan`) are keyed by rdt_sequence so that tests can assert exact counts, and
everything injected is counted in :attr:`AtiStandIn.injected`. :meth:`AtiStandIn.stall` holds the
link for a while (a switch or cable stalling): the records sent meanwhile are delivered in one
burst at the end, the commands received meanwhile reach the sensor late, and the sensor acts on
them a few ms later still; what happened is in :attr:`AtiStandIn.stalls`.

``python -m sim.ati --rdt-port 0 --http-port 0`` prints one JSON line with the bound ports, runs
until SIGTERM, then prints what it sent and injected.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import random
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

# --- the stand-in's own view of the wire (deliberately not imported from services/) -----------
_REQ = struct.Struct("!HHL")  # header, command, sample_count
_REC = struct.Struct("!LLL6l")  # rdt_sequence, ft_sequence, status, Fx Fy Fz Tx Ty Tz
_MAGIC = 0x1234
_STOP, _RT_SINGLE, _RT, _BUFFERED, _RESET_LATCH, _BIAS = 0x0000, 0x0001, 0x0002, 0x0003, 0x0041, 0x0042
_STREAM_COMMANDS = (_RT_SINGLE, _RT, _BUFFERED)
_WRAP = 2**32
_I32_MAX, _I32_MIN = 2**31 - 1, -(2**31)

# Axia80 status bits used here (shared/protocols.md).
BIT_MONITOR_LATCHED = 1 << 16
BIT_SIMULATED_ERROR = 1 << 28
BIT_FT_OUT_OF_RANGE = 1 << 30
BIT_ERROR = 1 << 31

_LBF_N = 4.4482216152605
_INCH_M = 0.0254
FORCE_UNIT_N: dict[str, tuple[int, float]] = {"N": (2, 1.0), "lbf": (1, _LBF_N), "kN": (4, 1000.0)}
"""Force unit name -> (netftapi2 unit code, newtons per unit)."""
TORQUE_UNIT_NM: dict[str, tuple[int, float]] = {
    "Nm": (3, 1.0), "N-m": (3, 1.0), "lbf-in": (1, _LBF_N * _INCH_M), "N-mm": (4, 1e-3),
}
"""Torque unit name -> (netftapi2 unit code, newton metres per unit)."""

AXIA80_M20_RANGES = (500.0, 500.0, 900.0, 20.0, 20.0, 20.0)  # Fx Fy Fz N, Tx Ty Tz N m
ADC_RATES_HZ = (488, 976, 1953, 3906, 7812)

Wrench6 = tuple[float, float, float, float, float, float]


def constant(w: Wrench6) -> Callable[[float], Wrench6]:
    """A force source that always returns ``w`` (N, N m)."""
    w = tuple(float(x) for x in w)  # type: ignore[assignment]
    return lambda t: w


@dataclasses.dataclass(frozen=True)
class FaultPlan:
    """Deterministic faults, by rdt_sequence (of the first honoured stream request by default)."""

    drop: frozenset[int] = frozenset()  # never sent
    duplicate: frozenset[int] = frozenset()  # sent twice in a row
    reorder: frozenset[int] = frozenset()  # held back, sent right after the next record that is sent
    error: frozenset[int] = frozenset()  # status gets ERROR | SIMULATED_ERROR
    malformed: frozenset[int] = frozenset()  # a 37-byte datagram is sent right after this record
    silence: tuple[tuple[int, float], ...] = ()  # (rdt_sequence, s): pause before it, once each
    lose_starts: int = 0  # the first N stream requests are ignored, as if lost on the wire
    every_request: bool = False  # apply the per-record faults to every request, not just the first

    def __post_init__(self) -> None:
        sets = {"drop": self.drop, "duplicate": self.duplicate, "reorder": self.reorder}
        names = list(sets)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                if sets[a] & sets[b]:
                    raise ValueError(f"fault sets {a} and {b} overlap at {sorted(sets[a] & sets[b])[:5]}")
        if self.lose_starts < 0:
            raise ValueError("lose_starts must be >= 0")


@dataclasses.dataclass
class StallReport:
    """What one :meth:`AtiStandIn.stall` did, from the sensor's side (monotonic s)."""

    hold_s: float
    act_delay_s: float
    request_before: int  # honoured stream requests when the stall began
    t_start: float
    t_release: float | None = None
    release_ns: int = 0  # time.time_ns() at the release, to compare with a gateway's recv_ns
    t_acted: float | None = None  # the held commands were acted on
    records_held: int = 0  # records sent during the hold (delivered in the burst)
    records_after: int = 0  # records of the old request sent between release and acting
    commands_held: int = 0
    done: bool = False


@dataclasses.dataclass
class _Stream:
    addr: tuple[str, int]
    command: int
    remaining: int | None  # records still to send, None = forever
    t0: float  # monotonic s of record 1's deadline
    index: int  # records produced so far (next rdt_sequence = index + 1)
    faulty: bool  # the per-record faults apply


class AtiStandIn:
    """The stand-in as a library: ``start()``, ``stop()``, bound ports, counters of what it did."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        rdt_port: int = 0,
        http_port: int = 0,
        rate_hz: float = 7812.0,
        internal_rate_hz: float = 7812.0,
        buffer_size: int = 1,
        counts_per_force: int = 1_000_000,
        counts_per_torque: int = 1_000_000,
        force_units: str = "N",
        torque_units: str = "Nm",
        product_name: str = "Axia80-M20",
        ranges: Wrench6 = AXIA80_M20_RANGES,
        wrench_at: Callable[[float], Wrench6] | None = None,
        noise_std: tuple[float, float] = (0.0, 0.0),
        seed: int = 0,
        faults: FaultPlan | None = None,
        http_enabled: bool = True,
        log_records: int = 65536,
    ) -> None:
        if not 0 < rate_hz <= 8000:
            raise ValueError("rate_hz must be in (0, 8000]")
        if not 1 <= buffer_size <= 40:
            raise ValueError("buffer_size (RDT buffer size) must be 1-40")
        if force_units not in FORCE_UNIT_N or torque_units not in TORQUE_UNIT_NM:
            raise ValueError(f"units must be one of {list(FORCE_UNIT_N)} / {list(TORQUE_UNIT_NM)}")
        self.host = host
        self._want_rdt_port, self._want_http_port = rdt_port, http_port
        self.rate_hz = rate_hz
        self.internal_rate_hz = internal_rate_hz
        self.buffer_size = buffer_size
        self.counts_per_force, self.counts_per_torque = counts_per_force, counts_per_torque
        self.force_units, self.torque_units = force_units, torque_units
        self.product_name = product_name
        self.ranges = tuple(float(r) for r in ranges)
        self.wrench_at: Callable[[float], Wrench6] = wrench_at or constant((0.0,) * 6)  # settable hook
        self.noise_std = noise_std
        self._rng = random.Random(seed)
        self.faults = faults or FaultPlan()
        self.http_enabled = http_enabled
        self.http_status = 200  # set to e.g. 500 to make the pages fail
        self.http_pages: dict[str, bytes] = {}  # path -> body override (hostile-input tests)
        self.base_status = 0  # OR-ed into every record (e.g. a stuck hardware bit)
        self.latched = False  # the monitor-condition latch (bit 16), cleared by 0x0041
        self.bias_counts = (0,) * 6
        self.sent: collections.Counter[str] = collections.Counter()
        self.injected: collections.Counter[str] = collections.Counter()
        self.commands: list[tuple[int, int]] = []  # (command, sample_count) as received
        self._log: collections.deque[tuple[bytes, int]] = collections.deque(maxlen=log_records)
        self._log_request: collections.deque[int] = collections.deque(maxlen=log_records)
        self.stalls: list[StallReport] = []  # one per stall(), filled in as it plays out
        self._stall: StallReport | None = None  # the stall holding the link now
        self._held_out: list[tuple[bytes, tuple[str, int], int]] = []  # datagram, addr, records
        self._held_in: list[tuple[int, int, tuple[str, int]]] = []  # command, count, addr
        self._hold_commands = True
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._stream: _Stream | None = None
        self._silences_done: set[int] = set()
        self._lost_starts = 0
        self._honoured = 0
        self._held: bytes | None = None
        self._mute_until = 0.0
        self._frozen_until = 0.0  # while monotonic time is before this, every record repeats the last counts
        self._spike: Wrench6 | None = None  # added to the next record only
        self._last_raw = (0,) * 6
        self._sock: socket.socket | None = None
        self._http: ThreadingHTTPServer | None = None
        self._threads: list[threading.Thread] = []
        self.t_power = time.monotonic()

    # --- lifecycle ---------------------------------------------------------------------------
    @property
    def rdt_port(self) -> int:
        """The bound UDP port (after start)."""
        assert self._sock is not None, "start() first"
        return self._sock.getsockname()[1]

    @property
    def http_port(self) -> int:
        """The bound HTTP port (after start)."""
        assert self._http is not None, "start() first"
        return self._http.server_address[1]

    def start(self) -> AtiStandIn:
        """Bind both servers and start the threads."""
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((self.host, self._want_rdt_port))
        self._sock.settimeout(0.05)
        self._http = ThreadingHTTPServer((self.host, self._want_http_port), self._handler_class())
        self._http.daemon_threads = True
        self._threads = [
            threading.Thread(target=self._command_loop, name="ati-rdt-cmd", daemon=True),
            threading.Thread(target=self._send_loop, name="ati-rdt-send", daemon=True),
            threading.Thread(target=self._http.serve_forever, kwargs={"poll_interval": 0.05},
                             name="ati-http", daemon=True),
        ]
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        """Stop the threads and close both servers."""
        self._stopping.set()
        self._wake.set()
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
        for t in self._threads:
            t.join(timeout=2.0)
        if self._sock is not None:
            self._sock.close()

    def __enter__(self) -> AtiStandIn:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def streaming(self) -> bool:
        """True while a stream request is being served."""
        return self._stream is not None

    def sent_records(self) -> list[tuple[int, int, int, tuple[int, ...], int]]:
        """The last ``log_records`` records sent: (rdt_sequence, ft_sequence, status, counts,
        send time_ns), oldest first."""
        out = []
        for raw, ns in list(self._log):
            seq, ft, status, *counts = _REC.unpack(raw)
            out.append((seq, ft, status, tuple(counts), ns))
        return out

    def sent_requests(self) -> list[int]:
        """The honoured stream request (1, 2, ...) each record of :meth:`sent_records` belonged to."""
        return list(self._log_request)

    # --- faults of the sensor itself (hrc up --sensor-fault) -----------------------------------
    def freeze(self, duration_s: float) -> None:
        """The values freeze (a stuck ADC or firmware): for ``duration_s`` every record repeats the
        last counts, noise included, while its sequence numbers go on as usual."""
        with self._lock:
            self._frozen_until = time.monotonic() + duration_s
            self.injected["freezes"] += 1

    def spike(self, wrench: Wrench6) -> None:
        """The next record only reads ``wrench`` more (N, N m, sensor frame): a one-sample overload."""
        with self._lock:
            self._spike = tuple(float(v) for v in wrench)  # type: ignore[assignment]
            self.injected["spikes"] += 1

    def mute(self, duration_s: float) -> None:
        """Nothing leaves the sensor for ``duration_s`` (a pulled cable); then it goes on on schedule."""
        with self._lock:
            self._mute_until = time.monotonic() + duration_s
            self.injected["silences"] += 1
        self._wake.set()

    def stall(self, hold_s: float, act_delay_s: float = 0.005, hold_commands: bool = True) -> StallReport:
        """Hold the link for ``hold_s``: what the sensor sends meanwhile is delivered in one burst at
        the end; commands sent to it meanwhile (``hold_commands``) arrive at the end too, and the
        sensor acts on them ``act_delay_s`` after that, streaming the old request until then."""
        if hold_s <= 0 or act_delay_s < 0:
            raise ValueError("hold_s must be > 0 and act_delay_s >= 0")
        with self._lock:
            if self._stall is not None:
                raise RuntimeError("a stall is already holding the link")
            report = StallReport(hold_s=hold_s, act_delay_s=act_delay_s, request_before=self._honoured,
                                 t_start=time.monotonic())
            self._stall = report
            self._hold_commands = hold_commands
            self.stalls.append(report)
            self.injected["stalls"] += 1
        timer = threading.Timer(hold_s, self._release_stall, args=(report,))
        timer.daemon = True
        timer.start()
        return report

    def _release_stall(self, report: StallReport) -> None:
        """End of a stall: the held datagrams go out at once, in order; held commands arrive."""
        assert self._sock is not None
        with self._lock:
            held, self._held_out = self._held_out, []
            commands, self._held_in = self._held_in, []
            self._stall = None
            report.t_release = time.monotonic()
            report.release_ns = time.time_ns()
            for data, addr, n in held:
                try:
                    self._sock.sendto(data, addr)
                except OSError:
                    self.sent["send_errors"] += 1
                    continue
                self.sent["datagrams"] += 1
                self.sent["records"] += n
            report.commands_held = len(commands)
        if not commands:
            report.done = True
            return
        act = threading.Timer(report.act_delay_s, self._act_late, args=(report, commands))
        act.daemon = True
        act.start()

    def _act_late(self, report: StallReport, commands: list[tuple[int, int, tuple[str, int]]]) -> None:
        """The sensor acts on the commands that reached it late (the old request streamed on)."""
        for command, count, addr in commands:
            self.commands.append((command, count))
            self._command(command, count, addr)
        report.t_acted = time.monotonic()
        report.done = True

    def raw_to_si(self, raw: tuple[int, ...]) -> Wrench6:
        """The wrench (N, N m) that given counts stand for (the inverse of counts_of, to rounding)."""
        fpu = FORCE_UNIT_N[self.force_units][1]
        tpu = TORQUE_UNIT_NM[self.torque_units][1]
        cpf, cpt = self.counts_per_force, self.counts_per_torque
        return tuple(raw[i] / cpf * fpu if i < 3 else raw[i] / cpt * tpu for i in range(6))  # type: ignore[return-value]

    def counts_of(self, w: Wrench6) -> tuple[int, ...]:
        """The counts this stand-in sends for a wrench in SI (no noise, no bias)."""
        fpu = FORCE_UNIT_N[self.force_units][1]
        tpu = TORQUE_UNIT_NM[self.torque_units][1]
        cpf, cpt = self.counts_per_force, self.counts_per_torque
        return tuple(round(w[i] / fpu * cpf) if i < 3 else round(w[i] / tpu * cpt) for i in range(6))

    # --- RDT -----------------------------------------------------------------------------------
    def _command_loop(self) -> None:
        assert self._sock is not None
        while not self._stopping.is_set():
            try:
                data, addr = self._sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                if self._stopping.is_set():
                    return
                continue
            if len(data) != _REQ.size:
                self.sent["bad_requests"] += 1
                continue
            magic, command, count = _REQ.unpack(data)
            if magic != _MAGIC:
                self.sent["bad_requests"] += 1
                continue
            with self._lock:
                if self._stall is not None and self._hold_commands:
                    self._held_in.append((command, count, addr))  # reaches the sensor at release
                    self.injected["held_commands"] += 1
                    continue
            self.commands.append((command, count))
            self._command(command, count, addr)

    def _command(self, command: int, count: int, addr: tuple[str, int]) -> None:
        with self._lock:
            if command == _STOP:
                self._end_stream()
            elif command in _STREAM_COMMANDS:
                if self._lost_starts < self.faults.lose_starts:
                    self._lost_starts += 1
                    self.injected["lost_starts"] += 1
                    return
                self._end_stream()
                self._honoured += 1
                self._stream = _Stream(
                    addr=addr, command=command, remaining=count or None, t0=time.monotonic(), index=0,
                    faulty=self.faults.every_request or self._honoured == 1)
                self.sent["stream_requests"] += 1
            elif command == _RESET_LATCH:
                self.latched = False
                self.sent["latch_resets"] += 1
            elif command == _BIAS:
                self.bias_counts = self._last_raw
                self.sent["bias_commands"] += 1
            else:
                self.sent["unknown_commands"] += 1
        self._wake.set()

    def _end_stream(self) -> None:
        if self._held is not None:
            self.injected["held_discarded"] += 1
            self._held = None
        self._stream = None

    def _send_loop(self) -> None:
        period = 1.0 / self.rate_hz
        max_behind = 0.02  # s: further behind than this, the schedule is reset instead of bursting
        while not self._stopping.is_set():
            stream = self._stream
            if stream is None:
                self._wake.wait(0.05)
                self._wake.clear()
                continue
            per_datagram = self.buffer_size if stream.command == _BUFFERED else 1
            mute = self._mute_until - time.monotonic()
            if mute > 0:
                self._wake.wait(mute)
                self._wake.clear()
                with self._lock:
                    if self._stream is not None and time.monotonic() >= self._mute_until:
                        s = self._stream  # resume on schedule from now, without a burst
                        s.t0 = max(s.t0, self._mute_until - s.index * period)
                continue
            deadline = stream.t0 + (stream.index + per_datagram - 1) * period
            now = time.monotonic()
            if deadline > now:
                self._wake.wait(deadline - now)
                self._wake.clear()
                continue
            if now - deadline > max_behind:
                with self._lock:
                    if self._stream is stream:
                        stream.t0 = now - (stream.index + per_datagram - 1) * period
                        self.sent["schedule_resets"] += 1
            with self._lock:
                if self._stream is not stream:
                    continue
                self._emit(stream, per_datagram, period)

    def _emit(self, stream: _Stream, n: int, period: float) -> None:
        """Produce the next ``n`` records of ``stream`` and send them (lock held)."""
        assert self._sock is not None
        plan = self.faults
        packed: list[bytes] = []
        extra: list[bytes] = []  # datagrams sent after this one (malformed injections)
        for _ in range(n):
            if stream.remaining is not None and stream.remaining <= 0:
                break
            seq = (stream.index + 1) % _WRAP
            if stream.faulty:
                pause = next((d for s, d in plan.silence if s == seq and s not in self._silences_done), None)
                if pause is not None:
                    # Nothing leaves the sensor for `pause` s, whatever it is asked meanwhile (a
                    # pulled cable); this request's numbering then continues where it stopped.
                    self._silences_done.add(seq)
                    self.injected["silences"] += 1
                    self._mute_until = time.monotonic() + pause
                    break
            t = stream.t0 + stream.index * period
            stream.index += 1
            if stream.remaining is not None:
                stream.remaining -= 1
            rec = self._record(seq, t, stream.faulty and seq in plan.error)
            if not stream.faulty:
                packed.append(rec)
                continue
            if seq in plan.drop:
                self.injected["dropped"] += 1
                continue
            if seq in plan.reorder:
                if self._held is None:
                    self._held = rec
                    self.injected["reordered"] += 1
                    continue
            packed.append(rec)
            if self._held is not None and rec is not self._held:
                packed.append(self._held)
                self._held = None
            if seq in plan.duplicate:
                packed.append(rec)
                self.injected["duplicated"] += 1
            if seq in plan.malformed:
                extra.append(b"\x12\x34" + bytes(35))
                self.injected["malformed"] += 1
        if stream.remaining is not None and stream.remaining <= 0:
            self._end_stream()
        self._send(stream.addr, packed, n)
        for d in extra:
            self._sock.sendto(d, stream.addr)
            self.sent["datagrams"] += 1

    def _send(self, addr: tuple[str, int], packed: list[bytes], per_datagram: int) -> None:
        assert self._sock is not None
        send_ns = time.time_ns()
        stall = self._stall
        for i in range(0, len(packed), per_datagram):
            chunk = packed[i:i + per_datagram]
            if stall is not None:  # the link holds it until the stall ends
                self._held_out.append((b"".join(chunk), addr, len(chunk)))
                stall.records_held += len(chunk)
                self.injected["held_records"] += len(chunk)
            else:
                try:
                    self._sock.sendto(b"".join(chunk), addr)
                except OSError:
                    self.sent["send_errors"] += 1
                    continue
                self.sent["datagrams"] += 1
                self.sent["records"] += len(chunk)
                if self._stall_tail():
                    self.stalls[-1].records_after += len(chunk)
            for r in chunk:
                self._log.append((r, send_ns))  # decoded on demand: the send path stays short
                self._log_request.append(self._honoured)

    def _stall_tail(self) -> bool:
        """The last stall was released but the sensor has not yet acted on the held commands."""
        if not self.stalls:
            return False
        last = self.stalls[-1]
        return last.t_release is not None and not last.done and self._honoured == last.request_before

    def _record(self, seq: int, t: float, error: bool) -> bytes:
        """One 36-byte record for the sample due at monotonic time ``t``."""
        if time.monotonic() < self._frozen_until:
            raw = self._last_raw  # frozen: the same counts again, sequence numbers go on
            w = self.raw_to_si(raw)
        else:
            w = self.wrench_at(t - self.t_power)
            sf, st = self.noise_std
            if sf or st:
                g = self._rng.gauss
                w = tuple(w[i] + g(0.0, sf if i < 3 else st) for i in range(6))  # type: ignore[assignment]
            if self._spike is not None:
                w = tuple(a + b for a, b in zip(w, self._spike, strict=True))  # type: ignore[assignment]
                self._spike = None
            raw = self.counts_of(w)
            self._last_raw = raw
        status = self.base_status
        if any(abs(w[i]) > self.ranges[i] for i in range(6)):
            status |= BIT_FT_OUT_OF_RANGE | BIT_ERROR
        if self.latched:
            status |= BIT_MONITOR_LATCHED
        if error:
            status |= BIT_ERROR | BIT_SIMULATED_ERROR
            self.injected["errors"] += 1
        counts = [min(_I32_MAX, max(_I32_MIN, raw[i] - self.bias_counts[i])) for i in range(6)]
        ft = math.floor((t - self.t_power) * self.internal_rate_hz) % _WRAP
        return _REC.pack(seq, ft, status & 0xFFFFFFFF, *counts)

    # --- HTTP ----------------------------------------------------------------------------------
    def page(self, path: str) -> bytes | None:
        """The body of one calibration page, or None for an unknown path."""
        if path in self.http_pages:
            return self.http_pages[path]
        fcode = FORCE_UNIT_N[self.force_units][0]
        tcode = TORQUE_UNIT_NM[self.torque_units][0]
        fpu = FORCE_UNIT_N[self.force_units][1]
        tpu = TORQUE_UNIT_NM[self.torque_units][1]
        mr = ";".join(f"{self.ranges[i] / (fpu if i < 3 else tpu):g}" for i in range(6))
        if path == "/netftapi2.xml":
            rows = [
                ("setcfgsel", "0"), ("prodname", self.product_name), ("cfgnam", "stand-in"),
                ("cfgcalsel", "0"), ("cfgfu", str(fcode)), ("scfgfu", self.force_units),
                ("cfgtu", str(tcode)), ("scfgtu", self.torque_units),
                ("cfgcpf", str(self.counts_per_force)), ("cfgcpt", str(self.counts_per_torque)),
                ("cfgmr", mr), ("comrdte", "Enabled"), ("comrdtrate", f"{self.rate_hz:g}"),
                ("comrdtbsiz", str(self.buffer_size)), ("runstat", "00000000"),
            ]
            root = "netFTApi"
        elif path == "/netftcalapi.xml":
            rows = [
                ("calsn", "FT-STANDIN"), ("calpn", self.product_name), ("calfu", str(fcode)),
                ("scalfu", self.force_units), ("caltu", str(tcode)), ("scaltu", self.torque_units),
                ("calmr", mr), ("calcpf", str(self.counts_per_force)),
                ("calcpt", str(self.counts_per_torque)),
            ]
            root = "netftCalibration"
        else:
            return None
        body = "".join(f"<{k}>{_xml_escape(v)}</{k}>" for k, v in rows)
        return f'<?xml version="1.0" encoding="utf-8"?>\n<{root}>{body}</{root}>\n'.encode()

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        standin = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                path = self.path.split("?", 1)[0]
                standin.sent["http_requests"] += 1
                body = standin.page(path) if standin.http_enabled else None
                if standin.http_status != 200 or body is None:
                    code = standin.http_status if standin.http_status != 200 else 404
                    self.send_response(code)
                    self.send_header("Content-Length", "0")
                    self.end_headers()
                    return
                self.send_response(200)
                self.send_header("Content-Type", "text/xml")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: object) -> None:
                pass  # quiet: tests read counters, not access logs

        return Handler


def _xml_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _int_set(text: str) -> frozenset[int]:
    return frozenset(int(x) for x in text.split(",") if x.strip()) if text else frozenset()


def _silences(items: list[str]) -> tuple[tuple[int, float], ...]:
    out = []
    for item in items:
        seq, _, dur = item.partition(":")
        out.append((int(seq), float(dur)))
    return tuple(out)


def _stall_schedule(items: list[str]) -> list[tuple[float, float, float]]:
    """--stall AT:MS[:ACT_MS] items as (at s, hold s, act delay s), in time order."""
    out = []
    for item in items:
        parts = item.split(":")
        if len(parts) not in (2, 3):
            raise ValueError(f"{item!r}: want AT:MS or AT:MS:ACT_MS")
        at, ms = float(parts[0]), float(parts[1])
        act = float(parts[2]) if len(parts) == 3 else 5.0
        if at < 0 or ms <= 0 or act < 0:
            raise ValueError(f"{item!r}: AT >= 0, MS > 0, ACT_MS >= 0")
        out.append((at, ms / 1000.0, act / 1000.0))
    return sorted(out)


def _play_stalls(standin: AtiStandIn, stalls: list[tuple[float, float, float]],
                 stop: threading.Event) -> None:
    """Run the --stall schedule, timed from the first honoured stream request."""
    while not stop.is_set() and not standin.sent["stream_requests"]:
        stop.wait(0.01)
    t0 = time.monotonic()
    for at, hold, act in stalls:
        if stop.wait(max(0.0, t0 + at - time.monotonic())):
            return
        while standin.stalls and not standin.stalls[-1].done and not stop.is_set():
            stop.wait(0.01)  # one stall at a time
        standin.stall(hold, act_delay_s=act)


def build_parser() -> argparse.ArgumentParser:
    """Command line of ``hrc-sim-ati``."""
    p = argparse.ArgumentParser(prog="hrc-sim-ati", description="ATI Net F/T / Axia80 stand-in (RDT + HTTP)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--rdt-port", type=int, default=49152, help="UDP port (0: any free one; default 49152)")
    p.add_argument("--http-port", type=int, default=0, help="HTTP port (0: any free one)")
    p.add_argument("--rate", type=float, default=7812.0, help="RDT output rate, Hz (<= 8000)")
    p.add_argument("--buffer-size", type=int, default=1, help="records per datagram in buffered mode (1-40)")
    p.add_argument("--cpf", type=int, default=1_000_000, help="counts per force unit")
    p.add_argument("--cpt", type=int, default=1_000_000, help="counts per torque unit")
    p.add_argument("--force-units", default="N", choices=sorted(FORCE_UNIT_N))
    p.add_argument("--torque-units", default="Nm", choices=sorted(TORQUE_UNIT_NM))
    p.add_argument("--wrench", default="0,0,0,0,0,0", help="constant Fx,Fy,Fz,Tx,Ty,Tz in N and N m")
    p.add_argument("--noise", type=float, nargs=2, default=(0.0, 0.0), metavar=("N", "NM"),
                   help="noise standard deviation, force N and torque N m")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drop", default="", help="rdt_sequence numbers to drop, comma separated")
    p.add_argument("--duplicate", default="", help="rdt_sequence numbers to send twice")
    p.add_argument("--reorder", default="", help="rdt_sequence numbers to send after the next record")
    p.add_argument("--error", default="", help="rdt_sequence numbers with the error bits set")
    p.add_argument("--malformed", default="", help="send a 37-byte datagram after these rdt_sequence numbers")
    p.add_argument("--silence", action="append", default=[], metavar="SEQ:SECONDS",
                   help="pause the stream before SEQ for SECONDS (repeatable)")
    p.add_argument("--lose-starts", type=int, default=0, help="ignore the first N stream requests")
    p.add_argument("--stall", action="append", default=[], metavar="AT:MS[:ACT_MS]",
                   help="AT s after the first stream request, hold the link for MS ms (burst at the "
                        "end, held commands acted on ACT_MS ms later, default 5); repeatable")
    p.add_argument("--no-http", action="store_true", help="answer every HTTP request with 404")
    p.add_argument("--send-log", metavar="FILE",
                   help="at exit, write (rdt_sequence u32, ft_sequence u32, send time_ns u64) per sent "
                        "record, little-endian")
    p.add_argument("--log-records", type=int, default=65536, help="records remembered for --send-log")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hrc-sim-ati``: run the stand-in until SIGTERM/SIGINT."""
    args = build_parser().parse_args(argv)
    try:
        w = tuple(float(x) for x in args.wrench.split(","))
        if len(w) != 6:
            raise ValueError("--wrench needs six numbers")
        plan = FaultPlan(drop=_int_set(args.drop), duplicate=_int_set(args.duplicate),
                         reorder=_int_set(args.reorder), error=_int_set(args.error),
                         malformed=_int_set(args.malformed), silence=_silences(args.silence),
                         lose_starts=args.lose_starts)
        standin = AtiStandIn(
            host=args.host, rdt_port=args.rdt_port, http_port=args.http_port, rate_hz=args.rate,
            buffer_size=args.buffer_size, counts_per_force=args.cpf, counts_per_torque=args.cpt,
            force_units=args.force_units, torque_units=args.torque_units, wrench_at=constant(w),  # type: ignore[arg-type]
            noise_std=tuple(args.noise), seed=args.seed, faults=plan, http_enabled=not args.no_http,
            log_records=args.log_records)
    except ValueError as exc:
        print(f"hrc-sim-ati: {exc}", file=sys.stderr)
        return 2
    try:
        stalls = _stall_schedule(args.stall)
    except ValueError as exc:
        print(f"hrc-sim-ati: --stall: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    standin.start()
    if stalls:
        threading.Thread(target=_play_stalls, args=(standin, stalls, stop), name="ati-stalls",
                         daemon=True).start()
    print(json.dumps({"event": "ready", "rdt_port": standin.rdt_port, "http_port": standin.http_port}),
          flush=True)
    try:
        stop.wait()
    finally:
        standin.stop()
    if args.send_log:
        with open(args.send_log, "wb") as f:
            for seq, ft, _st, _c, ns in standin.sent_records():
                f.write(struct.pack("<IIQ", seq, ft, ns))
    print(json.dumps({"event": "stopped", "sent": dict(standin.sent), "injected": dict(standin.injected),
                      "stalls": [dataclasses.asdict(r) for r in standin.stalls]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
