"""``hrc replay FILE.mcap [--rate R]``: a recording played back onto Zenoh, so that ``hrc monitor``,
``hrc topic`` and ``hrc foxglove`` work without hardware (like ``ros2 bag play``).

Safe by construction: by default the replay is its own Zenoh router on a loopback port (plain TCP,
no robot, nothing else on it), under a cell name of your choice (default ``replay``); monitors
connect there. It never joins a cell's router unless asked (``--connect``), and then it refuses a
cell with any service alive, never puts ``safety/approved`` (the only key robot_gw executes) nor
the supervisor's or robot_gw's liveliness, and stops at once if a robot_gw of that cell appears.
A real cell's access-control list refuses its puts anyway: no identity may publish every key.

What is played: every recorded cell message (the ``hrc.*`` channels, re-encoded as the MessagePack
the services send, stamps as recorded), log lines, liveliness tokens (declared and undeclared when
the recording says), health answers (a queryable per service answering with its newest recorded
Health). Not played: the derived ``foxglove/*`` channels (the live view derives them again) and
undecodable payloads. Timing: log times, scaled by ``--rate``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import msgspec
import zenoh

from common.bus import Stopper, zenoh_config
from common.messages import (
    ApprovedCommand,
    Health,
    Keys,
    MotionCommand,
    Reply,
    RobotState,
    SafetyStatus,
    Wrench,
    encode,
)
from core.units import NS_PER_S
from hrc import argcheck
from recording import iter_messages

DEFAULT_CELL = "replay"
DEFAULT_LISTEN = "tcp/127.0.0.1:7460"
TYPES: dict[str, type[msgspec.Struct]] = {
    f"hrc.{t.__name__}": t for t in (Wrench, RobotState, MotionCommand, ApprovedCommand, SafetyStatus,
                                     Health, Reply)
}
LEVEL_WORDS = {1: "debug", 2: "info", 3: "warn", 4: "error", 5: "fatal"}
NEVER_INTO_A_CELL = ("safety/approved", "alive/safety_walls", "alive/robot_gw")
LOOPBACK = ("127.", "[::1]", "localhost")


class Refused(Exception):
    """The replay will not start (the reason is the message)."""


def loopback_only(endpoint: str) -> None:
    """Refuse an own-router endpoint that is not on loopback (the replay's bus has no credentials)."""
    addr = endpoint.split("/", 1)[-1]
    if not addr.startswith(LOOPBACK):
        raise Refused(f"--listen {endpoint}: the replay's own router listens on loopback only")


def records(path: Path, src_prefix: str) -> Iterator[tuple[int, str, str, bytes]]:
    """(log time, key relative to the cell, schema name, JSON data) of every message to play."""
    for channel, schema, message in iter_messages(path):
        if schema is None or not channel.topic.startswith(src_prefix):
            continue
        rel = channel.topic[len(src_prefix):]
        if rel.startswith(("foxglove/", "recorder/undecodable")):
            continue
        yield message.log_time, rel, schema.name, message.data


def source_cell(path: Path) -> str:
    """The recorded cell's name: the first hrc/<cell>/ topic."""
    for channel, _schema, _message in iter_messages(path):
        parts = channel.topic.split("/")
        if len(parts) > 2 and parts[0] == "hrc":
            return parts[1]
    raise Refused(f"{path}: no hrc/<cell>/ channel in it")


class Player:
    """Puts one recording's messages on a session under another cell's keys."""

    def __init__(self, session: zenoh.Session, keys: Keys, into_cell: bool) -> None:
        self.session, self.keys, self.into_cell = session, keys, into_cell
        self.tokens: dict[str, object] = {}
        self.health: dict[str, bytes] = {}
        self.queryables: dict[str, object] = {}
        self.played = 0
        self.skipped = 0
        self.lock = threading.Lock()

    def play(self, rel: str, schema: str, data: bytes) -> None:
        """One recorded message onto the bus (or skipped, counted)."""
        if self.into_cell and rel.startswith(NEVER_INTO_A_CELL):
            self.skipped += 1
            return
        key = f"{self.keys.prefix}/{rel}"
        if schema == "hrc.Liveliness":
            alive = bool(json.loads(data).get("alive"))
            if alive and key not in self.tokens:
                self.tokens[key] = self.session.liveliness().declare_token(key)
            elif not alive and key in self.tokens:
                self.tokens.pop(key).undeclare()  # type: ignore[attr-defined]
        elif schema == "foxglove.Log":
            rec = json.loads(data)
            ts = rec.get("timestamp", {})
            line = {"t": ts.get("sec", 0) + ts.get("nsec", 0) / NS_PER_S, "service": rec.get("name", ""),
                    "level": LEVEL_WORDS.get(rec.get("level", 0), ""), "event": rec.get("message", "")}
            self.session.put(key, json.dumps(line).encode())
        elif schema == "hrc.Health":
            service = rel.rsplit("/", 1)[-1]
            with self.lock:
                self.health[service] = encode(msgspec.json.decode(data, type=Health))
            if service not in self.queryables:
                self.queryables[service] = self.session.declare_queryable(key, self._answer(service))
        elif schema in TYPES:
            self.session.put(key, encode(msgspec.json.decode(data, type=TYPES[schema])))
        else:
            self.skipped += 1
            return
        self.played += 1

    def _answer(self, service: str) -> Callable[[zenoh.Query], None]:
        key = self.keys.health(service)

        def reply(query: zenoh.Query) -> None:
            with self.lock:
                payload = self.health.get(service)
            if payload is not None:
                query.reply(key, payload)
        return reply

    def close(self) -> None:
        """Undeclare every token and queryable."""
        for t in list(self.tokens.values()) + list(self.queryables.values()):
            t.undeclare()  # type: ignore[attr-defined]
        self.tokens.clear()
        self.queryables.clear()


def check_cell_is_empty(session: zenoh.Session, keys: Keys) -> None:
    """Refuse a cell where any service is alive (a replay must never mix with a live cell)."""
    alive = [str(r.ok.key_expr) for r in session.liveliness().get(keys.alive_all, timeout=2.0)
             if r.ok is not None]
    if alive:
        raise Refused(f"cell {keys.cell!r} has live services ({', '.join(sorted(alive))}): choose another "
                      "--cell; a replay never publishes into a running cell")


def watch_for_robot(session: zenoh.Session, keys: Keys, stopper: Stopper) -> object:
    """Stop the replay at once if a robot gateway of this cell appears while it plays."""
    def on(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            print(f"hrc replay: {sample.key_expr} appeared: stopping", file=sys.stderr)
            stopper.event.set()
    return session.liveliness().declare_subscriber(keys.alive("robot_gw"), on, history=True)


def run(args: argparse.Namespace) -> int:
    """Play the file (looping with --loop) until it ends or SIGINT/SIGTERM."""
    path = Path(args.file)
    try:
        keys = Keys(args.cell)
        if args.rate <= 0:
            raise Refused("--rate must be > 0")
        src = source_cell(path)
        if args.connect:
            if not args.zenoh:
                raise Refused("--connect needs --zenoh FILE with credentials allowed to publish")
            conf = zenoh_config(args.zenoh, args.connect, [], "client")
        else:
            loopback_only(args.listen)
            conf = zenoh_config(None, None, [args.listen], "router")
    except (Refused, ValueError, OSError) as exc:
        print(f"hrc replay: {exc}", file=sys.stderr)
        return 2
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"hrc replay: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 2
    stopper = Stopper().install()
    player = Player(session, keys, into_cell=bool(args.connect))
    guard = None
    try:
        if args.connect:
            try:
                check_cell_is_empty(session, keys)
            except Refused as exc:
                print(f"hrc replay: {exc}", file=sys.stderr)
                return 3
            guard = watch_for_robot(session, keys, stopper)
            where = args.connect[0]
        else:
            where = args.listen
        print(f"hrc replay: {path} (cell {src}) as cell {keys.cell!r} on {where}, rate {args.rate:g}",
              file=sys.stderr, flush=True)
        if not args.connect:
            for cmd in (["hrc", "monitor", "--cell", keys.cell, "--connect", where, "--mode", "client"],
                        ["hrc", "foxglove", "--cell", keys.cell, "--connect", where, "--port", "8765"]):
                print(f"hrc replay: watch it: {shlex.join(cmd)}", file=sys.stderr, flush=True)
        time.sleep(args.wait)  # let watchers connect before the first message
        while not stopper.stopped:
            t0_wall, t0_log = time.monotonic(), None
            for log_ns, rel, schema, data in records(path, f"hrc/{src}/"):
                t0_log = log_ns if t0_log is None else t0_log
                delay = t0_wall + (log_ns - t0_log) / NS_PER_S / args.rate - time.monotonic()
                if delay > 0 and stopper.wait(delay):
                    break
                player.play(rel, schema, data)
            if not args.loop:
                break
        print(f"hrc replay: {player.played} messages played, {player.skipped} skipped", file=sys.stderr)
        if not stopper.stopped:
            stopper.wait(args.linger)
    finally:
        if guard is not None:
            guard.undeclare()  # type: ignore[attr-defined]
        player.close()
        session.close()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc replay`` to the umbrella command."""
    p = sub.add_parser("replay", help="play a recording back onto Zenoh (like ros2 bag play)",
                       description=__doc__)
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--rate", type=argcheck.number(0.0, 1000.0, lo_open=True), default=1.0,
                   help="speed factor (default 1: as recorded)")
    p.add_argument("--cell", default=DEFAULT_CELL, help=f"cell name to play under (default {DEFAULT_CELL})")
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="ENDPOINT",
                   help=f"the replay's own router, loopback only (default {DEFAULT_LISTEN})")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="play into this router instead (refused for a cell with live services)")
    p.add_argument("--zenoh", metavar="FILE", type=argcheck.existing_file,
                   help="with --connect: Zenoh config with credentials")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--wait", type=argcheck.number(0.0, 3600.0, "s"), default=1.0,
                   help="seconds before the first message (default 1)")
    p.add_argument("--linger", type=argcheck.number(0.0, 1e6, "s"), default=0.0,
                   help="seconds to stay up after the end (tokens and health stay answerable)")
    p.set_defaults(func=run)
