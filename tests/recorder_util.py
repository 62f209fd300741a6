"""What the recorder tests share: MCAP file checks, a recorder process, a dataflow publisher (sample
messages: common.samples)."""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader
from mcap.records import Footer
from mcap.stream_reader import StreamReader

from common.bus import declare_history_publisher, query_one
from common.messages import Health, Keys, decode, encode
from common.samples import messages_of_every_type
from recording import iter_messages
from tests.procs import start


def start_recorder(cell: str, endpoint: str, out: Path) -> subprocess.Popen:
    """The recorder service as a process, writing under ``out``."""
    return start("services.recorder", "--cell", cell, "--connect", endpoint, "--output-dir", str(out))


def wait_health(session: zenoh.Session, keys: Keys, service: str, proc: subprocess.Popen,
                timeout: float = 30.0) -> None:
    """Until ``service`` answers its health query (its subscribers and publishers are declared)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        data = query_one(session, keys.health(service), timeout=0.5)
        if data is not None and decode(data, Health).service == service:
            return
    pytest.fail(f"{service} did not come up")


def recorded(path: Path) -> dict[str, list[dict]]:
    """Every message of a recording as JSON, by topic, in the file's order."""
    out: dict[str, list[dict]] = {}
    for channel, _schema, message in iter_messages(path):
        out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


class DataflowPublisher:
    """The five dataflow types at ``rate_hz`` each, plain (blocking) or through history publishers
    (``history_s``); keeps the (seq, stamp) it sent, by key."""

    def __init__(self, session: zenoh.Session, keys: Keys, rate_hz: float,
                 history_s: float | None = None) -> None:
        self.keys = keys
        self.rate_hz = rate_hz
        samples = messages_of_every_type(keys, 1, 1)[:5]  # the five dataflow types
        if history_s is None:
            self.pubs = {key: session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
                         for key, _ in samples}
        else:
            self.pubs = {key: declare_history_publisher(session, key, rate_hz=rate_hz, history_s=history_s)
                         for key, _ in samples}
        self.sent: dict[str, list[tuple[int, int]]] = {key: [] for key in self.pubs}
        self.seq = 0

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        """Publish for ``seconds``, or until ``until()`` is true if given (at least ``seconds``)."""
        period = 1.0 / self.rate_hz
        t_next = time.perf_counter()
        t_end = t_next + seconds
        while t_next < t_end or (until is not None and not until()):
            self.seq += 1
            stamp = time.time_ns()
            for key, msg in messages_of_every_type(self.keys, self.seq, stamp)[:5]:
                self.pubs[key].put(encode(msg))
                self.sent[key].append((self.seq, stamp))
            t_next += period
            delay = t_next - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        """Undeclare every publisher (once: a second close does nothing)."""
        for p in self.pubs.values():
            p.undeclare()
        self.pubs = {}


def assert_valid_mcap(path: Path) -> list[tuple[str, str, dict, int]]:
    """Check a finished MCAP file (CRCs, summary, footer); return (topic, schema, json, log_time)."""
    with open(path, "rb") as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    assert isinstance(records[-1], Footer), f"{path}: no footer"
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path}: no summary"
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            out.append((channel.topic, schema.name, json.loads(message.data), message.log_time))
        assert summary.statistics.message_count == len(out)
    return out
