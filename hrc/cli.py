"""The umbrella command ``hrc``: one sub-command per module under hrc/cell, hrc/tools, hrc/experiments.

Each sub-command module exposes ``register(subparsers)`` that adds its parser and sets
``func(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys

from hrc.argcheck import OneLineParser

COMMANDS: dict[str, str] = {
    "up": "hrc.cell.up", "experiment": "hrc.experiments.command", "monitor": "hrc.tools.monitor",
    "plot": "hrc.tools.plot", "health": "hrc.tools.health", "foxglove": "hrc.tools.foxglove_live",
    "topic": "hrc.tools.topic", "info": "hrc.tools.info", "replay": "hrc.tools.replay",
    "kuka-files": "hrc.cell.kuka_files", "check": "hrc.cell.check", "param": "hrc.tools.param",
}
"""Each sub-command and the module that registers it: running a cell (cell/), watching one (tools/),
the offline studies (experiments/). ``hrc COMMAND ...`` imports that module alone (the others bring
matplotlib, the stand-ins and more: seconds on a loaded machine, before a tool that must answer
within 5 s has even started); ``hrc``, ``hrc --help`` and a wrong name build all."""
DISTRIBUTION = "hrc-admittance"


def version() -> str:
    """The installed package's version (the source tree's pyproject when not installed)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``hrc`` parser with every sub-command registered, or only ``only``'s (a COMMANDS name)."""
    parser = OneLineParser(
        prog="hrc", description="Adaptive admittance hand-guiding cell (Shen et al. 2022)."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hrc`` console script."""
    words = sys.argv[1:] if argv is None else argv
    lone = words[0] if words and words[0] in COMMANDS else None  # "hrc COMMAND ...": that module alone
    args = build_parser(lone).parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
