"""``hrc monitor``: watch a running cell from any host: rates, latencies, intention, walls, safety.

A read-only Zenoh subscriber on ``hrc/<cell>/**`` plus liveliness and health queries. It never
publishes on the cell's keys, so running it cannot move the robot.

Exit codes, like ``hrc health``: 0 every service alive and answering ok; 1 the cell was seen but a
service is not alive, not ok or did not answer; 2 cannot reach the router (address, plain tcp on a
TLS link, missing or wrong credentials, certificates: one line on stderr); 3 nothing of that cell
was seen (no token, no message, no health answer: is --cell right?). With --once the verdict is
the snapshot's; live, it is the last snapshot's when Ctrl-C or SIGTERM ends the monitor.

The force-sample to approval latency is taken from the messages' own stamps (ApprovedCommand
``stamp_ns``, set by safety_walls when it approved, minus ``wrench_recv_ns``, set by sensor_gw when
the sample arrived), not from when the monitor got the message: the network to the monitor is
not part of it. Across hosts the two stamps come from two clocks (keep them synchronised, PTP or
chrony). The arrival age at the monitor is shown apart, labelled as such.

The robot's motion is read from robot/state: TCP speed over the last SPEED_STATES states (by
robot_gw's packet arrival stamps), the running counts of states and of braking states (a step
robot_gw made without an approval). ``--json`` without ``--once`` prints one snapshot per line
every ``--interval`` seconds until stopped, for scripts that follow the cell (scripts/compose-check.sh).

Live parameter changes (hrc param set: the controller's law parameters, the supervisor's limits and
walls) are shown newest last, who, what, old, new and when: the ones made since the monitor started
and the last ones the services' history caches still hold (common.history.LateJoiner; ten each).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import threading
import time
from collections import deque

import msgspec
import zenoh

from common.bus import Stopper, percentiles, query_health, undeclare, zenoh_config
from common.history import LateJoiner
from common.messages import (
    DEFAULT_CELL,
    SERVICES,
    ApprovedCommand,
    Health,
    Intention,
    Keys,
    MotionCommand,
    ParamChange,
    RobotState,
    SafetyStatus,
    Zone,
    decode_any,
)
from core.units import DEG_PER_RAD, MM_PER_M, MS_PER_S, NS_PER_MS, NS_PER_S
from core.vectors import AXES
from hrc import argcheck, findcell
from hrc.tools.topic import cell_arg

RATE_WINDOW_S = 2.0
SPEED_STATES = 25  # robot/state samples the speed is taken over (0.1 s at 4 ms)
PARAM_CHANGES_SHOWN = 8  # the most recent parameter changes kept and shown
HEALTH_TIMEOUT_S = 3.0  # --once: how long the health query waits for all five (it ends when all answered)
EXIT_OK, EXIT_UNHEALTHY, EXIT_UNREACHABLE, EXIT_NO_CELL = 0, 1, 2, 3
E2E_SOURCE = "message stamps: ApprovedCommand.stamp_ns (safety_walls) - wrench_recv_ns (sensor_gw)"
ARRIVAL_SOURCE = "arrival at this monitor - wrench_recv_ns (includes the network to the monitor)"
OLD_STAMP_MS = 10_000.0
"""A sample stamped longer than this before it reached the monitor is no age of a live cell: a replay
keeps its recording's stamps, a history sample was kept, or this host's clock is off. Counted apart."""


class CellView:
    """What the monitor knows of the cell, updated from Zenoh callbacks."""

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self.lock = threading.Lock()
        self.arrivals: dict[str, deque[float]] = {}
        self.command: MotionCommand | None = None
        self.status: SafetyStatus | None = None
        self.alive: set[str] = set()
        self.health: dict[str, Health] = {}
        self.e2e_ms: deque[float] = deque(maxlen=5000)  # from the messages' own stamps
        self.arrival_ms: deque[float] = deque(maxlen=5000)  # age of the sample at this monitor
        self.old_stamps = 0  # approvals stamped over OLD_STAMP_MS away from their arrival here
        self.messages = 0
        self.malformed = 0
        self.robot_states = 0
        self.braking_states = 0
        self.robot_last: RobotState | None = None
        self.robot_last_at = 0.0
        self.robot_track: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=SPEED_STATES + 1)
        self.param_changes: list[ParamChange] = []  # newest last, at most PARAM_CHANGES_SHOWN
        self._param_dec = msgspec.msgpack.Decoder(ParamChange)

    def on_param_change(self, sample: zenoh.Sample) -> None:
        """A parameter change, live or from a history cache (the LateJoiner keeps out repeats)."""
        try:
            change = self._param_dec.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            with self.lock:
                self.malformed += 1
            return
        with self.lock:
            self.param_changes.append(change)
            self.param_changes.sort(key=lambda c: c.stamp_ns)
            del self.param_changes[:-PARAM_CHANGES_SHOWN]

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Count and keep the newest of each message kind."""
        key = str(sample.key_expr)
        topic = key[len(self.keys.prefix) + 1:]
        now = time.monotonic()
        if topic.startswith("log/"):
            return
        if topic == "ft/wrench":  # shown as a rate only: counted, not decoded (half of all messages)
            with self.lock:
                self._arrived(topic, now)
                self.messages += 1
            return
        try:
            msg = decode_any(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            with self.lock:
                self.malformed += 1
            return
        with self.lock:
            self._arrived(topic, now)
            if isinstance(msg, RobotState):
                self.robot_states += 1
                self.braking_states += msg.braking
                self.robot_last, self.robot_last_at = msg, now
                self.robot_track.append((msg.recv_ns or msg.stamp_ns, msg.pose[0:3]))
            elif isinstance(msg, MotionCommand):
                self.command = msg
            elif isinstance(msg, SafetyStatus):
                self.status = msg
            elif isinstance(msg, ParamChange):
                pass  # kept by on_param_change (live and cached, without repeats)
            elif isinstance(msg, ApprovedCommand) and msg.wrench_recv_ns:
                self.e2e_ms.append((msg.stamp_ns - msg.wrench_recv_ns) / NS_PER_MS)
                age_ms = (time.time_ns() - msg.wrench_recv_ns) / NS_PER_MS
                if abs(age_ms) <= OLD_STAMP_MS:
                    self.arrival_ms.append(age_ms)
                else:
                    self.old_stamps += 1
            self.messages += 1

    def _arrived(self, topic: str, now: float) -> None:
        """Stamp an arrival on ``topic`` (call under the lock); snapshot() drops those older than
        RATE_WINDOW_S, each once, so that its rate is a length."""
        self.arrivals.setdefault(topic, deque(maxlen=20000)).append(now)

    def on_alive(self, sample: zenoh.Sample) -> None:
        """Liveliness: PUT is alive, DELETE is gone."""
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)

    def poll_health(self, session: zenoh.Session, timeout: float = 1.0) -> None:
        """Ask every service's health queryable once."""
        answers = query_health(session, self.keys, timeout)
        with self.lock:
            self.health.update(answers)

    def snapshot(self) -> dict:
        """Plain data for --json and for the live table."""
        now = time.monotonic()
        with self.lock:
            # counting 20,000 stamps per topic here stalled the receive callbacks for milliseconds four
            # times a second; dropping the old ones leaves the window's count as the length
            for q in self.arrivals.values():
                while q and now - q[0] > RATE_WINDOW_S:
                    q.popleft()
            rates = {t: round(len(q) / RATE_WINDOW_S, 1) for t, q in sorted(self.arrivals.items())}
            cmd, st = self.command, self.status
            out = {
                "cell": self.keys.cell,
                "alive": {s: s in self.alive for s in SERVICES},
                "rates_hz": rates,
                "e2e_latency_ms": list(self.e2e_ms),  # percentiles below, outside the lock
                "e2e_latency_source": E2E_SOURCE,
                "arrival_age_ms": list(self.arrival_ms),
                "arrival_age_source": ARRIVAL_SOURCE,
                "arrival_age_left_out": self.old_stamps,
                "messages": self.messages,
                "intention": (
                    {a: Intention(i).name.lower() for a, i in zip(AXES, cmd.intention, strict=False)}
                    if cmd else {}
                ),
                "velocity": dict(zip(AXES, cmd.velocity, strict=True)) if cmd else {},
                "safety": (
                    {"ok": st.ok, "latched": st.latched, "reasons": list(st.reasons),
                     "zones": {a: Zone(z).name.lower() for a, z in zip(AXES, st.zones, strict=False)},
                     "approved": st.approved, "vetoed": st.vetoed}
                    if st else None
                ),
                "robot": self._robot(now),
                "health": {s: msgspec.to_builtins(h) for s, h in sorted(self.health.items())},
                "parameter_changes": [
                    {**msgspec.to_builtins(c),
                     "at": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(c.stamp_ns / NS_PER_S))
                     + f".{c.stamp_ns // NS_PER_MS % 1000:03d}Z"}
                    for c in self.param_changes],
                "malformed": self.malformed,
            }
        out["e2e_latency_ms"] = percentiles(out["e2e_latency_ms"])
        out["arrival_age_ms"] = percentiles(out["arrival_age_ms"])
        return out

    def _robot(self, now: float) -> dict:
        """The robot's motion as robot/state shows it (call under the lock)."""
        st = self.robot_last
        out: dict = {"states": self.robot_states, "braking_states": self.braking_states}
        if st is None:
            return out
        speed = None
        if len(self.robot_track) >= 2:
            (t0, p0), (t1, p1) = self.robot_track[0], self.robot_track[-1]
            if t1 > t0:
                speed = round(math.dist(p0, p1) / ((t1 - t0) / NS_PER_S), 5)
        out.update({"ipoc": st.ipoc, "pose": list(st.pose), "braking": st.braking, "speed_mps": speed,
                    "age_s": round(now - self.robot_last_at, 3)})
        return out


def render(snap: dict) -> object:
    """A rich renderable of one snapshot."""
    from rich.console import Group
    from rich.table import Table

    svc = Table(title=f"cell {snap['cell']}: services")
    for col in ("service", "alive", "ok", "last error"):
        svc.add_column(col)
    for s, alive in snap["alive"].items():
        h = snap["health"].get(s, {})
        alive_txt = "yes" if alive else "[red]NO[/red]"
        svc.add_row(s, alive_txt, str(h.get("ok", "?")), h.get("last_error", "")[:60])
    rates = Table(title="rates (Hz)")
    rates.add_column("key")
    rates.add_column("rate", justify="right")
    for k, v in snap["rates_hz"].items():
        rates.add_row(k, f"{v:.1f}")
    axes = Table(title="axes (the controller's newest command)")
    for col in ("axis", "intention", "velocity (mm/s, deg/s)", "zone"):
        axes.add_column(col)
    zones = (snap["safety"] or {}).get("zones", {})
    for i, a in enumerate(AXES):
        v = snap["velocity"].get(a, 0.0) * (MM_PER_M if i < 3 else DEG_PER_RAD)  # the JSON keeps m/s, rad/s
        axes.add_row(a, snap["intention"].get(a, "-"), f"{v:+.1f}", zones.get(a, "-"))
    safety = snap["safety"]
    if safety is None:
        line = "[red]no safety heartbeat[/red]"
    else:
        state = "ok" if safety["ok"] else "[yellow]holding[/yellow]"
        if safety["latched"]:
            state = "[red]LATCHED[/red]"
        line = f"safety: {state}  reasons: {', '.join(safety['reasons']) or '-'}"
    e2e, age = snap["e2e_latency_ms"], snap["arrival_age_ms"]
    lat = (f"force-sample to approval (stamps of sensor_gw and safety_walls): p50 {e2e['p50']:.2f} ms, "
           f"p99 {e2e['p99']:.2f} ms" if e2e.get("n") else "force-sample to approval: not measured")
    seen = (f"age at this monitor (adds the network): p50 {age['p50']:.2f} ms, p99 {age['p99']:.2f} ms"
            if age.get("n") else "")
    if snap.get("arrival_age_left_out"):
        seen += (f"{'; ' if seen else 'age at this monitor: '}{snap['arrival_age_left_out']} approvals "
                 f"stamped over {OLD_STAMP_MS / 1000:.0f} s from their arrival left out (a replay keeps its "
                 "recording's stamps; else this host's clock is off)")
    parts: list = [svc, rates, axes, line, lat, seen]
    changes = snap.get("parameter_changes") or []
    if changes:
        params = Table(title="parameter changes (newest last)")
        for col in ("when (UTC)", "service", "parameter", "old", "new", "by"):
            params.add_column(col)
        for c in changes:
            params.add_row(c["at"][11:23], c["service"], c["name"], f"{c['old']:.10g}", f"{c['new']:.10g}",
                           c["by"] or "-")
        parts.append(params)
    return Group(*parts, verdict(snap)[1])


def verdict(snap: dict) -> tuple[int, str]:
    """(exit code, one line) for a snapshot: see the module's docstring."""
    alive = [s for s, up in snap["alive"].items() if up]
    if not alive and not snap["messages"] and not snap["health"]:
        return EXIT_NO_CELL, (f"cell {snap['cell']!r}: nothing seen (no service alive, no message, no health "
                              "answer): is --cell right?")
    missing = [s for s in SERVICES if not snap["alive"].get(s)]
    unhealthy = [s for s in SERVICES if s not in snap["health"] or not snap["health"][s].get("ok", False)]
    if missing or unhealthy:
        parts = ([f"not alive: {', '.join(missing)}"] if missing else []) + \
                ([f"no ok health answer: {', '.join(unhealthy)}"] if unhealthy else [])
        return EXIT_UNHEALTHY, f"cell {snap['cell']!r}: " + "; ".join(parts)
    return EXIT_OK, f"cell {snap['cell']!r}: all {len(SERVICES)} services alive and ok"


def open_monitor_session(args: argparse.Namespace) -> zenoh.Session | str:
    """A client session linked to the cell's router, or why there is none (one line)."""
    try:
        conf = zenoh_config(args.zenoh, args.connect, [], (args.mode or "client") if args.connect else None)
        # keep trying for a while (a loaded router or a slow TLS handshake), then give up with a line
        conf.insert_json5("connect/timeout_ms", str(int(args.connect_timeout * MS_PER_S)))
    except (zenoh.ZError, OSError, ValueError) as exc:
        return f"cannot read the Zenoh config {args.zenoh}: {_one_line(exc)}"
    where = ", ".join(args.connect) or f"the endpoints of {args.zenoh or 'the default config'}"
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        return (f"cannot reach the router at {where}: {_one_line(exc)} (check the address, tls/ rather "
                "than tcp/, the credentials and the certificates)")
    if not session.info.routers_zid() and not session.info.peers_zid():
        session.close()
        return f"no link to a router or peer at {where} (check the address, credentials and certificates)"
    return session


def _one_line(exc: BaseException) -> str:
    """The error's text on one line, without the Rust source location Zenoh appends."""
    return re.sub(r"\s+at \S+:\d+\.?$", "", " ".join(str(exc).split()))[:300]


def run(args: argparse.Namespace) -> int:
    """The monitor's main loop (or one snapshot with --once); returns the verdict's exit code."""
    # SIGINT/SIGTERM set this from the Stopper's thread, not in the handler (Event.set() in a handler
    # can deadlock against stop.wait(): common.bus.Stopper). With the handler's own set(), the
    # monitor-host container twice outlived `docker stop`'s grace in the compose check (exit 137).
    stop = Stopper().install().event
    findcell.apply(args, "hrc monitor")
    keys = Keys(args.cell)
    session = open_monitor_session(args)
    if isinstance(session, str):
        print(f"hrc monitor: {session}", file=sys.stderr)
        return EXIT_UNREACHABLE
    view = CellView(keys)
    try:
        sub = session.declare_subscriber(keys.all, view.on_sample)
        alive = session.liveliness().declare_subscriber(keys.alive_all, view.on_alive, history=True)
        changes = LateJoiner(session, keys.param_change_all, view.on_param_change, HEALTH_TIMEOUT_S).declare()
        try:
            if args.json and not args.once:
                while not stop.is_set():
                    view.poll_health(session, timeout=min(0.5, args.interval))
                    snap = view.snapshot()
                    snap["t_unix"] = round(time.time(), 3)
                    print(json.dumps(snap, default=str), flush=True)
                    stop.wait(args.interval)
            elif args.once:
                stop.wait(args.window)
                view.poll_health(session, timeout=HEALTH_TIMEOUT_S)
                snap = view.snapshot()
                if args.json:
                    print(json.dumps(snap, indent=2, default=str))
                else:
                    from rich.console import Console

                    Console().print(render(snap))
            else:
                from rich.live import Live

                with Live(render(view.snapshot()), refresh_per_second=4) as live:
                    while not stop.is_set():
                        view.poll_health(session, timeout=0.5)
                        live.update(render(view.snapshot()))
                        stop.wait(0.5)
                snap = view.snapshot()
        finally:
            changes.undeclare()
            undeclare(sub, alive)
    finally:
        session.close()
    code, line = verdict(snap)
    print(f"hrc monitor: {line}", file=sys.stderr)
    return code


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc monitor`` to the umbrella command."""
    p = sub.add_parser("monitor", help="watch a running cell (read-only)", description=__doc__)
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of the cell, e.g. tcp/10.0.0.2:7447 (repeatable)")
    p.add_argument("--cell", default=None, type=cell_arg, help=f"the cell's name (default {DEFAULT_CELL})")
    p.add_argument("--zenoh", metavar="FILE", type=argcheck.existing_file,
                   help="Zenoh configuration (json5), e.g. with credentials")
    p.add_argument("--mode", choices=("peer", "client"), default=None)
    findcell.add_options(p)
    p.add_argument("--connect-timeout", type=argcheck.positive_seconds, default=3.0, metavar="S",
                   help="seconds to keep trying to reach the router before giving up (default 3)")
    p.add_argument("--once", action="store_true", help="take one snapshot and exit")
    p.add_argument("--json", action="store_true",
                   help="print JSON for scripts: with --once one snapshot, else one line every --interval s")
    p.add_argument("--interval", type=argcheck.positive_seconds, default=0.5, metavar="S",
                   help="with --json and no --once: seconds between snapshot lines (default 0.5)")
    p.add_argument("--window", type=argcheck.positive_seconds, default=2.0,
                   help="with --once: seconds to listen (default 2)")
    p.set_defaults(func=run)
