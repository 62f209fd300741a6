"""The umbrella command ``hrc``: one sub-command per module under hrc/cell, hrc/tools, hrc/experiments.

Each sub-command module exposes ``register(subparsers)`` that adds its parser and sets
``func(args) -> int``; modules not yet present are simply not offered.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import importlib.util
import sys

from hrc.argcheck import OneLineParser

SUBCOMMANDS: tuple[str, ...] = (
    "cell.up", "experiments.command", "tools.monitor", "tools.plot", "tools.health", "tools.foxglove_live",
    "tools.topic", "tools.info", "tools.replay", "cell.kuka_files", "cell.check", "tools.param",
)
"""Modules under hrc/ that register a sub-command (the command's name is the module's choice):
running a cell (cell/), watching one (tools/), the offline studies (experiments/)."""
DISTRIBUTION = "hrc-admittance"


def version() -> str:
    """The installed package's version (the source tree's pyproject when not installed)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The ``hrc`` parser with every available sub-command registered."""
    parser = OneLineParser(
        prog="hrc", description="Adaptive admittance hand-guiding cell (Shen et al. 2022)."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        module = f"hrc.{name}"
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hrc`` console script."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
