"""Argument checks of the ``hrc`` commands: every value is judged while parsing, before anything starts.

Each checker is an argparse ``type=``: it returns the value or raises ArgumentTypeError with the
allowed range, which the parser prints as one line (:class:`OneLineParser`) and exits 2. Nothing
here touches a process or a session.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

PORT_MIN, PORT_MAX = 1, 65535


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose error is one line on stderr (no usage block, no traceback), exit 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (PROG --help)`` and exit 2."""
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def parsed_by(parse: Callable[[str], object]) -> Callable[[str], str]:
    """A checker that the text parses with ``parse`` (its ValueError is the message); passes the text on."""
    def check(text: str) -> str:
        try:
            parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text

    return check


def _fmt(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:g}"


def number(lo: float = -math.inf, hi: float = math.inf, unit: str = "", *, lo_open: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """A checker of a finite number in [lo, hi] (``lo_open``: lo itself excluded), in ``unit``."""
    left = "(" if lo_open else "["
    kind = "an integer" if integer else "a number"
    right = ")" if math.isinf(hi) else "]"
    want = f"{kind} in {left}{_fmt(lo)}, {_fmt(hi)}{right}" + (f" {unit}" if unit else "")

    def check(text: str) -> float:
        try:
            v: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"want {want}, got {text!r}") from None
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            raise argparse.ArgumentTypeError(f"want {want}, got {text}")
        return v

    check.__name__ = "number"  # argparse names the type in its message when it is not ours
    return check


positive_seconds = number(0.0, math.inf, "s", lo_open=True)
"""A duration: finite and above 0 s."""


def port(text: str) -> int:
    """A TCP/UDP port number, 1-65535."""
    return int(number(PORT_MIN, PORT_MAX, integer=True)(text))


def existing_file(text: str) -> str:
    """A path to a file that exists and can be read."""
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if not os.access(p, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text}: not readable")
    return text


def existing_dir(text: str) -> str:
    """A path to a directory that exists."""
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no such directory")
    return text


def writable_file(text: str) -> str:
    """A file to be written later: its directory exists and is writable, and it is not a directory."""
    p = Path(text)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory; want a file name")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: its directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text}: not writable")
    return text


def usable_dir(text: str) -> str:
    """A directory to be created or used: not a file, and its nearest existing ancestor writable."""
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file; want a directory")
    probe = p
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not os.access(probe if str(probe) else Path("."), os.W_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot create or write it ({probe} is not writable)")
    return text


def endpoint(text: str) -> str:
    """A Zenoh endpoint ``tcp/HOST:PORT`` or ``tls/HOST:PORT`` (tcp is taken as tls by hrc up)."""
    proto, sep, rest = text.partition("/")
    host, colon, num = rest.rpartition(":")
    if proto not in ("tcp", "tls") or not sep or not colon or not host:
        raise argparse.ArgumentTypeError(f"want tls/HOST:PORT (or tcp/HOST:PORT), got {text!r}")
    try:
        port(num)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"port of {text!r}: want an integer in [1, 65535]") from None
    return text
