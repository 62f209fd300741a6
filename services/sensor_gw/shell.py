"""sensor_gw's shell: the calibration, the RDT stream's socket and cycle, tare queries, health.

The cycle is: sleep until the publish time (tick.py: just before the robot's next state is due,
once per robot cycle), drain the socket (every datagram with its kernel arrival time), one
:meth:`Processor.drain` call, publish (one message per cycle with every record since the last).
Around it: start the stream (0x0002, sample_count 0) and re-send the start while no record comes
(a lost start, a silent sensor); answer tare queries; stop the stream (0x0000) on exit. The rule
(counts, conversion, bias, batching) is services/sensor_gw/gateway.py's Processor.
"""

from __future__ import annotations

import contextlib
import math
import queue
import socket
import time

import zenoh

from common import bus
from common.bus import HealthState, Log, Stopper
from common.messages import Reply, encode
from common.runner import Refusal, Service
from common.udp import ANC_SIZE, kernel_arrival_ns, stamp_arrivals
from core.units import MS_PER_NS, NS_PER_S
from services.sensor_gw.config import SensorGwConfig
from services.sensor_gw.gateway import Histogram, Processor
from services.sensor_gw.netft import Calibration, NetFtError, calibration_from_config, read_calibration
from services.sensor_gw.rdt import (
    CMD_SET_SOFTWARE_BIAS,
    CMD_START_REALTIME,
    CMD_STOP,
    encode_request,
)
from services.sensor_gw.sockstat import read_drops
from services.sensor_gw.tick import PublishClock

SHARE_WINDOW_NS = 200_000_000  # window of the published-share check behind health ok (0.2 s)
MAX_DATAGRAMS_PER_DRAIN = 4096  # bounds one drain so tare queries and silence checks still run
RECV_BYTES = 65536
EXIT_NO_CALIBRATION = 3  # no calibration could be had (it is never guessed)


class StartError(Refusal):
    """The gateway cannot start safely without a calibration; the message says why and what to do."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason, EXIT_NO_CALIBRATION)


def obtain_calibration(cfg: SensorGwConfig, log: Log, stopper: Stopper) -> Calibration:
    """Counts per unit from the sensor's web server, else from the config; never guessed."""
    errors: list[str] = []
    cal: Calibration | None = None
    for attempt in range(cfg.http_attempts):
        try:
            cal = read_calibration(cfg.sensor_host, cfg.http_port, cfg.http_timeout_s)
            break
        except NetFtError as exc:
            errors.append(str(exc))
            log("warn", "calibration_read_failed", attempt=attempt + 1, error=str(exc))
            if attempt + 1 < cfg.http_attempts and stopper.wait(0.2 * (attempt + 1)):
                break
    fallback: Calibration | None = None
    if cfg.counts_per_force is not None:
        try:
            fallback = calibration_from_config(cfg.counts_per_force, cfg.counts_per_torque or 0.0,
                                               cfg.force_units or "", cfg.torque_units or "")
        except NetFtError as exc:
            raise StartError(f"config calibration refused: {exc}") from None
    if cal is None and fallback is None:
        raise StartError(
            f"cannot read counts per unit from http://{cfg.sensor_host}:{cfg.http_port}/netftapi2.xml "
            f"({errors[-1] if errors else 'stopped'}); refusing to publish. To run without the sensor's "
            "web server, set counts_per_force, counts_per_torque, force_units and torque_units "
            "in the config.")
    if cal is not None and fallback is not None:
        same = (math.isclose(cal.counts_per_n, fallback.counts_per_n, rel_tol=1e-9)
                and math.isclose(cal.counts_per_nm, fallback.counts_per_nm, rel_tol=1e-9))
        if not same:
            raise StartError(
                f"the config says {fallback.counts_per_n:g} counts/N and "
                f"{fallback.counts_per_nm:g} counts/N m, "
                f"the sensor says {cal.counts_per_n:g} and {cal.counts_per_nm:g}: refusing to choose; "
                "fix or remove the config values")
    chosen = cal if cal is not None else fallback
    assert chosen is not None
    return chosen


class SensorGateway:
    """The shell around one Processor: socket, start/restart/stop, tare queries, health."""

    def __init__(self, svc: Service, cfg: SensorGwConfig, cal: Calibration) -> None:
        self.svc, self.cfg, self.cal, self.keys = svc, cfg, cal, svc.keys
        self.health, self.log, self.stopper = svc.health, svc.log, svc.stopper
        health, keys = svc.health, svc.keys
        self.proc = Processor(cal, cfg)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if cfg.socket_rcvbuf_bytes:  # the kernel caps it at net.core.rmem_max without a word
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, cfg.socket_rcvbuf_bytes)
        self.rcvbuf = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)  # as granted (Linux: x2)
        self.kernel_drops = -1  # datagrams dropped on this socket by the kernel; -1 = not measurable
        addr = socket.getaddrinfo(cfg.sensor_host, cfg.rdt_port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        self.sock.connect(addr)  # only the sensor's datagrams are accepted by the kernel
        stamp_arrivals(self.sock)
        self.sock.setblocking(False)
        period, lead = round(cfg.publish_period_s * NS_PER_S), round(cfg.publish_lead_s * NS_PER_S)
        self.clock = PublishClock(period, lead)
        self.ages = Histogram()  # ms from the newest record's arrival to its message's put, this window
        self.tare_queries: queue.SimpleQueue[zenoh.Query] = queue.SimpleQueue()
        self.start_requests = 0
        self.restarts = 0
        self.send_errors = 0
        self.silences = 0
        self.streaming = False  # records are arriving
        self.share_low = False  # the last SHARE_WINDOW_NS published < min_published_share of the sensor's
        self.share = 1.0  # published / numbered over the last share window (1.0 before any record)
        self.share_lows = 0  # windows that went low (events)
        self.last_rx_ns = 0
        self.last_start_ns = 0
        self.times = Histogram()  # per-sample processing times of this health window
        self.window: dict[str, object] = {}
        self._window_mark = (0, 0, 0, 0)  # health window: start ns, records, published, numbered
        self._share_mark = (0, 0, 0)  # share window: start ns, numbered, published
        self.publisher = svc.publisher(  # late joiners get the last seconds
            keys.wrench, rate_hz=bus.WRENCH_RATE_MAX_HZ, express=True, priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.DROP)
        svc.queryable(keys.tare, self.tare_queries.put)
        svc.subscriber(keys.robot_state, self._on_state)  # its arrival times only: the robot's cycle
        health.extra = self._refresh

    def _on_state(self, _sample: zenoh.Sample) -> None:
        self.clock.state_arrived(time.monotonic_ns())

    def send(self, command: int) -> None:
        """Send one RDT request to the sensor (a send error is counted, the loop retries)."""
        try:
            self.sock.send(encode_request(command, 0))
        except OSError as exc:
            self.send_errors += 1
            self.health.last_error = f"send {command:#06x}: {exc}"

    def start_stream(self, now_ns: int) -> None:
        """(Re)send the start request: rdt_sequence restarts at 1 on the sensor."""
        self.send(CMD_START_REALTIME)
        self.start_requests += 1
        self.last_start_ns = now_ns
        self.proc.restart()

    def run(self) -> None:
        """The cycle, until SIGTERM/SIGINT: sleep until the publish time, drain, publish, answer
        tares, watch; the stream is stopped on the way out."""
        cfg = self.cfg
        now = time.monotonic_ns()
        self._window_mark = (now, 0, 0, 0)
        self._share_mark = (now, 0, 0)
        self.start_stream(now)
        self.log("info", "start_requested", sensor=cfg.sensor_host, port=cfg.rdt_port, rcvbuf=self.rcvbuf,
                 product=self.cal.product_name, counts_per_n=self.cal.counts_per_n,
                 counts_per_nm=self.cal.counts_per_nm, calibration=self.cal.source)
        scheduling = self.svc.enter_cycle()  # the runner's policy: SCHED_FIFO if asked, gc frozen
        if cfg.realtime:
            self.log("info", "scheduling", detail=scheduling)
        last = time.monotonic_ns()
        try:
            while not self.stopper.stopped:
                due = self.clock.due(last)
                wait = due - time.monotonic_ns()
                if wait > 0 and self.stopper.wait(wait / NS_PER_S):
                    break
                last = time.monotonic_ns()
                self._drain_socket()
                if not self.tare_queries.empty():
                    self._answer_tares()
                self._watch(time.monotonic_ns())
        finally:
            self.send(CMD_STOP)
            self.log("info", "stream_stopped", records=self.proc.records, published=self.proc.published)
            self.sock.close()  # the publisher and the tare queryable: undeclared by the runner

    def _drain_socket(self) -> None:
        """Read what the socket holds (at most MAX_DATAGRAMS_PER_DRAIN, each with its kernel arrival
        time), one drain, publish the messages (every new record since the last drain)."""
        proc, sock, publisher = self.proc, self.sock, self.publisher
        t0 = time.perf_counter_ns()
        batch: list[tuple[bytes, int]] = []
        for _ in range(MAX_DATAGRAMS_PER_DRAIN):
            try:
                data, anc, _flags, _addr = sock.recvmsg(RECV_BYTES, ANC_SIZE)
            except BlockingIOError:
                break
            except ConnectionRefusedError:  # ICMP port unreachable from an earlier send
                continue
            batch.append((data, kernel_arrival_ns(anc)))
        if not batch:
            return
        before = proc.records
        for msg in proc.drain(batch):
            publisher.put(encode(msg))
            self.ages.add((time.time_ns() - msg.recv_ns) * MS_PER_NS)
        self.times.add((time.perf_counter_ns() - t0) * MS_PER_NS)
        if proc.records > before:
            self.last_rx_ns = time.monotonic_ns()
            if not self.streaming:
                self.streaming = True
                self.health.ok = True
                self.log("info", "streaming", start_requests=self.start_requests,
                         follows_robot=self.clock.following(self.last_rx_ns))

    def _watch(self, now: int) -> None:
        """Between two drains: silence and restart, the published share, the health window."""
        cfg, proc = self.cfg, self.proc
        if self.streaming and now - self.last_rx_ns > cfg.silence_timeout_s * NS_PER_S:
            self.streaming = False
            self.health.ok = False
            self.silences += 1
            self.log("warn", "silence", after_s=round((now - self.last_rx_ns) / NS_PER_S, 4))
        if not self.streaming and now - self.last_start_ns >= cfg.start_retry_s * NS_PER_S:
            if self.last_rx_ns:
                self.restarts += 1
            self.start_stream(now)
        share_start, share_numbered, share_published = self._share_mark
        if now - share_start >= SHARE_WINDOW_NS:
            self._check_share(proc.stats.numbered - share_numbered, proc.published - share_published)
            self._share_mark = (now, proc.stats.numbered, proc.published)
        window_start, window_records, window_published, window_numbered = self._window_mark
        if now - window_start >= cfg.health_window_s * NS_PER_S:
            span = (now - window_start) / NS_PER_S
            self.window = {
                "received_hz": (proc.records - window_records) / span,
                "published_hz": (proc.published - window_published) / span,
                "sensor_hz": (proc.stats.numbered - window_numbered) / span,
                "processing": self.times.summary(),
                "age": self.ages.summary(),
                "cycle_ms": self.clock.cycle() * MS_PER_NS if self.clock.following(now) else 0.0,
            }
            self._window_mark = (now, proc.records, proc.published, proc.stats.numbered)
            drops = read_drops(self.sock)
            self.kernel_drops = -1 if drops is None else drops
            self.svc.keep_realtime()  # threads Zenoh started since
            self.times = Histogram()
            self.ages = Histogram()

    def _check_share(self, numbered: int, published: int) -> None:
        """Health is not ok while far fewer records are published than the sensor numbered."""
        if numbered <= 0:
            return  # nothing from the sensor: silence handles that
        self.share = published / numbered
        low = self.share < self.cfg.min_published_share
        if low and not self.share_low:
            self.share_lows += 1
            self.log("warn", "published_share_low", share=round(self.share, 3), numbered=numbered,
                     published=published, threshold=self.cfg.min_published_share)
        elif self.share_low and not low:
            self.log("info", "published_share_ok", share=round(self.share, 3))
        self.share_low = low

    def _answer_tares(self) -> None:
        """Answer pending tare queries between two drains (the bias changes only here)."""
        while not self.tare_queries.empty():
            query = self.tare_queries.get()
            mode = query.parameters.get("mode") or self.cfg.tare_mode
            if mode == "software":
                reply = self.proc.tare_software()
            elif mode == "sensor":
                self.send(CMD_SET_SOFTWARE_BIAS)
                reply = self.proc.sensor_bias_sent()
            elif mode == "clear":
                reply = self.proc.clear_bias()
            else:
                reply = Reply(ok=False, detail=f"unknown tare mode {mode!r} (software, sensor, clear)")
            self.log("info" if reply.ok else "warn", "tare", mode=mode, ok=reply.ok, detail=reply.detail)
            with contextlib.suppress(zenoh.ZError):
                query.reply(self.keys.tare, encode(reply))
            query.drop()

    def _refresh(self, health: HealthState) -> None:
        """Copy the counters into the health answer (runs on a Zenoh thread, reads only)."""
        p, s = self.proc, self.proc.stats
        health.counters.update(
            records=p.records, datagrams=p.datagrams, published=p.published, malformed=p.malformed,
            invalid=p.invalid, messages=p.messages, lost=s.lost, duplicate=s.duplicate,
            reordered=s.reordered, stale=s.stale, resyncs=s.resyncs, tares=p.tares,
            old_stream=s.old_stream, superseded=s.superseded, numbered=s.numbered, runs=s.runs_seen,
            ft_jumps=s.ft_jumps, ft_repeats=s.ft_repeats, unanswered_starts=s.unanswered_starts,
            share_lows=self.share_lows,
            kernel_drops=self.kernel_drops, rcvbuf_bytes=self.rcvbuf,
            start_requests=self.start_requests, restarts=self.restarts, silences=self.silences,
            send_errors=self.send_errors, last_status=p.last_status, biased=int(p.biased),
        )
        w = self.window
        if w:
            health.rates_hz.update(received=float(w["received_hz"]), published=float(w["published_hz"]),
                                   sensor=float(w["sensor_hz"]))
            health.latency_ms["processing"] = dict(w["processing"])  # type: ignore[arg-type]
            health.latency_ms["age"] = dict(w["age"])  # type: ignore[arg-type]
            health.rates_hz["robot_cycle"] = 1000.0 / float(w["cycle_ms"]) if w["cycle_ms"] else 0.0
        health.ok = self.streaming and not self.share_low
        health.counters["published_share_pct"] = round(100 * self.share)  # over the last 0.2 s
        if self.streaming and self.share_low:
            health.last_error = (f"published {self.share:.0%} of the sensor's records over the last "
                                 f"0.2 s (< {self.cfg.min_published_share:.0%})")
        if p.last_error and not health.last_error:
            health.last_error = p.last_error
