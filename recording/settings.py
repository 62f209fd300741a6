"""How a recording's files are written: where they go, how they rotate, how chunks are cut and
compressed, what is kept besides the cell's messages. The recorder service's config extends it
(services/recorder/config.py); a tool that writes or transcodes without the service uses it alone.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec

from core.units import MIB

Compression = Literal["zstd", "lz4", "none"]


def _d(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class FileSettings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The recording's file settings (every field optional)."""

    output_dir: Annotated[str, _d(
        "Folder the MCAP files are written to (created if missing); relative to the working directory."
    )] = "recordings"
    file_prefix: Annotated[str, _d(
        "File names are <file_prefix>_<cell>_<UTC start>_<index>.mcap.",
        pattern=r"^[A-Za-z0-9_\-]+$", min_length=1, max_length=64)] = "hrc"
    rotate_bytes: Annotated[int, _d(
        "Start a new file once this one holds at least this many bytes (checked at each chunk close, so a "
        "file may pass it by up to one chunk; 0: never by size). Bytes.",
        ge=0)] = 1024 * MIB
    rotate_s: Annotated[float, _d(
        "Start a new file once this one is this old (0: never by time). Seconds.", ge=0.0)] = 3600.0
    chunk_bytes: Annotated[int, _d(
        "Close a chunk once its uncompressed records reach this size. Bytes.",
        ge=4096, le=64 * MIB)] = 1 * MIB
    chunk_max_s: Annotated[float, _d(
        "Close a chunk, and flush the file to the OS, once its oldest message is this old: the most a "
        "kill -9 can lose (plus the writer's wake-up period). Seconds.", gt=0.0, le=5.0)] = 0.2
    compression: Annotated[Compression, _d(
        "Chunk compression: zstd (smaller), lz4 (cheaper CPU) or none.")] = "zstd"
    fsync: Annotated[bool, _d(
        "Also fsync(2) the file at every chunk close (survives power loss, costs disk latency).")] = False
    keep_undecodable: Annotated[bool, _d(
        "Keep undecodable payloads, base64 in the raw channel (False: count and drop them).")] = True
    foxglove: Annotated[bool, _d(
        "Also write Foxglove's well-known types derived from the messages (frame transforms, the 3D "
        "scene) on channels under hrc/<cell>/foxglove/; the cell's own messages are recorded as ever."
    )] = True
