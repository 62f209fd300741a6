"""Salvage an MCAP file that a killed recorder left without summary and footer.

The file is read record by record from the start. A record is taken only when it is whole: its
length fits in what is left of the file and, for a Chunk, it decompresses and its CRC matches.
Reading stops at the first record that is not whole (the one the kill cut short); every schema,
channel, message and metadata record before it is rewritten into a new, valid MCAP file. Nothing
after a bad record is trusted, since record boundaries past it cannot be known.
"""

from __future__ import annotations

import contextlib
import io
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, Writer

MCAP_MAGIC = b"\x89MCAP0\r\n"
RECORD_HEAD = struct.Struct("<BQ")  # opcode, length


class NotMcapError(ValueError):
    """The file does not start with the MCAP magic: nothing to salvage."""


@dataclass
class ScanResult:
    """How far a scan got: whether the file was whole, and where and why it stopped."""

    complete: bool = False  # the DataEnd record was reached: the file's data section is whole
    stopped_at: int = 0  # byte offset of the first record not taken
    reason: str = ""
    chunks: int = 0
    messages: int = 0


_COPIED: dict[int, Callable[[ReadDataStream, int], McapRecord]] = {
    Opcode.CHUNK: lambda s, _n: Chunk.read(s), Opcode.SCHEMA: lambda s, _n: Schema.read(s),
    Opcode.CHANNEL: lambda s, _n: Channel.read(s), Opcode.MESSAGE: Message.read,
    Opcode.METADATA: lambda s, _n: Metadata.read(s), Opcode.ATTACHMENT: lambda s, _n: Attachment.read(s),
    Opcode.HEADER: lambda s, _n: Header.read(s),
}
"""The records salvage copies, each read from its body (and the body's length), by opcode; indexes,
statistics and summary offsets are rebuilt by the writer, not copied."""


def _read_body(opcode: int, body: bytes) -> McapRecord | None:
    read = _COPIED.get(opcode)
    return None if read is None else read(ReadDataStream(io.BytesIO(body)), len(body))


def scan(f: BinaryIO, result: ScanResult) -> Iterator[McapRecord]:
    """Yield every whole data record (chunks opened) of an MCAP stream; fills ``result`` as it goes."""
    f.seek(0, io.SEEK_END)
    size = f.tell()
    f.seek(0)
    if f.read(MAGIC_SIZE) != MCAP_MAGIC:
        raise NotMcapError("not an MCAP file (bad magic)")
    pos = MAGIC_SIZE
    while True:
        result.stopped_at = pos
        head = f.read(RECORD_HEAD.size)
        if len(head) < RECORD_HEAD.size:
            result.reason = "end of file inside a record header" if head else "end of file"
            return
        opcode, length = RECORD_HEAD.unpack(head)
        if length > size - pos - RECORD_HEAD.size:
            result.reason = f"truncated {_opname(opcode)} record ({length} bytes announced)"
            return
        body = f.read(length)
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            # the summary after DataEnd only repeats what came before: the data section is whole
            result.complete = True
            result.reason = "data end"
            return
        try:
            record = _read_body(opcode, body)
            records = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
        except (McapError, CRCValidationError, struct.error, zlib.error, ValueError, RuntimeError) as exc:
            result.reason = f"bad {_opname(opcode)} record: {exc}"
            return
        if isinstance(record, Chunk):
            result.chunks += 1
        pos += RECORD_HEAD.size + length
        for rec in records:
            if rec is None:
                continue
            if isinstance(rec, Message):
                result.messages += 1
            yield rec


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def iter_messages(path: str | Path) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Every message of a recording, whole or cut short, with its channel and schema, in file order."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    result = ScanResult()
    with open(path, "rb") as f:
        for rec in scan(f, result):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                channel = channels.get(rec.channel_id)
                if channel is not None:
                    yield channel, schemas.get(channel.schema_id), rec


def default_out(path: Path) -> Path:
    """Where ``salvage FILE`` writes by default: FILE with ``.salvaged.mcap`` in place of ``.mcap``."""
    stem = path.name[: -len(".mcap")] if path.name.endswith(".mcap") else path.name
    return path.with_name(stem + ".salvaged.mcap")


def salvage(src: str | Path, dst: str | Path) -> ScanResult:
    """Rewrite every whole record of ``src`` into a valid MCAP file ``dst``; returns what was kept."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("salvage output must be a different file from its input")
    result = ScanResult()
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(src, "rb") as f, open(dst, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        started = False
        for rec in scan(f, result):
            if isinstance(rec, Header):
                writer.start(profile=rec.profile, library=rec.library)
                started = True
                continue
            if not started:
                writer.start()
                started = True
            if isinstance(rec, Schema):
                schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channel_ids[rec.id] = writer.register_channel(
                    rec.topic, rec.message_encoding, schema_ids.get(rec.schema_id, 0), dict(rec.metadata))
            elif isinstance(rec, Message):
                cid = channel_ids.get(rec.channel_id)
                if cid is None:
                    result.messages -= 1  # a message whose channel never came cannot be decoded
                    continue
                writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        if not started:
            writer.start()
        writer.finish()
    return result


def has_footer(path: str | Path) -> bool:
    """True when an MCAP file ends with its magic: the recorder finished it cleanly."""
    with open(path, "rb") as f:
        f.seek(0, io.SEEK_END)
        if f.tell() < 2 * MAGIC_SIZE:
            return False
        f.seek(-MAGIC_SIZE, io.SEEK_END)
        return f.read() == MCAP_MAGIC


def salvage_unfinished(rec_dir: str | Path, since_unix: float = 0.0,
                       elsewhere: str | Path | None = None) -> list[dict]:
    """Salvage every recording in ``rec_dir`` (modified since ``since_unix``) that a killed recorder,
    or a full disk, left without a footer.

    Each is rewritten beside itself; where that fails (the disk that stopped the recorder is still
    full) into ``elsewhere`` if that is another file system; a partial output is never left behind.
    Returns one entry per file: the file, its salvaged copy and the messages kept, or ``error``.
    """
    rec_dir = Path(rec_dir)
    out: list[dict] = []
    if not rec_dir.is_dir():
        return out
    for p in sorted(rec_dir.glob("*.mcap")):
        if p.name.endswith(".salvaged.mcap") or p.stat().st_mtime < since_unix or has_footer(p):
            continue
        targets = [default_out(p)]
        if elsewhere is not None and Path(elsewhere).is_dir() and _other_fs(Path(elsewhere), rec_dir):
            targets.append(Path(elsewhere) / default_out(p).name)
        entry: dict = {"file": str(p)}
        errors = []
        for dst in targets:
            try:
                res = salvage(p, dst)
            except OSError as exc:
                errors.append(f"{dst}: {exc.strerror or exc}")
                with contextlib.suppress(OSError):
                    dst.unlink()  # never a 0-byte or cut-short copy
                continue
            entry.update(salvaged=str(dst), messages=int(res.messages))
            break
        else:
            entry["error"] = "; ".join(errors)
        out.append(entry)
    return out


def _other_fs(a: Path, b: Path) -> bool:
    """Whether two directories are on different file systems."""
    try:
        return a.stat().st_dev != b.stat().st_dev
    except OSError:
        return False
