"""``hrc topic list | echo KEY | hz KEY``: the cell's key space the way ``ros2 topic`` shows topics.

Read-only (a subscriber, a liveliness query and a health query; the monitor's credentials are
enough). KEY is relative to the cell (``robot/state``, ``log/*``) or a full key (``hrc/cell1/...``).
``echo`` decodes each sample by its key (the cell's msgspec types, JSON log lines) and prints one
per line, in the cell's units (translations in mm, rotations in deg, as hrc up's summary; ``--si``:
m and rad as sent), ``--field`` for one field, ``--json`` as one JSON object per line; it exits 3
when nothing came on KEY within ``--timeout``. ``list`` exits 3 when nothing of the cell was heard.
``hz`` prints the arrival rate per window. ``--run DIR`` (an hrc up run) gives the cell, router
and credentials; without --run, --connect and --zenoh the newest live run under ./out is used.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from common.bus import Stopper, zenoh_config
from common.messages import DEFAULT_CELL, TYPE_BY_TOPIC, Health, Keys, decode_any, decoder
from core.units import MM_PER_M
from hrc import argcheck, findcell

LIST_WINDOW_S = 1.0
ECHO_TIMEOUT_S = 5.0  # echo: say so (exit 3) when nothing came on KEY within this long
EXIT_NOTHING = 3  # like hrc monitor: nothing of that cell (or on that key) was heard
COUNT = argcheck.number(0, 10**9, integer=True)  # how many messages or reports (0: no limit)


cell_arg = argcheck.parsed_by(Keys)
"""argparse type of --cell: one key chunk."""


def full_key(keys: Keys, key: str) -> str:
    """A key relative to the cell made absolute (a key starting with ``hrc/`` is taken as it is)."""
    return key if key.startswith("hrc/") else f"{keys.prefix}/{key.lstrip('/')}"


def decode_sample(keys: Keys, key: str, payload: bytes) -> tuple[str, Any]:
    """(type name, decoded value) of one sample: a Struct, a log line's dict, or raw bytes' size."""
    rel = key[len(keys.prefix) + 1:] if key.startswith(keys.prefix + "/") else key
    if rel.startswith("log/"):
        try:
            return "log", json.loads(payload)
        except (ValueError, UnicodeDecodeError):
            return "log", payload.decode("utf-8", "replace")
    kind = TYPE_BY_TOPIC.get(rel) or (Health if rel.startswith("health/") else None)
    try:
        msg = decoder(kind).decode(payload) if kind else decode_any(payload)
        return type(msg).__name__, msg
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        return "undecodable", {"size": len(payload), "error": str(exc)}


# Six-vectors in m and rad (common/messages.py) shown in the cell's units, as hrc up's summary does:
# translation in mm, rotation in deg (per second for a velocity). Field -> its unit's name.
POSE_UNITS, RATE_UNITS = "mm, deg", "mm/s, deg/s"
CELL_UNITS: dict[str, dict[str, str]] = {
    "RobotState": {"pose": POSE_UNITS, "last_step": POSE_UNITS, "commanded": POSE_UNITS},
    "MotionCommand": {"delta": POSE_UNITS, "velocity": RATE_UNITS},
    "ApprovedCommand": {"delta": POSE_UNITS, "plan": POSE_UNITS},
}
OTHER_UNITS: dict[str, dict[str, str]] = {"Wrench": {"force": "N", "torque": "N m"}}


def _six(v: object) -> object:
    """x y z (m) and three angles (rad) -> mm and deg; anything else as it is."""
    if isinstance(v, list | tuple) and len(v) == 6 and all(isinstance(x, int | float) for x in v):
        return ([round(float(x) * MM_PER_M, 4) for x in v[:3]]
                + [round(math.degrees(float(x)), 5) for x in v[3:]])
    if isinstance(v, list | tuple):
        return [_six(x) for x in v]
    return v


def in_cell_units(kind: str, data: object) -> tuple[object, dict[str, str]]:
    """A decoded message's plain data with its m/rad six-vectors in mm and deg; and the units of the
    fields it changed or knows (field -> unit), for the reader."""
    units = {**CELL_UNITS.get(kind, {}), **OTHER_UNITS.get(kind, {})}
    if not isinstance(data, dict) or kind not in CELL_UNITS:
        return data, units
    return {k: _six(v) if k in CELL_UNITS[kind] else v for k, v in data.items()}, units


def pick_field(data: object, path: str) -> object:
    """``a.b.0`` of a message's plain data; KeyError naming what is there when it is not."""
    for part in path.split("."):
        if isinstance(data, dict) and part in data:
            data = data[part]
        elif isinstance(data, list) and part.lstrip("-").isdigit() and -len(data) <= int(part) < len(data):
            data = data[int(part)]
        else:
            have = ", ".join(map(str, data)) if isinstance(data, dict) else f"{type(data).__name__}"
            raise KeyError(f"no field {part!r} (there: {have})")
    return data


def echo_line(keys: Keys, key: str, payload: bytes, as_json: bool, field: str | None = None,
              si: bool = False) -> str:
    """One sample as one line, in the cell's units (mm, deg) unless ``si``; ``field``: only that one."""
    kind, value = decode_sample(keys, key, payload)
    rel = key[len(keys.prefix) + 1:] if key.startswith(keys.prefix + "/") else key
    data = msgspec.to_builtins(value) if isinstance(value, msgspec.Struct) else value
    units: dict[str, str] = {}
    if not si:
        data, units = in_cell_units(kind, data)
    if field:
        try:
            data = pick_field(data, field)
        except KeyError as exc:
            data = {"error": exc.args[0]}
        units = {f: u for f, u in units.items() if field.split(".")[0] == f}
    if as_json:
        return json.dumps({"key": key, "type": kind, "message": data, **({"units": units} if units else {})},
                          separators=(",", ":"), default=str)
    said = f"  [{'; '.join(f'{f}: {u}' for f, u in units.items())}]" if units else ""
    return f"{rel}: {kind} {json.dumps(data, default=str)}{said}"


class Rate:
    """Arrival times of one key, for ``hz`` and ``list``: rate, and min/max/std of the period."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.times: list[float] = []
        self.total = 0

    def add(self, t: float) -> None:
        with self.lock:
            self.times.append(t)
            self.total += 1

    def take(self) -> list[float]:
        """The arrival times since the last take."""
        with self.lock:
            out, self.times = self.times, self.times[-1:]
        return out

    @staticmethod
    def figures(times: list[float]) -> dict[str, float] | None:
        """rate (Hz), and period min/max/std (s) of a list of arrival times (None with fewer than 2)."""
        if len(times) < 2:
            return None
        periods = [b - a for a, b in itertools.pairwise(times)]
        mean = sum(periods) / len(periods)
        std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
        return {"rate_hz": 1.0 / mean if mean > 0 else math.inf, "min_s": min(periods), "max_s": max(periods),
                "std_s": std, "window": len(periods)}


def open_session(args: argparse.Namespace) -> zenoh.Session:
    """A session from the common options (client mode when an endpoint is given)."""
    mode = args.mode or ("client" if args.connect else None)
    return zenoh.open(zenoh_config(args.zenoh, args.connect, [], mode))


def cmd_list(args: argparse.Namespace, session: zenoh.Session, keys: Keys, out: Callable[[str], None]) -> int:
    """Every key heard within the window, with type, count and rate; the alive services; health keys."""
    seen: dict[str, tuple[str, Rate]] = {}
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        key = str(s.key_expr)
        with lock:
            if key not in seen:
                seen[key] = (decode_sample(keys, key, s.payload.to_bytes())[0], Rate())
        seen[key][1].add(time.monotonic())

    tokens: set[str] = set()

    def on_token(s: zenoh.Sample) -> None:
        name = str(s.key_expr).rsplit("/", 1)[-1]
        with lock:
            (tokens.add if s.kind == zenoh.SampleKind.PUT else tokens.discard)(name)

    sub = session.declare_subscriber(keys.all, on_sample)
    live = session.liveliness().declare_subscriber(keys.alive_all, on_token, history=True)
    time.sleep(args.window)
    sub.undeclare()
    live.undeclare()
    with lock:
        alive = sorted(tokens)
    health = sorted(str(r.ok.key_expr) for r in session.get(keys.health_all, timeout=1.0) if r.ok is not None)
    rows = []
    for key in sorted(seen):
        kind, rate = seen[key]
        fig = Rate.figures(rate.take())
        rows.append({"key": key, "type": kind, "count": rate.total,
                     "rate_hz": round(fig["rate_hz"], 1) if fig else None})
    nothing = not rows and not alive and not health
    if nothing:  # never a silent 0: say what was looked for, and where
        print(f"hrc topic list: nothing of cell {keys.cell!r} heard in {args.window:g} s (no key, no alive "
              "service, no health answer): is the cell running, is --cell right? (an hrc up run: --run DIR)",
              file=sys.stderr)
    if args.json:
        out(json.dumps({"cell": keys.cell, "window_s": args.window, "topics": rows, "alive": alive,
                        "queryables": health}))
        return EXIT_NOTHING if nothing else 0
    if nothing:
        return EXIT_NOTHING
    out(f"cell {keys.cell}: {len(rows)} keys heard in {args.window:g} s; alive: {', '.join(alive) or 'none'}")
    for r in rows:
        rate = f"{r['rate_hz']:9.1f} Hz" if r["rate_hz"] is not None else f"{'-':>12}"
        out(f"  {r['key']:<44} {r['type']:<16} {rate}")
    for h in health:
        out(f"  {h:<44} {'Health (query)':<16}")
    return 0


def cmd_echo(args: argparse.Namespace, session: zenoh.Session, keys: Keys, out: Callable[[str], None],
             stopper: Stopper) -> int:
    """Print every sample on KEY until stopped (or ``--count`` samples)."""
    done = threading.Event()
    count = [0]
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        with lock:
            if done.is_set():
                return
            out(echo_line(keys, str(s.key_expr), s.payload.to_bytes(), args.json, args.field, args.si))
            count[0] += 1
            if args.count and count[0] >= args.count:
                done.set()

    heard: set[str] = set()  # every key of the cell heard meanwhile: the hint when KEY has nothing

    def on_any(s: zenoh.Sample) -> None:
        key = str(s.key_expr)
        if key not in heard:
            with lock:
                heard.add(key)

    key = full_key(keys, args.key)
    sub = session.declare_subscriber(key, on_sample)
    every = session.declare_subscriber(keys.all, on_any) if args.timeout else None
    t0 = time.monotonic()
    try:
        while not done.wait(0.1) and not stopper.stopped:
            if every is not None and count[0] == 0 and time.monotonic() - t0 >= args.timeout:
                with lock:
                    others = sorted(k[len(keys.prefix) + 1:] for k in heard)
                hint = f"; heard meanwhile: {', '.join(others[:12])}" if others else \
                    f"; nothing of cell {keys.cell!r} at all (is it running, is --cell right?)"
                print(f"hrc topic echo: nothing published on {key} within {args.timeout:g} s{hint}",
                      file=sys.stderr)
                return EXIT_NOTHING
            if every is not None and count[0]:
                every.undeclare()
                every = None
    finally:
        sub.undeclare()
        if every is not None:
            every.undeclare()
    return 0


def cmd_hz(args: argparse.Namespace, session: zenoh.Session, keys: Keys, out: Callable[[str], None],
           stopper: Stopper) -> int:
    """Print the arrival rate on KEY every window until stopped (or ``--count`` windows)."""
    rate = Rate()
    sub = session.declare_subscriber(full_key(keys, args.key), lambda s: rate.add(time.monotonic()))
    windows = 0
    try:
        while not stopper.wait(args.window):
            fig = Rate.figures(rate.take())
            if fig is None:
                out(f"{args.key}: no new messages")
            elif args.json:
                out(json.dumps({"key": full_key(keys, args.key), **fig}))
            else:
                out(f"{args.key}: average rate {fig['rate_hz']:.1f} Hz  min {fig['min_s'] * 1e3:.2f} ms "
                    f"max {fig['max_s'] * 1e3:.2f} ms  std dev {fig['std_s'] * 1e3:.3f} ms  "
                    f"window {fig['window']}")
            windows += 1
            if args.count and windows >= args.count:
                break
    finally:
        sub.undeclare()
    return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch ``hrc topic`` to list, echo or hz."""
    findcell.apply(args, "hrc topic")
    try:
        keys = Keys(args.cell)
    except ValueError as exc:
        print(f"hrc topic: --cell: {exc}", file=sys.stderr)
        return 2
    try:
        session = open_session(args)
    except zenoh.ZError as exc:
        print(f"hrc topic: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 2

    def out(line: str) -> None:
        print(line, flush=True)

    stopper = Stopper().install()
    try:
        if args.action == "list":
            return cmd_list(args, session, keys, out)
        if args.action == "echo":
            return cmd_echo(args, session, keys, out, stopper)
        return cmd_hz(args, session, keys, out, stopper)
    except BrokenPipeError:  # `hrc topic echo ... | head`
        return 0
    finally:
        session.close()


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="the cell's router, e.g. tls/127.0.0.1:7447")
    p.add_argument("--zenoh", metavar="FILE", type=argcheck.existing_file,
                   help="Zenoh config with credentials (the monitor's will do)")
    p.add_argument("--cell", default=None, type=cell_arg, help=f"the cell's name (default {DEFAULT_CELL})")
    p.add_argument("--mode", choices=("peer", "client"), default=None)
    findcell.add_options(p)
    p.add_argument("--json", action="store_true", help="JSON, one object per line")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc topic`` to the umbrella command."""
    p = sub.add_parser("topic", help="list, echo and time the cell's keys (like ros2 topic)",
                       description=__doc__)
    acts = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    ls = acts.add_parser("list", help="every key heard, with type and rate, and the alive services")
    _common(ls)
    ls.add_argument("--window", type=argcheck.positive_seconds, default=LIST_WINDOW_S,
                    help="seconds to listen (default 1)")
    ec = acts.add_parser("echo", help="print each message on KEY, decoded, one per line")
    _common(ec)
    ec.add_argument("key", metavar="KEY", help="e.g. robot/state, safety/status, log/*")
    ec.add_argument("-n", "--count", type=COUNT, default=0, help="stop after this many messages")
    ec.add_argument("--field", metavar="NAME[.NAME]", help="print only this field, e.g. pose or pose.0")
    ec.add_argument("--si", action="store_true", help="m and rad as sent, not the cell's mm and deg")
    ec.add_argument("--timeout", type=argcheck.number(0, 1e6, "s"), default=ECHO_TIMEOUT_S, metavar="S",
                    help=f"exit 3 if nothing came on KEY within S s (default {ECHO_TIMEOUT_S:g}; 0: wait)")
    hz = acts.add_parser("hz", help="the arrival rate on KEY")
    _common(hz)
    hz.add_argument("key", metavar="KEY")
    hz.add_argument("--window", type=argcheck.positive_seconds, default=1.0,
                    help="seconds per report (default 1)")
    hz.add_argument("-n", "--count", type=COUNT, default=0, help="stop after this many reports")
    for q in (p, ls, ec, hz):
        q.set_defaults(func=run)
