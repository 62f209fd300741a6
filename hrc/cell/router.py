"""An embedded Zenoh router (``python -m hrc.cell.router``): the cell's hub when no zenohd is installed.

The Python binding runs as a router with the same json5 configuration a zenohd would take, so the
embedded default and a production router enforce the same settings.
"""

from __future__ import annotations

import argparse
import sys

import zenoh

from common.bus import Stopper, zenoh_config


def main(argv: list[str] | None = None) -> int:
    """Run a Zenoh router until SIGTERM or SIGINT."""
    parser = argparse.ArgumentParser(prog="python -m hrc.cell.router", description=__doc__.splitlines()[0])
    parser.add_argument("--zenoh", metavar="FILE", help="router configuration (json5)")
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="endpoint to listen on (default tcp/127.0.0.1:7447)")
    args = parser.parse_args(argv)
    listen = args.listen or ([] if args.zenoh else ["tcp/127.0.0.1:7447"])
    stopper = Stopper().install()
    try:
        session = zenoh.open(zenoh_config(args.zenoh, None, listen, "router"))
    except zenoh.ZError as exc:
        print(f"hrc router: cannot start: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"hrc router: listening on {', '.join(listen) or 'the configured endpoints'}",
              file=sys.stderr, flush=True)
        stopper.wait()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
