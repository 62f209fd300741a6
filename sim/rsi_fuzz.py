"""Hostile RSI datagrams: real <Rob> packets mutated the ways a broken or malicious sender would.

Used by the fuzz test (tests/test_robot_gw_fuzz.py) and the benchmark (bench/bench_robot_gw.py
--fuzz) against the real robot_gw process. It plays the hostile network, so it shares nothing
with robot_gw's codec: the base packets come from the KUKA stand-in's writer (sim.kuka.write_rob)
and real packets published by the public RSI drivers (docs/RSI.md); the mutations are byte-level.
"""

from __future__ import annotations

import contextlib
import encodings.aliases
import random
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from common.procs import udp_drops_at
from sim.kuka import SenFormatError, correction_of, read_sen, write_rob

REAL_ROB = (
    b'<Rob Type="KUKA"><RIst X="5.32000" Y="6.4" Z="111.30000" A="12.20000" B="0.00000" C="12.50000"/>'
    b'<AIPos A1="8.2" A2="0" A3="0" A4="0" A5="0" A6="-12.50000"/>'
    b'<EIPos E1="1000.00000" E2="0" E3="0" E4="0" E5="0" E6="6000.00000"/><Delay D="11"/>'
    b"<IPOC>357</IPOC></Rob>"
)
"""A real <Rob> packet as the public RSI drivers document it (docs/RSI.md), as it is."""

ENCODING_NAMES: tuple[str, ...] = (
    "bogus", "rot13", "hex", "zlib", "base64", "bz2", "uu", "quopri", "idna", "punycode", "utf-7",
    "utf-16", "UTF-16LE", "utf-32", "unicode_escape", "raw_unicode_escape", "undefined", "mbcs",
    "latin1", "cp1252", "shift_jis", "euc_jp", "gb18030", "big5", "cp037", "iso2022_jp",
    "UTF-8", "utf-8", "ISO-8859-1", "US-ASCII", "", " ", "x" * 300, "utf\x00-8", "\u00e9",
    *sorted(set(encodings.aliases.aliases) | set(encodings.aliases.aliases.values())),
)
"""Declared encodings: the crashers of issue 8, every Python codec name and alias, and junk."""

BOMS = (b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff", b"\x00\x00\xfe\xff", b"\xff\xfe\x00\x00")

BAD_IPOCS = (
    "-4", "+4", "", " ", "4.0", "0x10", "1e3", "9" * 19, "1" + "0" * 19, "18446744073709551616",
    "9" * 40, "9" * 4000, "\u0661\u0662\u0663", "\uff11\uff12", "12 34", "&#49;2", "4<!--c-->4",
    "<![CDATA[12]]>", "999999999999999999", "0", "00000000000000000004",
)
"""IPOC texts: negative, signed, empty, 19-20-digit and huge, non-ASCII digits, and some a parser
may accept (an 18-digit far-future IPOC, 0, a character reference) that then test the IPOC clock."""

BAD_NUMBERS = ("nan", "NaN", "inf", "-inf", "1e999", "1_0", "\u0661", "0x1", "", " ", "1,5", "--1",
               "1e", ".", "5" * 400)

ENTITY_DOCS = (
    b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">'
    b'<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;">]><Rob><RIst X="&lol3;" Y="0" Z="0" A="0" B="0" C="0"/>'
    b"<IPOC>4</IPOC></Rob>",
    b'<!DOCTYPE r [<!ENTITY e SYSTEM "file:///etc/passwd">]><Rob><RIst X="0" Y="0" Z="0" A="0" B="0"'
    b' C="0"/><IPOC>&e;</IPOC></Rob>',
    b'<!DOCTYPE r [<!ENTITY % p SYSTEM "http://127.0.0.1:1/x.dtd"> %p;]><Rob><IPOC>4</IPOC></Rob>',
)


def _declare(rng: random.Random, data: bytes) -> bytes:
    name = rng.choice(ENCODING_NAMES)
    q = rng.choice(("'", '"'))
    ws = rng.choice((" ", "  ", "\t", "\n", " \r\n "))
    decl = f"<?xml version={q}1.0{q}{ws}encoding{rng.choice(('=', ' = '))}{q}{name}{q}?>"
    return decl.encode("utf-8", "surrogatepass") + data


def _bom(rng: random.Random, data: bytes) -> bytes:
    if rng.random() < 0.3:  # the whole document really in UTF-16
        return b"\xff\xfe" + data.decode("latin-1").encode("utf-16-le")
    return rng.choice(BOMS) + data


def _entity(rng: random.Random, data: bytes) -> bytes:
    if rng.random() < 0.4:
        return rng.choice(ENTITY_DOCS)
    ref = rng.choice(("&nope;", "&#0;", "&#x110000;", "&#65;", "&amp;", "&lt;", "&#xD800;", "&"))
    pos = data.find(b'X="') + 3 if rng.random() < 0.5 else data.find(b"<IPOC>") + 6
    return data[:pos] + ref.encode() + data[pos:]


def _nest(rng: random.Random, data: bytes) -> bytes:
    depth = rng.choice((2, 3, 50, 1000, 5000))
    pos = data.find(b"<IPOC>")
    return data[:pos] + b"<a>" * depth + b"</a>" * depth + data[pos:]


def _ipoc(rng: random.Random, data: bytes) -> bytes:
    start = data.rfind(b"<IPOC>")
    end = data.rfind(b"</IPOC>")
    if start < 0 or end < start:
        return data
    return data[:start + 6] + rng.choice(BAD_IPOCS).encode("utf-8") + data[end:]


def _number(rng: random.Random, data: bytes) -> bytes:
    key = rng.choice((b'X="', b'Y="', b'C="', b'D="'))
    pos = data.find(key)
    if pos < 0:
        return data
    end = data.find(b'"', pos + 3)
    return data[:pos + 3] + rng.choice(BAD_NUMBERS).encode("utf-8") + data[end:]


def _non_utf8(rng: random.Random, data: bytes) -> bytes:
    junk = bytes(rng.choice((0x80, 0xC0, 0xC3, 0xE2, 0xED, 0xF4, 0xF8, 0xFE, 0xFF, 0x00, 0x1B))
                 for _ in range(rng.randint(1, 4)))
    pos = rng.randint(0, len(data))
    return data[:pos] + junk + data[pos:]


def _truncate(rng: random.Random, data: bytes) -> bytes:
    return data[:rng.randint(0, max(0, len(data) - 1))]


def _flip(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 6)):
        if b:
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def _structure(rng: random.Random, data: bytes) -> bytes:
    choice = rng.randrange(6)
    if choice == 0:
        return data.replace(b"<Rob", b"<Sen", 1).replace(b"</Rob>", b"</Sen>")
    if choice == 1:
        return data.replace(b"</Rob>", b"<IPOC>8</IPOC></Rob>")
    if choice == 2:
        return data.replace(b"</Rob>", b"<!-- c --><?pi x?><![CDATA[x]]></Rob>")
    if choice == 3:
        return data + b"trailing"
    if choice == 4:
        return data.replace(b"</Rob>", b"<E/>" * 600 + b"</Rob>")
    return data.replace(b"<RIst", b"<Nope", 1)


def _oversize(rng: random.Random, data: bytes) -> bytes:
    pad = b"<P/>" * rng.choice((8300, 9000))  # 33-36 KB: over the 32 KiB cap, under 64 KB
    return data.replace(b"</Rob>", pad + b"</Rob>")


def _random_bytes(rng: random.Random, data: bytes) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randint(0, 200)))


MUTATIONS: dict[str, Callable[[random.Random, bytes], bytes]] = {
    "declaration": _declare, "bom": _bom, "entity": _entity, "nesting": _nest, "ipoc": _ipoc,
    "number": _number, "non_utf8": _non_utf8, "truncate": _truncate, "flip": _flip,
    "structure": _structure, "oversize": _oversize, "random": _random_bytes,
}
_WEIGHTS = {"declaration": 6, "bom": 2, "entity": 2, "nesting": 2, "ipoc": 4, "number": 3, "non_utf8": 3,
            "truncate": 3, "flip": 3, "structure": 2, "oversize": 0.2, "random": 1}
_NAMES = tuple(MUTATIONS)
_W = tuple(_WEIGHTS[n] for n in _NAMES)


class Fuzzer:
    """Mutated real packets, 1-3 mutations each, reproducible from ``seed``."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.used: dict[str, int] = dict.fromkeys(_NAMES, 0)

    def base(self, ipoc: int) -> bytes:
        """A valid packet to start from: the real example or the stand-in's writer, varied."""
        rng = self.rng
        if rng.random() < 0.3:
            return REAL_ROB.replace(b"<IPOC>357<", f"<IPOC>{ipoc}<".encode())
        pose = tuple(rng.uniform(-2000.0, 2000.0) for _ in range(3)) + tuple(
            rng.uniform(-180.0, 180.0) for _ in range(3))
        return write_rob(ipoc, pose, rsol=pose, aipos=(0.0,) * 6, delay=rng.randint(0, 50), rng=rng)

    def datagram(self, ipoc: int) -> bytes:
        """One hostile datagram built on a packet carrying ``ipoc``."""
        data = self.base(ipoc)
        for name in self.rng.choices(_NAMES, _W, k=self.rng.choice((1, 1, 2, 3))):
            self.used[name] += 1
            data = MUTATIONS[name](self.rng, data)
        return data[:65000]


# ---------------------------------------------------------------------------------------------
# A valid 4 ms stream with hostile datagrams in between, over real UDP (the test's and bench's run)
# ---------------------------------------------------------------------------------------------

@dataclass
class FuzzReport:
    """What one run sent and what came back (replies judged by the stand-in's own reader)."""

    valid_sent: int = 0
    valid_answered: int = 0
    unanswered: list[int] = field(default_factory=list)  # IPOCs of valid packets with no reply
    fuzz_sent: int = 0  # hostile datagrams handed to the kernel
    send_failed: int = 0  # hostile datagrams the kernel refused to send (not counted in fuzz_sent)
    fuzz_replies: int = 0  # hostile datagrams answered (they had a readable IPOC)
    bad_replies: int = 0  # replies the controller would refuse (it stops RSI on one)
    nonzero_fuzz_replies: int = 0  # answers to hostile datagrams that carried a correction
    bad_examples: list[str] = field(default_factory=list)
    client_drops: int = 0  # replies the kernel dropped at this side's sockets (not robot_gw's doing)
    elapsed_s: float = 0.0
    used: dict[str, int] = field(default_factory=dict)


class _Listener(threading.Thread):
    """Collects replies on one socket: IPOCs of readable ones, counts of the rest."""

    def __init__(self, sock: socket.socket, report: FuzzReport) -> None:
        super().__init__(daemon=True)
        self.sock = sock
        self.report = report
        self.ipocs: set[int] = set()
        self.replies = 0
        self.nonzero = 0
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.replies += 1
            try:
                r = read_sen(data)
                k = correction_of(r, "RKorr")
            except SenFormatError as exc:
                self.report.bad_replies += 1
                if len(self.report.bad_examples) < 10:
                    self.report.bad_examples.append(f"{exc}: {data[:120]!r}")
                continue
            if k is not None and any(v != 0.0 for v in k):
                self.nonzero += 1
            self.ipocs.add(int(r.ipoc))


SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)  # Linux; needs CAP_NET_ADMIN, else ignored
CLIENT_RCVBUF_BYTES = 8 * 1024 * 1024


def run_stream(gateway: tuple[str, int], n_fuzz: int, per_cycle: int = 5, cycle_s: float = 0.004,
               seed: int = 0, ipoc_start: int = 1_000_000, settle_s: float = 2.0) -> FuzzReport:
    """Send a valid <Rob> every ``cycle_s`` (IPOC +4) and ``per_cycle`` hostile datagrams after each,
    until ``n_fuzz`` were sent; then wait ``settle_s`` for the last replies."""
    rep = FuzzReport()
    fuzz = Fuzzer(seed)
    valid = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    hostile = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listeners = []
    try:
        for s in (valid, hostile):
            s.bind(("127.0.0.1", 0))
            s.settimeout(0.05)
            with contextlib.suppress(OSError):  # room for replies while this process is descheduled
                s.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, CLIENT_RCVBUF_BYTES)
        lv, lh = _Listener(valid, rep), _Listener(hostile, rep)
        listeners = [lv, lh]
        for lst in listeners:
            lst.start()
        sent: list[int] = []
        t0 = time.monotonic()
        k = 0
        pose = (1200.0, 0.0, 1500.0, 0.0, 90.0, 0.0)
        while rep.fuzz_sent + rep.send_failed < n_fuzz:
            ipoc = ipoc_start + 4 * k
            valid.sendto(write_rob(ipoc, pose, rsol=pose, aipos=(0.0,) * 6, delay=0), gateway)
            sent.append(ipoc)
            for _ in range(min(per_cycle, n_fuzz - rep.fuzz_sent - rep.send_failed)):
                try:
                    hostile.sendto(fuzz.datagram(ipoc + 2), gateway)
                except OSError:  # e.g. no buffer space: the datagram never left
                    rep.send_failed += 1
                else:
                    rep.fuzz_sent += 1
            k += 1
            delay = t0 + k * cycle_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        t_end = time.monotonic() + settle_s
        while time.monotonic() < t_end and not set(sent) <= lv.ipocs:
            time.sleep(0.05)
        rep.elapsed_s = time.monotonic() - t0
        rep.client_drops = sum(udp_drops_at(s.getsockname()[1]) or 0 for s in (valid, hostile))
    finally:
        for lst in listeners:
            lst.stop.set()
            lst.join(timeout=1.0)
        valid.close()
        hostile.close()
    rep.valid_sent = len(sent)
    rep.unanswered = [i for i in sent if i not in lv.ipocs]
    rep.valid_answered = rep.valid_sent - len(rep.unanswered)
    rep.fuzz_replies = lh.replies
    rep.nonzero_fuzz_replies = lh.nonzero
    rep.used = dict(fuzz.used)
    return rep
