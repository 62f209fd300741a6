"""``python -m hrc.cell.probe``: the small steps compose needs to start the cell in order.

- ``--http URL``: exit 0 once URL answers 200 (the stand-in sensor's calibration page is served), so
  that sensor_gw, which refuses to start without it, waits for it (the sim's healthcheck);
- ``--tcp HOST:PORT``: exit 0 if a TCP connection to HOST:PORT opens (the router image made from
  this project, compose's override deploy/overrides/router-image.yml: healthy once its TLS listener
  accepts; the connection is closed at once, before any TLS);
- ``--go FILE``: create FILE (the stand-in robot waits for it before RSI_ON, ``sim.cell --go-file``),
  keep it ``--hold`` seconds, remove it, so that a later ``up`` does not find a stale one.

No Zenoh, no cell access: it only opens one local page or port, or writes one file in a shared volume.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

EXIT_OK, EXIT_FAILED = 0, 1
HTTP_OK = 200


def http_ok(url: str, timeout: float) -> tuple[bool, str]:
    """Whether ``url`` answers 200 within ``timeout`` seconds, and a one-line verdict."""
    try:
        with urllib.request.urlopen(url, timeout=timeout) as res:
            if res.status == HTTP_OK:
                return True, f"{url}: 200"
            return False, f"{url}: HTTP {res.status}"
    except (urllib.error.URLError, OSError, ValueError) as exc:
        return False, f"{url}: {exc}"


def tcp_open(address: str, timeout: float) -> tuple[bool, str]:
    """Whether a TCP connection to ``address`` (HOST:PORT) opens within ``timeout`` seconds."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        return False, f"{address}: not HOST:PORT"
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return True, f"{address}: accepts connections"
    except OSError as exc:
        return False, f"{address}: {exc}"


def go(path: Path, hold_s: float) -> tuple[bool, str]:
    """Create the go file, keep it ``hold_s`` seconds (the waiter polls every 20 ms), remove it."""
    try:
        path.touch()
    except OSError as exc:
        return False, f"cannot create {path}: {exc}"
    time.sleep(hold_s)
    path.unlink(missing_ok=True)
    return True, f"{path}: created, held {hold_s:g} s, removed"


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit 0 on success, 1 otherwise, 2 for a bad command line."""
    ap = argparse.ArgumentParser(prog="python -m hrc.cell.probe", description=__doc__.splitlines()[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--http", metavar="URL", help="exit 0 if URL answers 200")
    what.add_argument("--tcp", metavar="HOST:PORT", help="exit 0 if a TCP connection to HOST:PORT opens")
    what.add_argument("--go", metavar="FILE", type=Path, help="create FILE, hold it, remove it")
    ap.add_argument("--timeout", type=float, default=2.0,
                    help="--http, --tcp: seconds to wait for the answer")
    ap.add_argument("--hold", type=float, default=3.0, help="--go: seconds the file stays")
    args = ap.parse_args(argv)
    if args.http:
        ok, line = http_ok(args.http, args.timeout)
    elif args.tcp:
        ok, line = tcp_open(args.tcp, args.timeout)
    else:
        ok, line = go(args.go, args.hold)
    print(line)
    return EXIT_OK if ok else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
