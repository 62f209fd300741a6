"""ATI Raw Data Transfer (RDT) codec: requests out, records in, status bits named.

Pure bytes in and out, no sockets. Layout (ATI Net F/T and Axia80 manuals; docs/RDT.md):
a request is 8 bytes big-endian ``u16 header 0x1234, u16 command, u32 sample_count``; a record is
36 bytes big-endian ``u32 rdt_sequence, u32 ft_sequence, u32 status, i32 Fx Fy Fz Tx Ty Tz``
(counts); a datagram carries one record (real-time mode) or several (buffered mode, 1-40).
"""

from __future__ import annotations

import enum
import struct
from typing import NamedTuple

RDT_PORT = 49152
"""The UDP port an ATI sensor listens on for RDT requests."""

RDT_HEADER = 0x1234

CMD_STOP = 0x0000
CMD_START_REALTIME_SINGLE = 0x0001  # older Net F/T firmware name; the stand-in accepts it too
CMD_START_REALTIME = 0x0002
CMD_START_BUFFERED = 0x0003
CMD_RESET_THRESHOLD_LATCH = 0x0041
CMD_SET_SOFTWARE_BIAS = 0x0042

REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">IIIiiiiii")
REQUEST_SIZE = REQUEST.size  # 8
RECORD_SIZE = RECORD.size  # 36
MAX_RECORDS_PER_DATAGRAM = 40
"""RDT buffer size is 1-40 records; a longer datagram is not one a sensor sends."""

U32_MODULUS = 1 << 32


class Status(enum.IntFlag):
    """Axia80 / Net F/T status word bits (ATI Axia manual; docs/RDT.md)."""

    TEMPERATURE = 1 << 0
    SUPPLY_VOLTAGE = 1 << 1
    BROKEN_GAGE = 1 << 2
    BUSY = 1 << 3
    OTHER = 1 << 5
    MONITOR_LATCHED = 1 << 16
    GAGE_OUT_OF_RANGE = 1 << 27
    SIMULATED_ERROR = 1 << 28
    CALIBRATION_CHECKSUM = 1 << 29
    FT_OUT_OF_RANGE = 1 << 30
    ERROR = 1 << 31


DEFAULT_ERROR_MASK = int(
    Status.TEMPERATURE | Status.SUPPLY_VOLTAGE | Status.BROKEN_GAGE | Status.BUSY | Status.OTHER
    | Status.GAGE_OUT_OF_RANGE | Status.SIMULATED_ERROR | Status.CALIBRATION_CHECKSUM
    | Status.FT_OUT_OF_RANGE | Status.ERROR
)
"""Bits that make a record untrustworthy: every named bit except MONITOR_LATCHED (16), which only
says a user threshold monitor fired and latched, not that the measurement is wrong. BUSY counts as an
error because the sensor sets it while it changes state (bias, configuration): fail-safe."""


class RdtError(ValueError):
    """A datagram or request that does not follow the RDT layout."""


class Record(NamedTuple):
    """One decoded RDT record: sequence numbers, status word and six raw counts."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]  # Fx Fy Fz Tx Ty Tz


def encode_request(command: int, sample_count: int = 0) -> bytes:
    """The 8-byte request for ``command``; ``sample_count`` 0 streams until stopped."""
    if not 0 <= command <= 0xFFFF:
        raise RdtError(f"command {command:#x} does not fit 16 bits")
    if not 0 <= sample_count < U32_MODULUS:
        raise RdtError(f"sample_count {sample_count} does not fit 32 bits")
    return REQUEST.pack(RDT_HEADER, command, sample_count)


def decode_request(data: bytes) -> tuple[int, int]:
    """(command, sample_count) of an 8-byte request; raises RdtError if it is not one."""
    if len(data) != REQUEST_SIZE:
        raise RdtError(f"request of {len(data)} bytes, expected {REQUEST_SIZE}")
    header, command, sample_count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise RdtError(f"request header {header:#06x}, expected {RDT_HEADER:#06x}")
    return command, sample_count


def encode_record(rec: Record) -> bytes:
    """The 36 bytes of one record (used by tests and tools; the stand-in has its own encoder)."""
    return RECORD.pack(rec.rdt_sequence, rec.ft_sequence, rec.status, *rec.counts)


def decode_datagram(data: bytes) -> list[Record]:
    """Every record of one RDT datagram, in order; raises RdtError on a length that is not
    1 to 40 whole 36-byte records (the whole datagram is then dropped: a torn record cannot be
    trusted, and its neighbours may be shifted)."""
    n = len(data)
    if n == 0 or n % RECORD_SIZE:
        raise RdtError(f"datagram of {n} bytes is not a whole number of {RECORD_SIZE}-byte records")
    if n > RECORD_SIZE * MAX_RECORDS_PER_DATAGRAM:
        raise RdtError(f"datagram of {n} bytes holds more than {MAX_RECORDS_PER_DATAGRAM} records")
    return [Record(r[0], r[1], r[2], r[3:9]) for r in RECORD.iter_unpack(data)]


def status_names(status: int) -> list[str]:
    """Names of the set status bits, with unnamed ones as ``bitN`` (for logs and replies)."""
    names = []
    for bit in range(32):
        if status & (1 << bit):
            try:
                names.append(Status(1 << bit).name or f"bit{bit}")
            except ValueError:
                names.append(f"bit{bit}")
    return names


def is_error(status: int, mask: int = DEFAULT_ERROR_MASK) -> bool:
    """True when the status word carries a bit that makes the sample untrustworthy."""
    return bool(status & mask)
