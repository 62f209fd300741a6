"""``hrc health SERVICE``: ask one service's own health queryable; exit 0 only if it answers ok.

Made for container healthchecks (docker compose ``healthcheck: test``) and scripts: one query over a
client session to the cell's router, one line on stdout, exit code 0 (healthy), 1 (answered not ok,
or no answer in time) or 2 (cannot reach the router: wrong address, credentials or certificates).
"""

from __future__ import annotations

import argparse
import sys

import msgspec
import zenoh

from common.bus import query_one, zenoh_config
from common.messages import DEFAULT_CELL, SERVICES, Health, Keys, decode
from hrc import argcheck, findcell

EXIT_OK, EXIT_UNHEALTHY, EXIT_UNREACHABLE = 0, 1, 2


def check(session: zenoh.Session, keys: Keys, service: str, timeout: float) -> tuple[int, str]:
    """(exit code, one-line verdict) for one service's health answer."""
    data = query_one(session, keys.health(service), timeout=timeout)
    if data is None:
        return EXIT_UNHEALTHY, f"{service}: no health answer within {timeout:.1f} s"
    try:
        h = decode(data, Health)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        return EXIT_UNHEALTHY, f"{service}: malformed health answer ({exc})"
    if h.service != service:
        return EXIT_UNHEALTHY, f"{service}: answer came from {h.service!r}"
    if not h.ok:
        return EXIT_UNHEALTHY, f"{service}: not ok after {h.uptime_s:.1f} s: {h.last_error or 'no detail'}"
    return EXIT_OK, f"{service}: ok, up {h.uptime_s:.1f} s"


def run(args: argparse.Namespace) -> int:
    """Open a client session, check, close."""
    conf = zenoh_config(args.zenoh, args.connect, None, "client")
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"{args.service}: cannot reach the router: {exc}")
        return EXIT_UNREACHABLE
    try:
        code, line = check(session, Keys(args.cell), args.service, args.timeout)
    finally:
        session.close()
    print(line)
    return code


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``hrc health`` and ``python -m hrc.tools.health``."""
    p.add_argument("service", nargs="?", choices=SERVICES, help="the service to ask")
    p.add_argument("--service", dest="service_opt", choices=SERVICES, help="same as the positional SERVICE")
    p.add_argument("--cell", default=None,
                   help=f"cell name: keys live under hrc/<cell>/ (default {DEFAULT_CELL})")
    p.add_argument("--zenoh", metavar="FILE",
                   help="Zenoh client config (json5), e.g. deploy/zenoh/monitor.json5")
    p.add_argument("--connect", metavar="ENDPOINT", action="append", default=[],
                   help="the router's endpoint, e.g. tls/127.0.0.1:7447 (default: the config's)")
    p.add_argument("--timeout", type=argcheck.positive_seconds, default=2.0,
                   help="seconds to wait for the answer")
    findcell.add_options(p)


def _func(args: argparse.Namespace) -> int:
    findcell.apply(args, "hrc health")
    args.service = args.service or args.service_opt
    if not args.service:
        print("hrc health: name the service (positional SERVICE or --service)", file=sys.stderr)
        return EXIT_UNREACHABLE
    return run(args)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc health`` to the umbrella command."""
    p = sub.add_parser("health", help="ask one service's health queryable (exit 0 if ok)",
                       description=__doc__)
    add_arguments(p)
    p.set_defaults(func=_func)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m hrc.tools.health``."""
    p = argparse.ArgumentParser(prog="python -m hrc.tools.health", description=__doc__.splitlines()[0])
    add_arguments(p)
    return _func(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
