"""What the UDP peers share (the two gateways; the KUKA stand-in): each datagram's kernel arrival time.

robot_gw (RSI) and sensor_gw (RDT) both judge time from when a datagram reached the host, not
from when their process woke up to read it: the kernel stamps each datagram (SO_TIMESTAMPNS,
CLOCK_REALTIME) and ``recvmsg`` returns the stamp as ancillary data.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import time

from core.units import NS_PER_S

SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
"""Linux: ask the kernel for each datagram's arrival time (struct timespec, CLOCK_REALTIME)."""
_TIMESPEC = struct.Struct("@qq")
ANC_SIZE = socket.CMSG_SPACE(_TIMESPEC.size)
"""Ancillary buffer size for ``recvmsg`` to receive the stamp."""


def stamp_arrivals(sock: socket.socket) -> None:
    """Ask the kernel to stamp every datagram this socket receives (where the OS offers it)."""
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)


def kernel_arrival_ns(ancdata: list) -> int:
    """The datagram's kernel arrival time (ns, CLOCK_REALTIME), or now if the kernel gave none."""
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(data)
            return sec * NS_PER_S + nsec
    return time.time_ns()
