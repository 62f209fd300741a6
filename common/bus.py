"""The thin layer every service shell shares: Zenoh session options, latest-value boxes,
liveliness, a health queryable, structured logs and signal handling.

Nothing here knows a control law; it only wires one to the middleware (ros2_controllers keeps the
same split between the rule and the controller shell).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

import msgspec
import numpy as np
import zenoh
import zenoh.ext

from common.messages import DEFAULT_CELL, Health, Keys, decode_or_none, encode

T = TypeVar("T")
S = TypeVar("S")


def add_common_args(parser: argparse.ArgumentParser, *, default_cell: str = DEFAULT_CELL) -> None:
    """The options every service takes (docs/ARCHITECTURE.md, the command line every service takes)."""
    parser.add_argument("--config", metavar="FILE", help="YAML configuration (defaults if absent)")
    parser.add_argument("--cell", default=default_cell, help="cell name: keys live under hrc/<cell>/")
    parser.add_argument("--zenoh", metavar="FILE", help="Zenoh configuration (json5)")
    parser.add_argument(
        "--connect", metavar="ENDPOINT", action="append", default=[],
        help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    parser.add_argument(
        "--listen", metavar="ENDPOINT", action="append", default=[],
        help="Zenoh endpoint to listen on (repeatable)",
    )
    parser.add_argument(
        "--mode", choices=("peer", "client", "router"), default=None,
        help="Zenoh mode (default: the --zenoh file's, else peer)",
    )


def zenoh_config(
    zenoh_file: str | None = None,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    mode: str | None = None,
) -> zenoh.Config:
    """A Zenoh config from an optional json5 file plus explicit endpoints.

    Multicast scouting is off unless the file turns it on: a cell connects to the endpoints it is
    given, never to whatever else answers on the network.
    """
    conf = zenoh.Config.from_file(zenoh_file) if zenoh_file else zenoh.Config()
    if not zenoh_file:
        conf.insert_json5("scouting/multicast/enabled", "false")
    if mode:
        conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return conf


def open_session(args: argparse.Namespace) -> zenoh.Session:
    """Open a Zenoh session from parsed common args."""
    return zenoh.open(zenoh_config(args.zenoh, args.connect, args.listen, args.mode))


def open_when_ready(conf: zenoh.Config, timeout: float, stop: threading.Event | None = None,
                    every_s: float = 0.1) -> zenoh.Session | None:
    """A Zenoh session, retried while its router starts (a TLS router takes a while on a busy
    machine); the last ZError once ``timeout`` s pass, None if ``stop`` is set first."""
    deadline = time.monotonic() + timeout
    stop = stop if stop is not None else threading.Event()
    while not stop.is_set():
        try:
            return zenoh.open(conf)
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            stop.wait(every_s)
    return None


HISTORY_S = 10.0
"""Seconds of the dataflow each publisher keeps for late joiners. A recorder restarted after a kill -9
was back within about 2.5 s on a quiet machine (issue 8), so it finds everything it missed, its lost
open chunk too; on a 2-core machine at load 15-20 its restart took up to 25 s (bench/RESULTS.md)."""
CYCLE_RATE_MAX_HZ = 250.0  # the RSI cycle at its fastest (4 ms): robot/state, command, approved
WRENCH_RATE_MAX_HZ = 1000.0  # the sensor rate the wrench cache is sized for (faster: a shorter window)
LOG_HISTORY = 1000
"""Log lines each service keeps for late joiners (its start-up lines are the first hundred or so)."""


def declare_history_publisher(session: zenoh.Session, key: str, *, rate_hz: float,
                              history_s: float = HISTORY_S, **qos: object) -> zenoh.ext.AdvancedPublisher:
    """A publisher that also keeps its last ``history_s`` seconds (``rate_hz`` x ``history_s``
    samples) in a zenoh-ext cache, which a late or restarted subscriber queries.

    Zenoh-ext's advanced publisher: puts go out as on a plain publisher (plain subscribers see no
    difference), each with a sequence number, and a copy goes into a bounded cache that answers
    history queries on ``<key>/@adv/pub/...``; a liveliness token there lets advanced subscribers
    find it. The cache is bounded by count, so memory stays flat. bench/bench_history.py measures
    its cost on a 4 ms publisher. Late joiners read them with common.history.LateJoiner.
    """
    samples = max(1, math.ceil(rate_hz * history_s))
    return zenoh.ext.declare_advanced_publisher(
        session, key, cache=zenoh.ext.CacheConfig(max_samples=samples),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=None),
        publisher_detection=True, **qos)  # type: ignore[arg-type]  # QoS keywords forwarded as given; zenoh checks them


def inline(callback: Callable[[zenoh.Sample], None]) -> zenoh.handlers.Callback:
    """A Zenoh callback that runs on Zenoh's own thread (no hand-off to a Python thread).

    zenoh-python hands a plain callable to a helper thread through a channel ("indirect"); on a
    control path that costs a thread wake-up per sample. Inline callbacks must only decode and
    store, or do the one short computation the cycle needs.
    """
    return zenoh.handlers.Callback(callback, indirect=False)


def enter_realtime(priority: int | None, cpu: int = -1) -> str:
    """SCHED_FIFO for the calling thread (and Zenoh's threads one step below), CPU pinning if asked.

    ``priority`` None asks for no real-time scheduling (pinning only). Returns what happened, for
    the log; where the OS refuses (no CAP_SYS_NICE or rtprio limit) the process carries on at
    normal priority and says so.
    """
    notes = []
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
            notes.append(f"pinned to CPU {cpu}")
        except OSError as exc:
            notes.append(f"CPU pinning refused ({exc.strerror}); carrying on")
    if priority is None:
        return "; ".join(notes) or "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        others = realtime_helpers(priority - 1)
        notes.append(f"SCHED_FIFO {priority}, {others} other threads at {priority - 1}")
    except (OSError, AttributeError) as exc:
        notes.append(
            f"SCHED_FIFO not permitted ({getattr(exc, 'strerror', exc)}); running at normal priority. "
            "Grant CAP_SYS_NICE or an rtprio limit for real-time cycles"
        )
    return "; ".join(notes)


def realtime_helpers(priority: int) -> int:
    """Put the process's other threads (Zenoh's) under SCHED_FIFO at ``priority``.

    They run the callbacks that hold the GIL for a moment; left at normal priority, one of them can be
    preempted by any other process while holding it, and the cycle thread waits on the GIL for a
    whole time slice (priority inversion through the GIL). Returns how many threads were changed.
    """
    me = threading.get_native_id()
    changed = 0
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return 0
    for tid in tids:
        if tid == me:
            continue
        try:
            if os.sched_getscheduler(tid) != os.SCHED_FIFO:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(max(1, priority)))
                changed += 1
        except OSError:  # the thread ended meanwhile, or no permission
            continue
    return changed


class LatestBox(Generic[T]):
    """Holds only the newest value: callbacks ``set``, the cycle ``get`` (never a queue).

    Assigning one attribute is atomic in CPython, so a writer thread and a reader thread need no
    lock; the reader sees either the old or the new (value, count, time) tuple, whole.
    """

    __slots__ = ("_slot",)

    def __init__(self) -> None:
        self._slot: tuple[T | None, int, int] = (None, 0, 0)

    def set(self, value: T) -> None:
        """Store a new value with its arrival time (monotonic ns)."""
        _, count, _ = self._slot
        self._slot = (value, count + 1, time.monotonic_ns())

    def get(self) -> tuple[T | None, int, int]:
        """(newest value or None, how many were set so far, monotonic ns of the last set)."""
        return self._slot


DIE_WITH_PARENT_ENV = "HRC_DIE_WITH_PARENT"
"""Set to a supervisor's PID: the process gets SIGTERM when that supervisor dies (Linux)."""
PR_SET_PDEATHSIG = 1  # prctl(2)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
STOP_SIGNAL_NUMBERS = frozenset(int(s) for s in STOP_SIGNALS)


class Stopper:
    """A stop flag that SIGTERM and SIGINT set (docker stop sends SIGTERM; PID 1 needs a handler)."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def install(self) -> Stopper:
        """Install the handlers (only from the main thread); under ``hrc up``, also stop when it
        dies, even by SIGKILL, so that no orphan goes on holding its ports and its cell's keys.

        The Python handler does nothing itself: the interpreter's C handler writes the signal
        number to a wakeup pipe and a thread of ours sets the event. ``Event.set()`` inside the
        handler could deadlock: the handler runs in the main thread between two bytecodes, possibly
        while that thread holds the same event's lock (inside ``wait``), and then no later signal
        could stop the process either (an orphan after a SIGKILLed hrc up sat like that)."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handle)
        self._watch_wakeups()
        parent = os.environ.get(DIE_WITH_PARENT_ENV, "")
        if parent.isdigit():
            try:
                ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
            except (OSError, AttributeError):  # not Linux: the supervisor's own clean-up has to do
                pass
            if os.getppid() != int(parent):  # it died before we could ask
                self.event.set()
        return self

    def _watch_wakeups(self) -> None:
        """Route the C handler's wakeup bytes to a thread that sets the event (see install)."""
        r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        threading.Thread(target=self._read_wakeups, args=(r,), name="stop-signals", daemon=True).start()

    def _read_wakeups(self, fd: int) -> None:
        while True:
            try:
                data = os.read(fd, 64)
            except InterruptedError:
                continue
            if not data:
                return
            if any(b in STOP_SIGNAL_NUMBERS for b in data):
                self.event.set()

    def _handle(self, signum: int, frame: object) -> None:
        """Nothing here (see install): installing it keeps SIGTERM from killing the process at once."""

    @property
    def stopped(self) -> bool:
        """True once a stop was asked for."""
        return self.event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Sleep until stopped or ``timeout`` seconds; True if stopped."""
        return self.event.wait(timeout)


class Log:
    """Structured logs: one JSON object per line on stderr, and on the cell's log key if given."""

    def __init__(self, service: str,
                 publisher: zenoh.Publisher | zenoh.ext.AdvancedPublisher | None = None) -> None:
        self.service = service
        self.publisher = publisher

    def __call__(self, level: str, event: str, **fields: object) -> None:
        """Log one event, e.g. ``log("warn", "stale_command", ipoc=123)``."""
        rec = {"t": round(time.time(), 6), "service": self.service, "level": level, "event": event}
        rec.update(fields)
        line = json.dumps(rec, default=str)
        print(line, file=sys.stderr, flush=True)
        if self.publisher is not None:
            with contextlib.suppress(Exception):  # a log line must never break a cycle
                self.publisher.put(line.encode())


class LatencyWindow:
    """The last ``keep`` latencies of one kind, in ms: O(1) to add inside a cycle (one store into a
    preallocated array), percentiles only when asked. The one latency statistic of every service."""

    __slots__ = ("n", "values")

    def __init__(self, keep: int) -> None:
        if keep < 1:
            raise ValueError("a latency window keeps at least one value")
        self.values = np.zeros(keep)
        self.n = 0  # added since the last clear (the window holds the last min(n, keep))

    def add(self, ms: float) -> None:
        """One latency, ms."""
        self.values[self.n % self.values.shape[0]] = ms
        self.n += 1

    def clear(self) -> None:
        """Forget what was added (a window per health period)."""
        self.n = 0

    def summary(self) -> dict[str, float]:
        """p50, p99, p99.9 and max of what the window holds and n (how many); empty: n = 0, zeros."""
        k = min(self.n, self.values.shape[0])
        if not k:
            return {"p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "n": 0.0}
        arr = self.values[:k]
        p50, p99, p999 = np.percentile(arr, (50, 99, 99.9))
        return {"p50": float(p50), "p99": float(p99), "p999": float(p999), "max": float(arr.max()),
                "n": float(k)}


class CallbackCpu:
    """CPU time a callback spends, by its thread's CPU clock around each call (two clock reads,
    about 2 us). py-spy does not see the callbacks Zenoh's threads run; this does, in place."""

    __slots__ = ("calls", "lock", "ns")

    def __init__(self) -> None:
        self.ns = 0
        self.calls = 0
        self.lock = threading.Lock()  # two Zenoh threads may run one subscription's callbacks

    def wrap(self, callback: Callable[[S], None]) -> Callable[[S], None]:
        """``callback`` with its CPU time added here (an exception still goes to the caller)."""
        clock = time.thread_time_ns

        def timed(arg: S) -> None:
            t0 = clock()
            try:
                callback(arg)
            finally:
                dt = clock() - t0
                with self.lock:
                    self.ns += dt
                    self.calls += 1

        return timed


class HealthState:
    """Counters, rates, latencies and last error of one service, answered on its health queryable.

    The one shape of health for all five services: ``counters`` is the only counter store (a cycle
    may increment ``counters[name]`` directly); ``extra`` copies a rule's own counters in on demand;
    every latency is a :class:`LatencyWindow` from :meth:`window`, summarised into ``latency_ms`` on
    each query, or by the owner's cycle in its idle slack (``summarise_on_query = False``).
    """

    def __init__(self, service: str) -> None:
        self.service = service
        self.t0 = time.monotonic()
        self.counters: dict[str, int] = {}
        self.rates_hz: dict[str, float] = {}
        self.latency_ms: dict[str, dict[str, float]] = {}
        self.last_error = ""
        self.scheduling = ""  # what the OS granted (common.runner.scheduling_now)
        self.ok = True
        self.seq = 0
        self.extra: Callable[[HealthState], None] | None = None  # refreshes fields on demand
        self.windows: dict[str, LatencyWindow] = {}
        self.summarise_on_query = True
        self.cpu: dict[str, CallbackCpu] = {}  # per callback name (Service.subscriber)

    def window(self, name: str, keep: int) -> LatencyWindow:
        """The latency window ``name`` (created on first use), reported as ``latency_ms[name]``."""
        w = self.windows.get(name)
        if w is None:
            w = self.windows[name] = LatencyWindow(keep)
        return w

    def summarise(self) -> None:
        """Every window's percentiles into ``latency_ms`` (a window with nothing yet is left out)."""
        for name, w in list(self.windows.items()):
            if w.n:
                self.latency_ms[name] = w.summary()

    def timed(self, name: str, callback: Callable[[S], None]) -> Callable[[S], None]:
        """``callback`` with its CPU time reported as ``cpu_s[name]`` (and ``calls[name]``)."""
        acct = self.cpu.get(name)
        if acct is None:
            acct = self.cpu[name] = CallbackCpu()
        return acct.wrap(callback)

    def zero(self, *names: str) -> None:
        """Declare counters at 0, so that every answer carries them (0 is counted, not missing)."""
        for name in names:
            self.counters.setdefault(name, 0)

    def count(self, name: str, n: int = 1) -> None:
        """Add ``n`` to counter ``name``."""
        self.counters[name] = self.counters.get(name, 0) + n

    def error(self, message: str) -> None:
        """Remember the last error (counted under ``errors``)."""
        self.last_error = message
        self.count("errors")

    def snapshot(self) -> Health:
        """The current Health message."""
        if self.extra is not None:
            self.extra(self)
        if self.summarise_on_query:
            self.summarise()
        self.seq += 1
        return Health(
            service=self.service,
            seq=self.seq,
            stamp_ns=time.time_ns(),
            uptime_s=time.monotonic() - self.t0,
            ok=self.ok,
            rates_hz=dict(self.rates_hz),
            counters=dict(self.counters),
            latency_ms={k: dict(v) for k, v in self.latency_ms.items()},
            last_error=self.last_error,
            scheduling=self.scheduling,
            cpu_s={"process": time.process_time(), **{k: a.ns / 1e9 for k, a in self.cpu.items()}},
            calls={k: a.calls for k, a in self.cpu.items()},
        )


@contextlib.contextmanager
def service_presence(
    session: zenoh.Session, keys: Keys, service: str, health: HealthState
) -> Iterator[Log]:
    """Declare the liveliness token, the health queryable and the log publisher of a service.

    Yields the service's Log. Everything is undeclared on exit, so peers see the token vanish.
    """

    def on_health(query: zenoh.Query) -> None:
        query.reply(keys.health(service), encode(health.snapshot()))

    token = session.liveliness().declare_token(keys.alive(service))
    queryable = session.declare_queryable(keys.health(service), on_health)
    log_pub = declare_log_publisher(session, keys, service)
    try:
        yield Log(service, log_pub)
    finally:
        undeclare(log_pub, queryable, token)


def declare_log_publisher(session: zenoh.Session, keys: Keys, service: str) -> zenoh.ext.AdvancedPublisher:
    """The service's log publisher, with a cache: a recorder or monitor that joins later still gets
    the start-up lines (the last LOG_HISTORY)."""
    return zenoh.ext.declare_advanced_publisher(
        session, keys.log(service), cache=zenoh.ext.CacheConfig(max_samples=LOG_HISTORY),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=None),
        publisher_detection=True)


def undeclare(*entities: object) -> None:
    """Undeclare Zenoh entities on the way out; one that is already gone is not an error."""
    for entity in entities:
        with contextlib.suppress(zenoh.ZError):
            entity.undeclare()  # type: ignore[attr-defined]  # every entity zenoh declares has undeclare(); its stubs share no base class that says so


def query_health(session: zenoh.Session, keys: Keys, timeout: float = 2.0) -> dict[str, Health]:
    """Every service's Health answer, by service name (undecodable answers are skipped)."""
    out: dict[str, Health] = {}
    for reply in session.get(keys.health_all, timeout=timeout):
        if reply.ok is None:
            continue
        msg = decode_or_none(reply.ok.payload.to_bytes(), Health)
        if msg is not None:
            out[msg.service] = msg
    return out


def query_one(session: zenoh.Session, key: str, payload: bytes | None = None,
              timeout: float = 2.0) -> bytes | None:
    """Send one query and return the first good reply's payload, or None if none came in time."""
    replies = session.get(key, payload=payload, timeout=timeout)
    for reply in replies:
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
    return None


def percentiles(values: list[float]) -> dict[str, float]:
    """p50, p99 and max of a list (empty: zeros), for health and summaries."""
    if not values:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0, "n": 0.0}
    s = sorted(values)
    n = len(s)

    def pick(q: float) -> float:
        return s[min(n - 1, max(0, round(q * (n - 1))))]

    return {"p50": pick(0.50), "p99": pick(0.99), "max": s[-1], "n": float(n)}


def decode_or_count(sample: zenoh.Sample, dec: msgspec.msgpack.Decoder[T], health: HealthState,
                    counter: str = "malformed") -> T | None:
    """Decode one sample's payload, or count it as malformed and return None (bad input is
    counted and dropped, and the next good one is used)."""
    try:
        return dec.decode(sample.payload.to_bytes())
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        health.count(counter)
        health.last_error = f"{counter} on {sample.key_expr}: {exc}"
        return None
