"""Live view in Foxglove: the cell's traffic served by foxglove-sdk's WebSocket server.

``hrc foxglove --connect ENDPOINT --zenoh FILE --port PORT`` (or ``hrc up --foxglove PORT``) opens
a read-only Zenoh session (the monitor's credentials: the access-control list lets it subscribe and
ask for health, nothing else), and serves on ``ws://127.0.0.1:PORT`` the same channels, schemas and
JSON as a recording (recording.Transcoder), the derived frame transforms and 3D scene
included; every live parameter change (hrc param set) also as a foxglove.Log line on
``hrc/<cell>/foxglove/parameters`` (who, what, old, new), and a change of the supervisor's walls
redraws them where it now enforces them. It never publishes into the cell: the server offers no
client publishing, services or parameters, and the session only subscribes and queries health.

Zenoh callbacks only append to a bounded queue (the oldest sample goes first when it is full, and
is counted); one thread transcodes and hands records to the server. A channel is advertised when
its first sample arrives; JSON is made only for channels a client subscribes to.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh

from common.bus import Stopper, zenoh_config
from common.messages import DEFAULT_CELL, Keys
from hrc import argcheck, findcell
from recording import LOG_SCHEMA, PARAMETERS, FileSettings, SceneParams, Transcoder, load_scene

if TYPE_CHECKING:
    import foxglove  # imported when a view starts: every `hrc` command need not load it

QUEUE_MAX = 100_000  # samples waiting for the transcoding thread
HEALTH_PERIOD_S = 1.0  # the cell's health queried this often (each reply is a message)
SAMPLE, ALIVE, GONE = 0, 1, 2
HOST = "127.0.0.1"  # the server listens on loopback only: reach it from elsewhere through SSH


class ChannelSink(Transcoder):
    """Transcoded records onto foxglove-sdk channels of one context, one channel per topic."""

    def __init__(self, cell: str, context: foxglove.Context, scene: SceneParams | None = None) -> None:
        super().__init__(FileSettings(), cell, scene)
        self.context = context
        self.channels: dict[str, foxglove.Channel] = {}
        # advertised from the start, so that a Log panel can subscribe before the first change
        self._channel(self.prefix + PARAMETERS, LOG_SCHEMA)

    def _channel(self, topic: str, schema: str) -> foxglove.Channel:
        ch = self.channels.get(topic)
        if ch is None:
            import foxglove

            sch = foxglove.Schema(name=schema, encoding="jsonschema", data=self._schema_bytes[schema])
            ch = self.channels[topic] = foxglove.Channel(topic, schema=sch, message_encoding="json",
                                                         context=self.context, metadata={"cell": self.cell})
        return ch

    def _wants(self, topic: str, schema: str) -> bool:
        return self._channel(topic, schema).has_sinks()

    def _add(self, topic: str, schema: str, data: bytes, log_ns: int, publish_ns: int, seq: int) -> None:
        self._channel(topic, schema).log(data, log_time=log_ns)
        self.stats.messages += 1


class LiveView:
    """One cell's key space, subscribed read-only, served on a Foxglove WebSocket server."""

    def __init__(self, session: zenoh.Session, cell: str, port: int, scene: SceneParams | None = None,
                 host: str = HOST) -> None:
        import foxglove

        self.keys = Keys(cell)
        self.session = session
        self.context = foxglove.Context()
        self.sink = ChannelSink(cell, self.context, scene)
        self.queue: collections.deque = collections.deque(maxlen=QUEUE_MAX)
        self.drops = 0
        self.errors = 0
        self.last_error = ""
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.server = foxglove.start_server(name=f"hrc cell {cell}", host=host, port=port, capabilities=[],
                                            context=self.context)
        self._decls: list = []
        self._thread = threading.Thread(target=self._drain, name="foxglove-live", daemon=True)
        self._thread.start()
        self._decls.append(session.declare_subscriber(self.keys.all, self._on_sample))
        self._decls.append(session.liveliness().declare_subscriber(self.keys.alive_all, self._on_alive,
                                                                   history=True))
        self._health = threading.Thread(target=self._query_health, name="foxglove-health", daemon=True)
        self._health.start()

    @property
    def port(self) -> int:
        """The port the server listens on (the one asked for, or the one the OS gave for 0)."""
        return self.server.port

    def _push(self, item: tuple) -> None:
        if len(self.queue) == self.queue.maxlen:
            self.drops += 1
        self.queue.append(item)
        self._wake.set()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._push((SAMPLE, str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        kind = ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE
        self._push((kind, str(sample.key_expr), b"", time.time_ns()))

    def _on_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._push((SAMPLE, str(reply.ok.key_expr), reply.ok.payload.to_bytes(), time.time_ns()))

    def _query_health(self) -> None:
        while not self._stop.wait(HEALTH_PERIOD_S):
            with contextlib.suppress(zenoh.ZError):
                self.session.get(self.keys.health_all, self._on_reply, timeout=HEALTH_PERIOD_S)

    def _drain(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(0.1)
            self._wake.clear()
            while self.queue:
                kind, key, payload, recv_ns = self.queue.popleft()
                try:
                    if kind == SAMPLE:
                        self.sink.write(key, payload, recv_ns)
                    else:
                        self.sink.write_liveliness(key, kind == ALIVE, recv_ns)
                except Exception as exc:  # a bad sample must not end the view
                    self.errors += 1
                    self.last_error = f"{key}: {exc!r}"

    def close(self) -> None:
        """Undeclare, stop the threads and the server."""
        self._stop.set()
        self._wake.set()
        for d in self._decls:
            with contextlib.suppress(zenoh.ZError):
                d.undeclare()
        self._thread.join(2.0)
        self._health.join(2.0)
        self.server.stop()


def start(session: zenoh.Session, cell: str, port: int, scene_from: str | Path | None = None) -> LiveView:
    """The live view for ``hrc up --foxglove PORT``: its own session, the run's walls; prints where."""
    scene, warning = load_scene(scene_from) if scene_from else (SceneParams(), "")
    view = LiveView(session, cell, port, scene)
    print(f"hrc: Foxglove live view on ws://{HOST}:{view.port} (Open connection -> Foxglove WebSocket; "
          f"layout deploy/foxglove/hrc-cell.json){'; ' + warning if warning else ''}")
    return view


def run(args: argparse.Namespace) -> int:
    """``hrc foxglove``: serve a running cell until SIGINT or SIGTERM."""
    run_dir = findcell.apply(args, "hrc foxglove")
    if run_dir is not None and args.scene is None and (Path(run_dir) / "cell.yaml").is_file():
        args.scene = str(Path(run_dir) / "cell.yaml")  # the run's walls, payload and mount, by default
    try:
        Keys(args.cell)
    except ValueError as exc:
        print(f"hrc foxglove: --cell: {exc}", file=sys.stderr)
        return 2
    try:
        session = zenoh.open(zenoh_config(args.zenoh, args.connect, None, args.mode))
    except zenoh.ZError as exc:
        print(f"hrc foxglove: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 2
    stopper = Stopper().install()
    try:
        try:
            view = start(session, args.cell, args.port, args.scene)
        except RuntimeError as exc:  # the port is taken
            print(f"hrc foxglove: cannot serve on {HOST}:{args.port}: {exc}", file=sys.stderr)
            return 2
        try:
            while not stopper.wait(5.0):
                if view.drops or view.errors:
                    print(f"hrc foxglove: {view.drops} samples dropped (queue full), {view.errors} "
                          f"errors{': ' + view.last_error if view.last_error else ''}", file=sys.stderr)
        finally:
            view.close()
    finally:
        session.close()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc foxglove`` to the umbrella command."""
    p = sub.add_parser("foxglove", help="serve a running cell to Foxglove (WebSocket, read-only)",
                       description=__doc__)
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="the cell's router, e.g. tls/10.0.0.2:7447")
    p.add_argument("--zenoh", metavar="FILE", type=argcheck.existing_file,
                   help="Zenoh config with the monitor's credentials "
                   "(e.g. deploy/zenoh/monitor.json5, or <run dir>/zenoh/monitor.json5 of an hrc up run)")
    p.add_argument("--cell", default=None, help=f"the cell's name (default {DEFAULT_CELL})")
    p.add_argument("--mode", choices=("peer", "client"), default="client")
    findcell.add_options(p)
    p.add_argument("--port", type=argcheck.port, default=8765,
                   help="WebSocket port on 127.0.0.1 (default 8765)")
    p.add_argument("--scene", metavar="FILE",
                   help="the cell spec (cell.yaml), for the walls, payload and sensor mount in 3D "
                        "(default with --run or a live run found: that run's cell.yaml)")
    p.set_defaults(func=run)
