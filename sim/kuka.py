"""A KUKA KR C4 RSI controller stand-in: the robot side of RSI over Ethernet, for tests and simulation.

It owns the clock, as a real controller does: every cycle (4 ms #IPO_FAST, or 12 ms #IPO) it sends
``<Rob Type="KUKA">`` to the gateway's address from an ephemeral port, paced by absolute deadlines,
with the IPOC advancing in milliseconds. It accepts only a reply with this cycle's IPOC and the
configured Sen Type, arriving (kernel timestamp) before the reply deadline; anything else counts as
late, and at ``timeout`` late cycles in a row it stops with KSS29002 "RSITimeout". A malformed
reply, a wrong Sen Type or ``<Stop>1</Stop>`` also stop it. Relative corrections (RKorr) are added
to the commanded pose (RSol), the total clamped at POSCORR-style limits; the actual pose (RIst)
follows through a delay and a first-order lag.

It shares no code with services/robot_gw: its XML is written with string formatting and read by a
small strict scanner (no DTD, no entities beyond the five predefined, one level of children).

Library use: ``KukaStandIn(KukaOptions(gateway=("127.0.0.1", port))).run(duration)``; read
``.pose`` (RIst, mm/deg) or ``.pose_si()`` (m/rad) at any time, or pass ``on_cycle``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import random
import re
import signal
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from common.udp import ANC_SIZE, kernel_arrival_ns, stamp_arrivals
from core.units import DEG_PER_RAD, MM_PER_M, MS_PER_NS, NS_PER_S
from sim import rsi_config
from sim.spool import LatencyHistogram

KSS_RSI_TIMEOUT = "KSS29002 RSITimeout"

_MAX_REPLY_BYTES = 64 * 1024
_MAX_CHILDREN = 256
LATE_IPOCS_KEPT = 100_000  # IPOCs of late cycles kept in the report (6 minutes of every cycle late)

KEYS6 = ("X", "Y", "Z", "A", "B", "C")

# The second real <Rob> example's extra SEND elements (docs/RSI.md), plus others seen in the field.
_FIELD_EXTRAS = (
    '<Tech C11="0.0" C12="0.0" C13="0.0" C14="0.0" C15="0.0" C16="0.0" C17="0.0" C18="0.0" '
    'C19="0.0" C110="0.0"/>',
    "<DiL>0</DiL>",
    '<Digout o1="0" o2="0" o3="0"/>',
    "<Source1>38.0</Source1>",
    '<EIPos E1="1000.00000" E2="0" E3="0" E4="0" E5="0" E6="6000.00000"/>',
    '<ProgStatus R="3"/>',
    '<OvPro R="100.0"/>',
    '<GearTorque A1="0.0" A2="-312.5" A3="101.2" A4="0.0" A5="-4.1" A6="0.0"/>',
)


# ---------------------------------------------------------------------------------------------
# Reading a <Sen> reply: a strict little scanner, independent of the gateway's XML library.
# ---------------------------------------------------------------------------------------------

class SenFormatError(ValueError):
    """A reply the controller would refuse (it stops RSI on one)."""


_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_OPEN = re.compile(rf"<({_NAME})((?:\s+{_NAME}\s*=\s*(?:\"[^\"<]*\"|'[^'<]*'))*)\s*(/?)>")
_CLOSE = re.compile(rf"</({_NAME})\s*>")
_ATTR = re.compile(rf"({_NAME})\s*=\s*(?:\"([^\"<]*)\"|'([^'<]*)')")
_TEXT = re.compile(r"[^<]*")
_DECL = re.compile(r"\s*<\?xml[^?<>]*\?>")
_ENTITY = re.compile(r"&(amp|lt|gt|quot|apos);")
_ENTITIES = {"amp": "&", "lt": "<", "gt": ">", "quot": '"', "apos": "'"}
_BAD_AMP = re.compile(r"&(?!(?:amp|lt|gt|quot|apos);)")


def _unescape(s: str) -> str:
    if "&" not in s:
        return s
    if _BAD_AMP.search(s):
        raise SenFormatError("entity reference other than the five predefined ones")
    return _ENTITY.sub(lambda m: _ENTITIES[m.group(1)], s)


@dataclass
class SenReply:
    """One reply as the controller reads it."""

    type: str
    ipoc: str
    elements: dict[str, tuple[dict[str, str], str]]  # name -> (attributes, text)


def read_sen(data: bytes) -> SenReply:
    """Read one ``<Sen Type=..>...<IPOC>n</IPOC></Sen>`` datagram; SenFormatError if it is not one."""
    if len(data) > _MAX_REPLY_BYTES:
        raise SenFormatError("reply too long")
    try:
        s = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SenFormatError("reply is not UTF-8") from None
    if "<!" in s:
        raise SenFormatError("DTD, comment or CDATA in a reply")
    pos = 0
    m = _DECL.match(s)
    if m:
        pos = m.end()
    while pos < len(s) and s[pos].isspace():
        pos += 1
    m = _OPEN.match(s, pos)
    if not m or m.group(1) != "Sen" or m.group(3):
        raise SenFormatError("reply does not start with <Sen ...>")
    root_attrs = {a.group(1): _unescape(a.group(2) if a.group(2) is not None else a.group(3))
                  for a in _ATTR.finditer(m.group(2))}
    pos = m.end()
    elements: dict[str, tuple[dict[str, str], str]] = {}
    while True:
        t = _TEXT.match(s, pos)
        if t.group(0).strip():
            raise SenFormatError("text directly inside <Sen>")
        pos = t.end()
        c = _CLOSE.match(s, pos)
        if c:
            if c.group(1) != "Sen":
                raise SenFormatError(f"unexpected </{c.group(1)}>")
            pos = c.end()
            break
        o = _OPEN.match(s, pos)
        if not o:
            raise SenFormatError(f"not a well-formed element at byte {pos}")
        name = o.group(1)
        attrs = {a.group(1): _unescape(a.group(2) if a.group(2) is not None else a.group(3))
                 for a in _ATTR.finditer(o.group(2))}
        pos = o.end()
        text = ""
        if not o.group(3):
            t = _TEXT.match(s, pos)
            text = _unescape(t.group(0))
            pos = t.end()
            c = _CLOSE.match(s, pos)
            if not c or c.group(1) != name:
                raise SenFormatError(f"<{name}> is not closed (or has children)")
            pos = c.end()
        if name in elements:
            raise SenFormatError(f"<{name}> twice")
        elements[name] = (attrs, text)
        if len(elements) > _MAX_CHILDREN:
            raise SenFormatError("too many elements")
    if s[pos:].strip():
        raise SenFormatError("data after </Sen>")
    if "Type" not in root_attrs:
        raise SenFormatError("<Sen> has no Type")
    if "IPOC" not in elements:
        raise SenFormatError("no <IPOC>")
    ipoc = elements["IPOC"][1].strip()
    if not ipoc.isascii() or not ipoc.isdigit():
        raise SenFormatError(f"IPOC {ipoc[:20]!r} is not a number")
    return SenReply(type=root_attrs["Type"], ipoc=ipoc, elements=elements)


def correction_of(reply: SenReply, tag: str) -> tuple[float, ...] | None:
    """The six correction values (mm, deg) of ``tag`` in a reply; None if the element is absent."""
    el = reply.elements.get(tag)
    if el is None:
        return None
    attrs = el[0]
    out = []
    for k in KEYS6:
        if k not in attrs:
            raise SenFormatError(f"<{tag}> has no {k}")
        try:
            v = float(attrs[k])
        except ValueError:
            raise SenFormatError(f"<{tag} {k}> is not a number") from None
        if not math.isfinite(v):
            raise SenFormatError(f"<{tag} {k}> is not finite")
        out.append(v)
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# Writing a <Rob> packet: string formatting, optional shuffled order and varying precision.
# ---------------------------------------------------------------------------------------------

def write_rob(ipoc: int, rist: tuple[float, ...], *, rsol: tuple[float, ...] | None = None,
              aipos: tuple[float, ...] | None = None, delay: int | None = None,
              extras: tuple[str, ...] = (), rng: random.Random | None = None,
              decimals: int = 5) -> bytes:
    """One <Rob Type="KUKA"> datagram. With ``rng``, element order and number precision vary."""

    def num(v: float) -> str:
        d = rng.choice((0, 1, 2, 3, 4, 5, 6)) if rng is not None else decimals
        return f"{v:.{d}f}"

    def frame(tag: str, names: tuple[str, ...], vals: tuple[float, ...]) -> str:
        return "<" + tag + "".join(f' {n}="{num(v)}"' for n, v in zip(names, vals, strict=True)) + "/>"

    parts = [frame("RIst", KEYS6, rist)]
    if rsol is not None:
        parts.append(frame("RSol", KEYS6, rsol))
    if aipos is not None:
        parts.append(frame("AIPos", ("A1", "A2", "A3", "A4", "A5", "A6"), aipos))
    if delay is not None:
        parts.append(f'<Delay D="{delay}"/>')
    parts.extend(extras)
    if rng is not None:
        rng.shuffle(parts)
    return ('<Rob Type="KUKA">' + "".join(parts) + f"<IPOC>{ipoc}</IPOC></Rob>").encode("ascii")


# ---------------------------------------------------------------------------------------------
# The controller
# ---------------------------------------------------------------------------------------------

@dataclass
class KukaOptions:
    """How the stand-in behaves; poses in mm and deg (X Y Z A B C) as the controller reports them."""

    gateway: tuple[str, int] = ("127.0.0.1", 49152)  # IP_NUMBER and PORT of RSI_EthernetConfig.xml
    cycle_s: float = 0.004  # 0.004 (#IPO_FAST) or 0.012 (#IPO)
    ipoc_start: int = 1_000_000  # the controller's ms clock at RSI_ON
    ipoc_step: int | None = None  # IPOC units per cycle; default: the cycle in ms (4 or 12)
    reply_deadline_s: float | None = None  # a reply must arrive this soon after the send; default: a cycle
    sen_type: str = "ImFree"  # SENTYPE: a reply with another Type stops RSI
    correction_tag: str = "RKorr"
    timeout: int = 100  # the ETHERNET object's Timeout: late cycles in a row that stop RSI
    holdon: bool = False  # HOLDON=1: a late cycle reuses the last correction; 0: zero (recommended)
    poscorr_mm: float = 5.0  # POSCORR-style limit of the total translation correction per axis, mm
    poscorr_deg: float = 5.0  # the same for rotations, deg
    lag_s: float = 0.008  # first-order tracking lag of RIst behind RSol, s (0: none)
    delay_cycles: int = 1  # RIst shows the set-point this many cycles late
    start_pose: tuple[float, ...] = (1200.0, 0.0, 1500.0, 0.0, 90.0, 0.0)
    start_axes: tuple[float, ...] = (0.0, -90.0, 90.0, 0.0, 45.0, 0.0)
    send_rsol: bool = True
    send_aipos: bool = True
    send_delay: bool = True
    field_extras: bool = False  # also send Tech, DiL, Digout, Source1, EIPos, GearTorque ...
    vary: bool = False  # shuffle element order and vary number precision (exercises parsers)
    seed: int = 1
    stop_tag: str = "Stop"  # <Stop>1</Stop> ends RSI motion
    realtime: bool = True  # ask for SCHED_FIFO (carries on without it)
    rt_priority: int = 30  # below robot_gw's 40: on one host the gateway must not be preempted by us
    # A real controller's own monitoring trips on jerky set-points: count commanded accelerations (the
    # change of the per-cycle correction, over cycle^2) above these limits. The tolerance covers the
    # rounding of corrections to the reply's decimals.
    accel_limit_mps2: float = 2.0
    rot_accel_limit_radps2: float = 4.0
    accel_tolerance: float = 0.05  # m/s^2 (rad/s^2 for rotation)


@dataclass
class Report:
    """What happened, for people and for tests."""

    cycles: int = 0
    replies_ok: int = 0
    late: int = 0  # cycles without an acceptable reply by the deadline (<Delay D> reports these + skipped)
    max_consecutive_late: int = 0
    late_cycles: list[int] = field(default_factory=list)  # indices of the first 100 late cycles
    late_ipocs: list[int] = field(default_factory=list)  # IPOCs of the first LATE_IPOCS_KEPT late cycles
    late_arrivals: int = 0  # replies with the right IPOC that arrived after the deadline
    stale_replies: int = 0  # replies with another cycle's IPOC
    foreign_datagrams: int = 0
    timed_out: bool = False
    stopped_reason: str = ""
    error: str = ""
    nonzero_corrections: int = 0
    poscorr_clamped: int = 0
    accel_over_limit: int = 0  # cycles whose commanded acceleration was over the configured limit
    max_commanded_accel_mps2: float = 0.0  # translation, from the corrections actually applied
    max_commanded_rot_accel_radps2: float = 0.0
    accel_limit_mps2: float = 0.0  # the limit counted against (KukaOptions)
    sim_overruns: int = 0  # the stand-in itself woke up late for a send (host jitter, not the gateway)
    sim_skipped_cycles: int = 0
    start_pose: list[float] = field(default_factory=list)
    final_pose: list[float] = field(default_factory=list)  # RIst, mm/deg
    final_rsol: list[float] = field(default_factory=list)
    total_correction: list[float] = field(default_factory=list)
    reply_latency_ms: dict[str, float] = field(default_factory=dict)
    duration_s: float = 0.0
    scheduling: str = ""

    def text(self) -> str:
        """A human summary."""
        lat = self.reply_latency_ms
        return "\n".join([
            f"kuka stand-in: {self.cycles} cycles in {self.duration_s:.2f} s, stopped: {self.stopped_reason}"
            + (f" ({self.error})" if self.error else ""),
            f"  replies on time {self.replies_ok}, late {self.late}"
            f" (max in a row {self.max_consecutive_late}),"
            f" late arrivals {self.late_arrivals}, stale {self.stale_replies}, timeout: {self.timed_out}",
            f"  reply latency ms p50 {lat.get('p50', 0):.3f} p99 {lat.get('p99', 0):.3f}"
            f" max {lat.get('max', 0):.3f}; own overruns {self.sim_overruns}",
            f"  start pose {_fmt(self.start_pose)}",
            f"  final pose {_fmt(self.final_pose)} (RIst), rsol {_fmt(self.final_rsol)}",
            f"  total correction {_fmt(self.total_correction)},"
            f" nonzero corrections {self.nonzero_corrections},"
            f" POSCORR clamps {self.poscorr_clamped}",
            f"  commanded acceleration max {self.max_commanded_accel_mps2:.2f} m/s^2,"
            f" {self.accel_over_limit} cycles over {self.accel_limit_mps2:.2f} m/s^2",
        ])


def _fmt(v: list[float]) -> str:
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"


class KukaStandIn:
    """The robot controller: run() sends packets on its own clock until stopped, timed out or done."""

    def __init__(self, opts: KukaOptions, on_cycle: Callable[[KukaStandIn], None] | None = None) -> None:
        self.opts = opts
        self.on_cycle = on_cycle
        self.pose: tuple[float, ...] = tuple(opts.start_pose)  # RIst, mm/deg; replaced whole each cycle
        self.rsol: tuple[float, ...] = tuple(opts.start_pose)
        self.ipoc = opts.ipoc_start
        self.report = Report(start_pose=list(opts.start_pose))
        self._stop = threading.Event()
        self._corr = [0.0] * 6  # total correction applied so far (after POSCORR)
        self._prev_k = (0.0,) * 6  # the correction applied in the previous cycle (mm, deg)
        self.report.accel_limit_mps2 = opts.accel_limit_mps2
        self._last_k = (0.0,) * 6
        self._rng = random.Random(opts.seed) if opts.vary else None
        n = max(1, opts.delay_cycles)
        self._lag = deque([tuple(opts.start_pose)] * n, maxlen=n)

    def pose_si(self) -> tuple[float, ...]:
        """RIst in m and rad, KUKA order (x y z, A about z, B about y, C about x), like RobotState.pose."""
        p = self.pose
        return (p[0] / MM_PER_M, p[1] / MM_PER_M, p[2] / MM_PER_M,
                p[3] / DEG_PER_RAD, p[4] / DEG_PER_RAD, p[5] / DEG_PER_RAD)

    def stop(self, reason: str = "stopped") -> None:
        """Ask run() to end after the current cycle."""
        if not self.report.stopped_reason:
            self.report.stopped_reason = reason
        self._stop.set()

    def _count_accel(self, k: tuple[float, ...]) -> None:
        """The commanded acceleration of this cycle: change of the correction, over cycle^2."""
        o = self.opts
        rep = self.report
        p = self._prev_k
        ts2 = o.cycle_s * o.cycle_s
        a_t = math.sqrt(sum((k[i] - p[i]) ** 2 for i in range(3))) / MM_PER_M / ts2
        a_r = math.sqrt(sum((k[i] - p[i]) ** 2 for i in range(3, 6))) / DEG_PER_RAD / ts2
        self._prev_k = tuple(k)
        rep.max_commanded_accel_mps2 = max(rep.max_commanded_accel_mps2, a_t)
        rep.max_commanded_rot_accel_radps2 = max(rep.max_commanded_rot_accel_radps2, a_r)
        if a_t > o.accel_limit_mps2 + o.accel_tolerance or a_r > o.rot_accel_limit_radps2 + o.accel_tolerance:
            rep.accel_over_limit += 1

    def _apply(self, k: tuple[float, ...]) -> None:
        """Relative mode: add the correction to the set-point; POSCORR clamps the total silently."""
        o = self.opts
        self._count_accel(k)
        for i in range(6):
            lim = o.poscorr_mm if i < 3 else o.poscorr_deg
            v = self._corr[i] + k[i]
            if v > lim or v < -lim:
                self.report.poscorr_clamped += 1
                v = max(-lim, min(lim, v))
            self._corr[i] = v
        self.rsol = tuple(s + c for s, c in zip(o.start_pose, self._corr, strict=True))
        if any(k):
            self.report.nonzero_corrections += 1

    def _track(self) -> None:
        """RIst follows RSol through a delay line and a first-order lag."""
        o = self.opts
        if o.delay_cycles > 0:
            target = self._lag[0]
            self._lag.append(self.rsol)
        else:
            target = self.rsol
        if o.lag_s <= 0:
            self.pose = target
        else:
            a = 1.0 - math.exp(-o.cycle_s / o.lag_s)
            self.pose = tuple(p + a * (t - p) for p, t in zip(self.pose, target, strict=True))

    def run(self, duration: float | None = None) -> Report:
        """Send packets until ``duration`` s pass, stop() is called, RSI times out or a reply stops it."""
        o = self.opts
        rep = self.report
        step = o.ipoc_step if o.ipoc_step is not None else max(1, round(o.cycle_s * 1000))
        deadline_ns = int((o.reply_deadline_s or o.cycle_s) * NS_PER_S)
        cycle_ns = int(o.cycle_s * NS_PER_S)
        rep.scheduling = _enter_realtime(o) if o.realtime else "normal scheduling"
        sock, gw = self._open()
        lat = LatencyHistogram()  # constant memory over hours (sim/spool.py)
        consecutive = 0
        t0 = time.monotonic_ns()
        end = None if duration is None else t0 + int(duration * NS_PER_S)
        k = 0
        try:
            while not self._stop.is_set():
                t_cycle = t0 + k * cycle_ns
                now = time.monotonic_ns()
                if end is not None and t_cycle >= end:
                    self.stop("duration")
                    break
                if now > t_cycle + cycle_ns:  # the stand-in missed whole cycles (host jitter): skip them
                    missed = (now - t_cycle) // cycle_ns
                    rep.sim_skipped_cycles += missed
                    k += missed
                    continue
                if now < t_cycle:
                    time.sleep((t_cycle - now) / NS_PER_S)
                elif now - t_cycle > cycle_ns // 4:
                    rep.sim_overruns += 1
                self._drain(sock, gw)
                ipoc = o.ipoc_start + k * step
                self.ipoc = ipoc
                sent_real, sent_mono = self._send(sock, gw, ipoc)
                got = self._await_reply(
                    sock, gw, str(ipoc), sent_real, sent_mono + deadline_ns, deadline_ns, lat
                )
                if self._stop.is_set() and got is None and rep.stopped_reason not in ("", "stopped"):
                    break  # a reply stopped RSI (malformed, wrong type, Stop=1)
                if got is None:
                    consecutive += 1
                    self._late(k, ipoc, consecutive)
                else:
                    consecutive = 0
                    rep.replies_ok += 1
                    self._last_k = got
                    self._apply(got)
                self._track()
                if self.on_cycle is not None:
                    self.on_cycle(self)
                k += 1
        finally:
            sock.close()
            rep.duration_s = (time.monotonic_ns() - t0) / NS_PER_S
            rep.final_pose = list(self.pose)
            rep.final_rsol = list(self.rsol)
            rep.total_correction = list(self._corr)
            rep.reply_latency_ms = lat.summary()
        return rep

    def _open(self) -> tuple[socket.socket, tuple[str, int]]:
        """The robot's UDP socket (kernel receive stamps where the OS gives them) and robot_gw's address."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stamp_arrivals(sock)  # the replies' arrival stamps
        sock.bind(("0.0.0.0", 0))
        return sock, (socket.gethostbyname(self.opts.gateway[0]), self.opts.gateway[1])

    def _send(self, sock: socket.socket, gw: tuple[str, int], ipoc: int) -> tuple[int, int]:
        """This cycle's <Rob> packet to robot_gw; returns when it went (real and monotonic ns)."""
        o, rep = self.opts, self.report
        pkt = write_rob(
            ipoc, self.pose, rsol=self.rsol if o.send_rsol else None,
            aipos=o.start_axes if o.send_aipos else None,
            # every cycle that had no reply in time: late ones and the ones this stand-in
            # skipped while its host stalled it (a real controller never skips: it counts them late)
            delay=rep.late + rep.sim_skipped_cycles if o.send_delay else None,
            extras=_FIELD_EXTRAS if o.field_extras else (), rng=self._rng,
        )
        sent_real = time.time_ns()
        sent_mono = time.monotonic_ns()
        with contextlib.suppress(OSError):
            sock.sendto(pkt, gw)
        rep.cycles += 1
        return sent_real, sent_mono

    def _late(self, k: int, ipoc: int, consecutive: int) -> None:
        """A cycle without its reply in time: hold on (HOLDON) or zero, and an RSI timeout after too many."""
        o, rep = self.opts, self.report
        rep.late += 1
        if len(rep.late_cycles) < 100:
            rep.late_cycles.append(k)
        if len(rep.late_ipocs) < LATE_IPOCS_KEPT:  # the trace's rows where the robot, not
            rep.late_ipocs.append(ipoc)  # the gateway, decided the correction (zero)
        rep.max_consecutive_late = max(rep.max_consecutive_late, consecutive)
        self._apply(self._last_k if o.holdon else (0.0,) * 6)
        if consecutive >= o.timeout:
            rep.timed_out = True
            rep.error = f"{KSS_RSI_TIMEOUT}: {consecutive} late cycles in a row"
            self.stop("timeout")

    def _drain(self, sock: socket.socket, gw: tuple[str, int]) -> None:
        """Datagrams left over from earlier cycles: too late to use."""
        sock.setblocking(False)
        try:
            while True:
                try:
                    _data, addr = sock.recvfrom(_MAX_REPLY_BYTES)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                if addr != gw:
                    self.report.foreign_datagrams += 1
                else:
                    self.report.stale_replies += 1
        finally:
            sock.setblocking(True)

    def _await_reply(self, sock: socket.socket, gw: tuple[str, int], ipoc: str, sent_real: int,
                     deadline_mono: int, deadline_ns: int, lat: LatencyHistogram) -> tuple[float, ...] | None:
        """This cycle's correction if an acceptable reply arrives by the deadline, else None."""
        o = self.opts
        rep = self.report
        while True:
            # Past the deadline, still look once at what is queued: the kernel stamp, not our wake-up,
            # decides whether the gateway was late.
            remaining = max(0, deadline_mono - time.monotonic_ns())
            sock.settimeout(remaining / NS_PER_S)
            try:
                data, ancdata, _f, addr = sock.recvmsg(_MAX_REPLY_BYTES, ANC_SIZE)
            except (TimeoutError, BlockingIOError):
                return None
            except OSError:  # e.g. ICMP port unreachable: nobody is listening
                continue
            arrived = kernel_arrival_ns(ancdata)
            if addr != gw:
                rep.foreign_datagrams += 1
                continue
            try:
                reply = read_sen(data)
                if reply.type != o.sen_type:
                    rep.error = f"Sen Type {reply.type[:40]!r} is not SENTYPE {o.sen_type!r}"
                    self.stop("wrong_sen_type")
                    return None
                if reply.ipoc != ipoc:
                    rep.stale_replies += 1
                    continue
                k = correction_of(reply, o.correction_tag)
            except SenFormatError as exc:
                rep.error = f"malformed reply: {exc}"
                self.stop("malformed_reply")
                return None
            stop = reply.elements.get(o.stop_tag)
            if stop is not None and stop[1].strip() not in ("", "0"):
                rep.error = f"<{o.stop_tag}>{stop[1].strip()[:10]}</{o.stop_tag}> received"
                self.stop("stop_requested")
                return None
            latency = arrived - sent_real
            lat.append(latency * MS_PER_NS)
            if latency > deadline_ns:
                rep.late_arrivals += 1
                return None
            return k if k is not None else (0.0,) * 6


def _enter_realtime(o: KukaOptions) -> str:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(o.rt_priority))
        return f"SCHED_FIFO priority {o.rt_priority}"
    except (OSError, AttributeError) as exc:
        msg = f"SCHED_FIFO not permitted ({getattr(exc, 'strerror', exc)}); normal priority"
        print(f"kuka stand-in: {msg}", file=sys.stderr)
        return msg


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------

def _floats6(text: str) -> tuple[float, ...]:
    vals = tuple(float(v) for v in text.split(","))
    if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError("expected six finite numbers X,Y,Z,A,B,C")
    return vals


def build_parser() -> argparse.ArgumentParser:
    """Options of ``hrc-sim-kuka``."""
    p = argparse.ArgumentParser(prog="hrc-sim-kuka", description=__doc__.splitlines()[0])
    p.add_argument("--gateway", default="127.0.0.1:49152", metavar="HOST:PORT",
                   help="where the gateway listens (IP_NUMBER:PORT of RSI_EthernetConfig.xml)")
    p.add_argument("--cycle-ms", type=float, choices=(4.0, 12.0), default=4.0,
                   help="4 (#IPO_FAST) or 12 (#IPO)")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: until SIGTERM)")
    p.add_argument("--ipoc-start", type=int, default=1_000_000)
    p.add_argument("--ipoc-step", type=int, default=None,
                   help="IPOC units per cycle (default: the cycle in ms)")
    p.add_argument("--reply-deadline-ms", type=float, default=None, help="default: one cycle")
    p.add_argument("--sen-type", default="ImFree", help="SENTYPE")
    p.add_argument("--correction-tag", default="RKorr")
    p.add_argument("--timeout", type=int, default=100, help="late cycles in a row that stop RSI")
    p.add_argument("--holdon", action=argparse.BooleanOptionalAction, default=False,
                   help="HOLDON=1 on the correction: a late cycle repeats the last correction")
    p.add_argument("--poscorr-mm", type=float, default=5.0,
                   help="total translation correction limit per axis, mm")
    p.add_argument("--poscorr-deg", type=float, default=5.0,
                   help="total rotation correction limit per axis, deg")
    p.add_argument("--lag-ms", type=float, default=8.0, help="first-order tracking lag of RIst (0: none)")
    p.add_argument("--delay-cycles", type=int, default=1, help="RIst delay behind RSol, cycles")
    p.add_argument("--start-pose", type=_floats6, default=KukaOptions.start_pose, metavar="X,Y,Z,A,B,C")
    p.add_argument("--field-extras", action=argparse.BooleanOptionalAction, default=False,
                   help="also send Tech, DiL, Digout, Source1, EIPos, GearTorque ... elements")
    p.add_argument("--vary", action=argparse.BooleanOptionalAction, default=False,
                   help="shuffle element order and vary number precision")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="ask for SCHED_FIFO")
    p.add_argument("--report", metavar="FILE", help="write the report as JSON here")
    p.add_argument("--rsi-config", metavar="FILE",
                   help="the robot's RSI_EthernetConfig.xml (e.g. from hrc kuka-files): the gateway's "
                        "address, "
                        "SENTYPE, the correction and its HOLDON, the SEND list and a noted Timeout come from "
                        "it, replacing --gateway, --sen-type, --correction-tag, --holdon and --timeout")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hrc-sim-kuka``; exit 0 after the duration, 3 on RSI timeout, 4 on another stop."""
    a = build_parser().parse_args(argv)
    host, _, port = a.gateway.rpartition(":")
    if not host or not port.isdigit():
        print(f"kuka stand-in: --gateway {a.gateway!r} is not HOST:PORT", file=sys.stderr)
        return 2
    opts = KukaOptions(
        gateway=(host, int(port)), cycle_s=a.cycle_ms / 1000.0, ipoc_start=a.ipoc_start,
        ipoc_step=a.ipoc_step,
        reply_deadline_s=None if a.reply_deadline_ms is None else a.reply_deadline_ms / 1000.0,
        sen_type=a.sen_type, correction_tag=a.correction_tag, timeout=a.timeout, holdon=a.holdon,
        poscorr_mm=a.poscorr_mm, poscorr_deg=a.poscorr_deg, lag_s=a.lag_ms / 1000.0,
        delay_cycles=a.delay_cycles, start_pose=a.start_pose, field_extras=a.field_extras, vary=a.vary,
        seed=a.seed, realtime=a.realtime,
    )
    if a.rsi_config:
        try:
            with open(a.rsi_config, "rb") as f:
                rc = rsi_config.read_rsi_config(f.read())
        except OSError as exc:
            print(f"kuka stand-in: --rsi-config {a.rsi_config}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        except rsi_config.RsiConfigError as exc:
            print(f"kuka stand-in: --rsi-config {a.rsi_config}: {exc}", file=sys.stderr)
            return 2
        opts = dataclasses.replace(opts, **rc.kuka_options())  # type: ignore[arg-type]
    robot = KukaStandIn(opts)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: robot.stop("signal"))
    rep = robot.run(a.duration)
    print(rep.text(), flush=True)
    if a.report:
        with open(a.report, "w", encoding="utf-8") as f:
            json.dump(asdict(rep), f, indent=1)
    if rep.timed_out:
        return 3
    return 0 if rep.stopped_reason in ("duration", "signal") else 4


if __name__ == "__main__":
    sys.exit(main())
