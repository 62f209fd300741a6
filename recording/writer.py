"""MCAP writing for the recorder: one channel per key, a JSON Schema per type, timed chunks, rotation.

No Zenoh here: the service shell hands over (key, payload bytes, receive time) and liveliness
changes; this module decodes by key, re-encodes as JSON and writes. So it can be tested and
benchmarked on its own.

Crash safety: the mcap writer's own size trigger is disabled; a chunk is closed here when its
uncompressed records reach ``chunk_bytes`` or when its oldest message is ``chunk_max_s`` old
(:meth:`RecordingWriter.tick`, which the writer thread calls at least every few ms). Closing a chunk
is ``mcap.writer.Writer.flush()``: the compressed Chunk record and its MessageIndex records are
written, then the Python buffer is flushed to the OS (and fsync'ed if configured). A kill -9 loses
only the chunk still open, i.e. at most ``chunk_max_s`` plus one wake-up period of messages; a
salvage (recording.salvage) rewrites everything up to there as a valid file.

A full disk (or any failed write): the file is cut back to its last whole chunk (a truncate needs no
space), so it stays salvageable; the writer stops writing, counts what it could not write
(``lost``), says why in ``failed``, and tries a new file every RETRY_S.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import struct
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import msgspec
from mcap.data_stream import RecordBuilder
from mcap.records import ChunkIndex
from mcap.writer import CompressionType, Writer

from common.messages import TYPE_BY_TOPIC, Health, ParamChange, decode_any, decoder
from core.units import NS_PER_S
from recording import schemas
from recording.scene import SceneDeriver, SceneParams
from recording.settings import FileSettings

UINT32_MASK = 0xFFFF_FFFF  # MCAP's Message.sequence is a uint32; the full seq stays in the JSON
RECORD_OVERHEAD = 31  # bytes of an MCAP Message record besides its data (opcode, length, header)
NEVER = 1 << 62  # a chunk size the mcap writer never reaches: chunks are closed here
RETRY_S = 5.0  # after a failed write, a new file is tried this often

COMPRESSION: dict[str, CompressionType] = {
    "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE,
}

LIBRARY = "hrc-recorder"


@dataclass
class WriterStats:
    """What the writer has done so far (read by the health queryable; ints only, no lock needed)."""

    messages: int = 0  # records written, all channels
    payload_bytes: int = 0  # bytes received (Zenoh payloads, before re-encoding)
    json_bytes: int = 0  # bytes of JSON message data written (before compression)
    file_bytes: int = 0  # bytes on disk, finished files plus the current one up to its last chunk
    undecodable: int = 0  # payloads that were not a valid message for their key
    log_unparsed: int = 0  # log lines that were not a JSON object (kept as text)
    chunks: int = 0
    files: list[str] = field(default_factory=list)
    write_errors: int = 0  # failed writes (each one ends a file; see RecordingWriter.failed)
    lost: int = 0  # records that could not be written (the open chunk at a failure, and after it)


@dataclass
class _Route:
    """How a key is handled, resolved once per key."""

    kind: str  # "msg", "any", "log", "raw"
    struct: type[msgspec.Struct] | None = None
    dec: msgspec.msgpack.Decoder | None = None


class Transcoder:
    """The cell's payloads as (topic, schema, JSON) records, the Foxglove ones derived beside them.

    Shared by the MCAP writer and the live Foxglove server (hrc.tools.foxglove_live): a subclass says
    where records go (:meth:`_add`) and, to save the JSON work, which topics are wanted
    (:meth:`_wants`).
    """

    def __init__(self, config: FileSettings, cell: str, scene: SceneParams | None = None) -> None:
        self.config = config
        self.cell = cell
        self.prefix = f"hrc/{cell}/"
        self.stats = WriterStats()
        self.undecodable_topic = f"hrc/{cell}/recorder/undecodable"
        self._json = msgspec.json.Encoder()
        self._schemas = schemas.all_schemas()
        self._schema_bytes = {name: schemas.schema_bytes(s) for name, s in self._schemas.items()}
        self._routes: dict[str, _Route] = {}
        # Foxglove's transforms and 3D scene, derived from the messages (recording.scene)
        self._scene = SceneDeriver(scene or SceneParams()) if config.foxglove else None

    def write(self, key: str, payload: bytes, recv_ns: int) -> None:
        """Record one sample received on ``key`` at ``recv_ns`` (time.time_ns())."""
        self.stats.payload_bytes += len(payload)
        route = self._routes.get(key)
        if route is None:
            route = self._routes[key] = self._route(key)
        if route.kind == "log":
            self._write_log(key, payload, recv_ns)
            return
        try:
            if route.kind == "msg":
                msg = route.dec.decode(payload)  # type: ignore[union-attr]  # kind "msg" routes always carry a decoder
            elif route.kind == "any":
                msg = decode_any(payload)
            else:
                raise ValueError("key outside the cell's key space")
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as exc:
            self._write_undecodable(key, payload, recv_ns, str(exc))
            return
        name = schemas.schema_name(type(msg))
        if self._wants(key, name):
            data = self._json.encode(msg)
            stamp = getattr(msg, "stamp_ns", 0) or recv_ns
            seq = getattr(msg, "seq", 0) & UINT32_MASK
            self._add(key, name, data, recv_ns, stamp, seq)
        if self._scene is not None and (route.kind == "msg" or isinstance(msg, ParamChange)):
            for d in self._scene.on(msg):
                topic = self.prefix + d.channel
                if self._wants(topic, d.schema):
                    self._add(topic, d.schema, self._json.encode(d.message), recv_ns, d.stamp_ns, 0)

    def write_liveliness(self, key: str, alive: bool, recv_ns: int) -> None:
        """Record a liveliness token appearing (``alive``) or vanishing on ``key``."""
        service = key.rsplit("/", 1)[-1]
        data = json.dumps({"service": service, "alive": alive, "stamp_ns": recv_ns}).encode()
        self._add(key, "hrc.Liveliness", data, recv_ns, recv_ns, 0)

    def _route(self, key: str) -> _Route:
        if not key.startswith(self.prefix):
            return _Route("raw")
        rel = key[len(self.prefix):]
        if rel.startswith("log/"):
            return _Route("log")
        kind = TYPE_BY_TOPIC.get(rel)
        if kind is None and rel.startswith("health/"):
            kind = Health
        if kind is not None:
            return _Route("msg", kind, decoder(kind))
        return _Route("any")

    def _write_log(self, key: str, payload: bytes, recv_ns: int) -> None:
        name = key.rsplit("/", 1)[-1]
        try:
            rec = json.loads(payload)
            if not isinstance(rec, dict):
                raise ValueError("not an object")
        except (ValueError, UnicodeDecodeError):
            self.stats.log_unparsed += 1
            rec = {"level": "", "event": payload.decode("utf-8", "replace")}
        t = rec.get("t")
        stamp = round(t * NS_PER_S) if isinstance(t, (int, float)) and t > 0 else recv_ns
        level = schemas.LOG_LEVELS.get(str(rec.get("level", "")).lower(), 0)
        extra = {k: v for k, v in rec.items() if k not in ("t", "service", "level", "event")}
        text = str(rec.get("event", ""))
        if extra:
            text += " " + json.dumps(extra, separators=(",", ":"), default=str)
        data = json.dumps({
            "timestamp": {"sec": stamp // NS_PER_S, "nsec": stamp % NS_PER_S},
            "level": level, "message": text, "name": str(rec.get("service", name)),
            "file": "", "line": 0,
        }).encode()
        self._add(key, "foxglove.Log", data, recv_ns, stamp, 0)

    def _write_undecodable(self, key: str, payload: bytes, recv_ns: int, error: str) -> None:
        self.stats.undecodable += 1
        if not self.config.keep_undecodable:
            return
        data = json.dumps({
            "key": key, "error": error, "size": len(payload),
            "data": base64.b64encode(payload).decode(),
        }).encode()
        self._add(self.undecodable_topic, "hrc.Undecodable", data, recv_ns, recv_ns, 0)

    def _wants(self, topic: str, schema: str) -> bool:
        """Whether a record on ``topic`` is worth encoding now (the file wants everything)."""
        return True

    def _add(self, topic: str, schema: str, data: bytes, log_ns: int, publish_ns: int, seq: int) -> None:
        raise NotImplementedError

class SpilledChunkIndexes:
    """Stands in for the mcap Writer's list of ChunkIndex records (its summary-to-be): each is
    serialised into an unnamed temporary file when its chunk closes and read back only when the
    file is finished, so that memory holds the open chunk, not one index per chunk of the file
    (about 1-2 KB each at 5 chunks a second, freed only at rotation)."""

    _LEN = struct.Struct("<I")

    def __init__(self, directory: Path) -> None:
        self._f = tempfile.TemporaryFile(dir=directory, prefix=".chunk-index-")  # gone when closed
        self._n = 0

    def append(self, index: ChunkIndex) -> None:
        """Keep one ChunkIndex (the mcap writer calls this as a chunk closes)."""
        b = RecordBuilder()
        index.write(b)
        data = b.end()
        self._f.write(self._LEN.pack(len(data)))
        self._f.write(data)
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __iter__(self) -> Any:
        """The records back, in order, as objects whose ``write`` puts the same bytes (what the
        mcap writer does with each at finish)."""
        self._f.flush()
        self._f.seek(0)
        for _ in range(self._n):
            (n,) = self._LEN.unpack(self._f.read(self._LEN.size))
            yield _RecordBytes(self._f.read(n))
        self._f.seek(0, os.SEEK_END)

    def close(self) -> None:
        """Drop the temporary file."""
        with contextlib.suppress(OSError):
            self._f.close()


class _RecordBytes:
    """One serialised record; ``write`` appends it to a RecordBuilder as it is."""

    __slots__ = ("data",)

    def __init__(self, data: bytes) -> None:
        self.data = data

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self.data)


_CHUNK_INDEXES = "_Writer__chunk_indices"  # the mcap Writer's list of ChunkIndex (mcap 1.x)


class RecordingWriter(Transcoder):
    """Writes one cell's traffic into a sequence of MCAP files (rotated by size and by age)."""

    def __init__(
        self,
        config: FileSettings,
        cell: str,
        *,
        clock: Callable[[], float] = time.monotonic,
        metadata: dict[str, str] | None = None,
        scene: SceneParams | None = None,
    ) -> None:
        super().__init__(config, cell, scene)
        self.clock = clock
        self.metadata = dict(metadata or {})
        self._stream: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._path: Path | None = None
        self._file_index = 0
        self._file_t0 = 0.0
        self._file_messages = 0
        self._finished_bytes = 0
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._pending = 0  # uncompressed bytes in the open chunk
        self._chunk_t0: float | None = None  # clock() of the open chunk's first message
        self._chunk_messages = 0  # records in the open chunk
        self._spill: SpilledChunkIndexes | None = None  # the open file's chunk indexes, on disk
        self._good_bytes = 0  # the current file's size up to its last whole chunk
        self._retry_at = 0.0
        self.failed = ""  # why the last write failed, while the writer cannot write ('' : it can)
        self.closed = False

    # ----------------------------------------------------------------------------- public API

    def tick(self) -> None:
        """Close the open chunk if it is old enough, rotate by age; call every few ms."""
        if self._mcap is None:
            return
        now = self.clock()
        try:
            if self._chunk_t0 is not None and now - self._chunk_t0 >= self.config.chunk_max_s:
                self._close_chunk()
            if (
                self._mcap is not None and self.config.rotate_s > 0
                and now - self._file_t0 >= self.config.rotate_s and self._file_messages > 0
            ):
                self._finish_file()
        except OSError as exc:
            self._fail(exc)

    def close(self) -> None:
        """Finish the current file (summary, indexes, footer); the writer is done after this."""
        if not self.closed:
            try:
                self._finish_file()
            except OSError as exc:
                self._fail(exc)
            self.closed = True

    def seconds_to_chunk_close(self) -> float | None:
        """How long until the open chunk is due to close (chunk_max_s after its first message);
        None when no chunk is open. The writer thread sleeps no longer than this."""
        if self._chunk_t0 is None:
            return None
        return max(0.0, self._chunk_t0 + self.config.chunk_max_s - self.clock())

    @property
    def current_path(self) -> Path | None:
        """The file being written now (None between files)."""
        return self._path

    # ----------------------------------------------------------------------------- internals

    def _add(self, topic: str, schema: str, data: bytes, log_ns: int, publish_ns: int, seq: int) -> None:
        if self.failed:
            if self.clock() < self._retry_at:
                self.stats.lost += 1
                return
            self.failed = ""  # try a new file
        try:
            if self._mcap is None:
                self._open_file()
            mcap = self._mcap
            assert mcap is not None
            channel = self._channel_ids.get(topic)
            if channel is None:
                channel = self._register(topic, schema)
            mcap.add_message(channel_id=channel, log_time=log_ns, data=data, publish_time=publish_ns,
                             sequence=seq)
            self.stats.messages += 1
            self.stats.json_bytes += len(data)
            self._file_messages += 1
            self._chunk_messages += 1
            self._pending += len(data) + RECORD_OVERHEAD
            if self._chunk_t0 is None:
                self._chunk_t0 = self.clock()
            if self._pending >= self.config.chunk_bytes:
                self._close_chunk()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """A write failed (a full disk): cut the file back to its last whole chunk so that it stays
        salvageable, stop writing, count what the open chunk held, retry a new file later."""
        self.stats.write_errors += 1
        self.stats.lost += self._chunk_messages
        self.stats.messages -= self._chunk_messages
        path, stream = self._path, self._stream
        self.failed = f"{exc.strerror or exc}" + (f" (writing {path})" if path else "")
        if stream is not None:
            with contextlib.suppress(OSError, ValueError):
                stream.close()  # its buffer cannot be flushed: the raw file is closed regardless
            with contextlib.suppress(OSError, ValueError):
                stream.raw.close()  # type: ignore[attr-defined]  # a BufferedWriter (open(..., "wb")) has .raw
        if path is not None:
            with contextlib.suppress(OSError):
                if self._good_bytes:
                    os.truncate(path, self._good_bytes)  # needs no space: drops a partial chunk
                else:
                    path.unlink()  # not even its header made it: nothing to keep
            self._finished_bytes += self._good_bytes
            self.stats.file_bytes = self._finished_bytes
        self._drop_spill()
        self._mcap = None
        self._stream = None
        self._path = None
        self._chunk_t0 = None
        self._chunk_messages = 0
        self._pending = 0
        self._good_bytes = 0
        self._retry_at = self.clock() + RETRY_S

    def _drop_spill(self) -> None:
        if self._spill is not None:
            self._spill.close()
            self._spill = None

    def _register(self, topic: str, schema: str) -> int:
        assert self._mcap is not None
        sid = self._schema_ids.get(schema)
        if sid is None:
            sid = self._schema_ids[schema] = self._mcap.register_schema(
                name=schema, encoding=schemas.SCHEMA_ENCODING, data=self._schema_bytes[schema])
        cid = self._channel_ids[topic] = self._mcap.register_channel(
            topic=topic, message_encoding=schemas.MESSAGE_ENCODING, schema_id=sid,
            metadata={"cell": self.cell})
        self._pending += len(self._schema_bytes[schema]) + len(topic)
        return cid

    def _open_file(self) -> None:
        out = Path(self.config.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        while True:
            self._file_index += 1
            path = out / f"{self.config.file_prefix}_{self.cell}_{stamp}_{self._file_index:04d}.mcap"
            if not path.exists():
                break
        self._stream = open(path, "wb")  # closed in _finish_file
        self._path = path
        self._good_bytes = 0
        self._mcap = Writer(self._stream, chunk_size=NEVER,
                            compression=COMPRESSION[self.config.compression])
        self._spill = None
        if isinstance(getattr(self._mcap, _CHUNK_INDEXES, None), list):  # else: kept in memory, as mcap does
            self._spill = SpilledChunkIndexes(out)
            setattr(self._mcap, _CHUNK_INDEXES, self._spill)
        self._mcap.start(profile="", library=LIBRARY)
        meta = {"cell": self.cell, "file_index": str(self._file_index),
                "started_utc": stamp, **self.metadata}
        self._mcap.add_metadata("hrc.recording", meta)
        if self._scene is not None:
            self._scene.reset()  # every file carries the walls from its start
        self._file_t0 = self.clock()
        self._file_messages = 0
        self._channel_ids = {}
        self._schema_ids = {}
        self._pending = 0
        self._chunk_t0 = None
        self.stats.files.append(str(path))
        self._sync()

    def _close_chunk(self) -> None:
        assert self._mcap is not None
        self._mcap.flush()  # finalises the chunk (if it holds a message) and flushes to the OS
        self._sync()
        self._pending = 0
        self._chunk_t0 = None
        self.stats.chunks += 1
        if self.config.rotate_bytes > 0 and self._stream is not None:
            if self._stream.tell() >= self.config.rotate_bytes:
                self._finish_file()

    def _sync(self) -> None:
        assert self._stream is not None
        self._stream.flush()
        if self.config.fsync:
            os.fsync(self._stream.fileno())
        self._good_bytes = self._stream.tell()
        self._chunk_messages = 0
        self.stats.file_bytes = self._finished_bytes + self._good_bytes

    def _finish_file(self) -> None:
        if self._mcap is None or self._stream is None:
            return
        if self._chunk_t0 is not None:
            self.stats.chunks += 1
        self._mcap.finish()
        self._stream.flush()
        if self.config.fsync:
            os.fsync(self._stream.fileno())
        self._finished_bytes += self._stream.tell()
        self.stats.file_bytes = self._finished_bytes
        self._stream.close()
        self._drop_spill()
        self._good_bytes = 0
        self._chunk_messages = 0
        self._mcap = None
        self._stream = None
        self._path = None
        self._chunk_t0 = None
        self._pending = 0


def recording_summary(stats: WriterStats) -> dict[str, Any]:
    """A plain dict of the stats, for logs and the exit summary."""
    return {
        "messages": stats.messages, "payload_bytes": stats.payload_bytes,
        "file_bytes": stats.file_bytes, "undecodable": stats.undecodable,
        "log_unparsed": stats.log_unparsed, "chunks": stats.chunks, "files": list(stats.files),
        "write_errors": stats.write_errors, "lost": stats.lost,
    }
