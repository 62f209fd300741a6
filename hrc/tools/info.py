"""``hrc info FILE.mcap``: what a recording holds (like ``ros2 bag info``).

Channels with their schema, message count and mean rate, the file's duration and start, whether it
is whole (summary and footer: a clean stop) or was cut short (a killed recorder: salvage it), and
whether it is a salvaged copy. A whole file is read from its summary; any other is scanned record by
record (recording.scan), so the counts are what can be read back.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema

from core.units import NS_PER_S
from recording import NotMcapError, ScanResult, scan

SALVAGED_SUFFIX = ".salvaged.mcap"
SCAN_LIMIT_BYTES = 256 * 1024 * 1024  # whole files up to this size are read through for exact rates


@dataclass
class ChannelInfo:
    """One channel's figures."""

    topic: str
    schema: str
    encoding: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    def rate_hz(self, file_duration_s: float) -> float | None:
        """Messages per second over the channel's own span (first to last message) when known, else
        over the file's duration."""
        if self.last_ns > self.first_ns and self.count >= 2:
            return (self.count - 1) / ((self.last_ns - self.first_ns) / NS_PER_S)
        return self.count / file_duration_s if file_duration_s > 0 else None


@dataclass
class FileInfo:
    """A recording's figures."""

    path: str
    size: int
    whole: bool  # summary and footer present (a clean stop)
    salvaged: bool  # a copy made by ``hrc-recorder salvage``
    library: str = ""
    messages: int = 0
    start_ns: int = 0
    end_ns: int = 0
    channels: list[ChannelInfo] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    stopped: str = ""  # for a file that is not whole: where and why reading stopped

    @property
    def duration_s(self) -> float:
        """From the first to the last message's log time."""
        return max(0.0, (self.end_ns - self.start_ns) / NS_PER_S)


def _from_summary(path: Path, info: FileInfo) -> bool:
    """Fill ``info`` from the file's summary section; False when there is none."""
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            header = reader.get_header()
            if summary is None or summary.statistics is None:
                return False
            st = summary.statistics
            info.library = header.library
            info.messages = st.message_count
            info.start_ns, info.end_ns = st.message_start_time, st.message_end_time
            for cid, ch in sorted(summary.channels.items()):
                sch = summary.schemas.get(ch.schema_id)
                info.channels.append(ChannelInfo(ch.topic, sch.name if sch else "", ch.message_encoding,
                                                 st.channel_message_counts.get(cid, 0)))
            for m in reader.iter_metadata():
                info.metadata[m.name] = dict(m.metadata)
            return True
    except (McapError, OSError, ValueError, EOFError):
        return False


def _from_scan(path: Path, info: FileInfo) -> None:
    """Fill ``info`` by reading every whole record (a file a killed recorder left)."""
    result = ScanResult()
    schemas: dict[int, str] = {}
    chans: dict[int, ChannelInfo] = {}
    with open(path, "rb") as f:
        for rec in scan(f, result):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                chans[rec.id] = ChannelInfo(rec.topic, schemas.get(rec.schema_id, ""), rec.message_encoding)
            elif isinstance(rec, Message):
                ch = chans.get(rec.channel_id)
                if ch is None:
                    continue
                ch.count += 1
                ch.first_ns = rec.log_time if not ch.first_ns else min(ch.first_ns, rec.log_time)
                ch.last_ns = max(ch.last_ns, rec.log_time)
                info.messages += 1
                info.start_ns = rec.log_time if not info.start_ns else min(info.start_ns, rec.log_time)
                info.end_ns = max(info.end_ns, rec.log_time)
            elif isinstance(rec, Metadata):
                info.metadata[rec.name] = dict(rec.metadata)
    info.channels = [chans[k] for k in sorted(chans)]
    if not result.complete or result.reason != "data end":
        info.stopped = f"stopped at byte {result.stopped_at}: {result.reason}"


def inspect(path: str | Path) -> FileInfo:
    """The figures of one recording (raises NotMcapError for a file that is not MCAP)."""
    p = Path(path)
    info = FileInfo(str(p), p.stat().st_size, whole=False, salvaged=p.name.endswith(SALVAGED_SUFFIX))
    info.whole = _from_summary(p, info)
    if not info.whole or info.size <= SCAN_LIMIT_BYTES:
        info.channels, info.messages, info.start_ns, info.end_ns = [], 0, 0, 0
        _from_scan(p, info)
    return info


def as_dict(info: FileInfo) -> dict[str, Any]:
    """Plain data for --json."""
    d = info.duration_s
    return {"path": info.path, "size_bytes": info.size, "whole": info.whole, "salvaged": info.salvaged,
            "library": info.library, "messages": info.messages, "duration_s": round(d, 3),
            "start_utc": _utc(info.start_ns), "end_utc": _utc(info.end_ns), "stopped": info.stopped,
            "metadata": info.metadata,
            "channels": [{"topic": c.topic, "schema": c.schema, "encoding": c.encoding, "count": c.count,
                          "rate_hz": _round(c.rate_hz(d))} for c in info.channels]}


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 2)


def _utc(ns: int) -> str:
    return datetime.fromtimestamp(ns / NS_PER_S, UTC).isoformat(timespec="milliseconds") if ns else ""


def render(info: FileInfo) -> str:
    """The human-readable report."""
    d = info.duration_s
    state = "whole (summary and footer)" if info.whole else (
        f"NOT whole: no summary; {info.stopped} (run: hrc-recorder salvage {info.path})")
    lines = [f"file:      {info.path} ({info.size / 1e6:.2f} MB)",
             f"state:     {state}",
             f"salvaged:  {'yes' if info.salvaged else 'no'}",
             f"duration:  {d:.3f} s, from {_utc(info.start_ns) or '-'} to {_utc(info.end_ns) or '-'}",
             f"messages:  {info.messages} on {len(info.channels)} channels",
             "", f"{'count':>9} {'rate/Hz':>9}  {'schema':<26} topic"]
    for c in info.channels:
        r = c.rate_hz(d)
        rate = f"{r:9.1f}" if r is not None else f"{'-':>9}"
        lines.append(f"{c.count:>9} {rate}  {c.schema:<26} {c.topic}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Print the report of each file; exit 1 if one is not an MCAP file, 2 if one cannot be read."""
    code = 0
    for path in args.files:
        try:
            info = inspect(path)
        except NotMcapError as exc:
            print(f"hrc info: {path}: not an MCAP file: {exc}", file=sys.stderr)
            code = max(code, 1)
            continue
        except OSError as exc:
            print(f"hrc info: {path}: {exc.strerror or exc}", file=sys.stderr)
            code = 2
            continue
        print(json.dumps(as_dict(info), indent=2) if args.json else render(info))
    return code


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc info`` to the umbrella command."""
    p = sub.add_parser("info", help="what a recording holds (channels, counts, rates, duration, state)",
                       description=__doc__)
    p.add_argument("files", nargs="+", metavar="FILE.mcap")
    p.add_argument("--json", action="store_true", help="print JSON for scripts")
    p.set_defaults(func=run)
