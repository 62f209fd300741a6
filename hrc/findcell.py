"""The tools find the cell: ``--run DIR`` (an ``hrc up`` run directory) gives them its cell name, the
monitor's credentials and the router's endpoint; with none of --run, --connect and --zenoh, the
newest live run under ./out is used, and the tool says which on stderr.

An ``hrc up`` run writes ``run.json`` into its directory (its pid, cell, endpoint and the read-only
Zenoh config); a run is live while that pid is an ``hrc up``. Nothing here opens a session.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from common.messages import DEFAULT_CELL

RUN_FILE = "run.json"
RUNS_ROOT = Path("out")  # hrc up's default run directories: ./out/run-<time>


def read_run(run_dir: Path) -> dict | None:
    """A run directory's run.json as a dict with cell, endpoint and zenoh, or None."""
    try:
        info = json.loads((run_dir / RUN_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or not all(isinstance(info.get(k), str) for k in ("cell", "endpoint",
                                                                                      "zenoh")):
        return None
    return info


def live_pid(run_dir: Path) -> int | None:
    """The pid of the ``hrc up`` that runs in ``run_dir`` now (its run.json, a live process), or None."""
    try:
        pid = int(json.loads((run_dir / RUN_FILE).read_text())["pid"])
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except (OSError, ValueError, KeyError, TypeError):
        return None
    argv = cmdline.split(b"\0")
    return pid if pid != os.getpid() and b"up" in argv and any(b"hrc" in a for a in argv) else None


def newest_live_run(root: Path = RUNS_ROOT) -> Path | None:
    """The live run under ``root`` that started last, or None."""
    runs = [d for d in (root.glob("*/") if root.is_dir() else []) if live_pid(d) is not None]
    if not runs:
        return None
    return max(runs, key=lambda d: float((read_run(d) or {}).get("started_unix", 0.0)))


def run_dir_arg(text: str) -> str:
    """argparse type of ``--run DIR``: a directory holding an hrc up run's run.json."""
    if read_run(Path(text)) is None:
        raise argparse.ArgumentTypeError(f"{text}: not an hrc up run directory (no readable {RUN_FILE})")
    return text


def add_options(p: argparse.ArgumentParser) -> None:
    """``--run DIR`` for a tool that reaches the cell."""
    p.add_argument("--run", metavar="DIR", type=run_dir_arg,
                   help="an hrc up run directory: its cell, credentials and router (default, with none of "
                        "--connect and --zenoh: the newest live run under ./out)")


def apply(args: argparse.Namespace, tool: str, connect_is_list: bool = True) -> str | None:
    """Fill ``args.cell``, ``args.zenoh``, ``args.connect`` (and ``args.mode`` client) from --run or
    the newest live run, and say on stderr which run; the run directory used, or None."""
    chosen = Path(args.run) if getattr(args, "run", None) else None
    if chosen is None and not args.connect and not args.zenoh:
        chosen = newest_live_run()
        if chosen is not None:
            print(f"{tool}: using the live hrc up run in {chosen} (give --run DIR, or --connect and "
                  "--zenoh, for another)", file=sys.stderr)
    info = read_run(chosen) if chosen is not None else None
    if info is None:
        if getattr(args, "cell", None) is None:
            args.cell = DEFAULT_CELL
        return None
    if getattr(args, "cell", None) is None:
        args.cell = info["cell"]
    zconf = Path(info["zenoh"])
    args.zenoh = str(zconf if zconf.is_absolute() else chosen / zconf)
    args.connect = [info["endpoint"]] if connect_is_list else info["endpoint"]
    if hasattr(args, "mode"):
        args.mode = "client"
    return str(chosen)
