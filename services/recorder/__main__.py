"""``python -m services.recorder``: record a cell's whole key space into MCAP files.

The wiring only: the command line (``cli``), then ``main``: the runner's session (the process
niced first, so Zenoh's threads are too), :class:`services.recorder.shell.RecorderShell` on it,
a one-line JSON summary at the end. ``python -m services.recorder salvage FILE`` repairs a file a
killed recorder left behind.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import msgspec

from common import runner
from common.runner import EXIT_FAILED, EXIT_OK, EXIT_REFUSED, Launch, Policy, Refusal, Service
from recording import NotMcapError, RecordingWriter, default_out, salvage, scene_for
from services.recorder.config import RecorderConfig
from services.recorder.shell import RecorderShell

SERVICE = "recorder"
PROG = "hrc-recorder"


def main(conf: Launch[RecorderConfig]) -> int:
    """Record until SIGTERM or SIGINT; finish the file; print a one-line JSON summary."""
    cfg = conf.config
    svc = Service(SERVICE, conf, Policy(nice=cfg.nice))  # the recorder yields the CPU to the control path
    scene, scene_warning = scene_for(cfg.scene_from if cfg.foxglove else "", conf.config_path)
    writer = RecordingWriter(cfg, conf.keys.cell, metadata={"recorder_pid": str(os.getpid()),
                                                            "scene_from": scene.source}, scene=scene)
    with svc:
        shell = RecorderShell(svc, cfg, writer)
        svc.announce()
        svc.log("info", "started", cell=conf.keys.cell, nice=svc.niceness, priority="lowered (os.nice)",
                output_dir=str(Path(cfg.output_dir).resolve()), compression=cfg.compression,
                chunk_max_s=cfg.chunk_max_s, rotate_bytes=cfg.rotate_bytes, rotate_s=cfg.rotate_s)
        if scene_warning:
            svc.log("warn", "scene_incomplete", detail=scene_warning)
        shell.run()
        svc.log("info", "stopping", queued=len(shell.intake.queue))
    print(json.dumps({"event": "summary", **shell.summary()}), flush=True)
    failed = shell.thread.write_errors or shell.writer.stats.write_errors  # a full disk: exit 1
    return EXIT_OK if not failed else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    """Options of the recorder, and its ``salvage`` sub-command."""
    parser = runner.parser(PROG, "Record every message of a cell into MCAP files (Foxglove).")
    parser.add_argument("--output-dir", metavar="DIR", help="override the config's output_dir")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sv = sub.add_parser("salvage", help="rewrite a file left by a killed recorder as a valid MCAP file")
    sv.add_argument("file", metavar="FILE", type=Path)
    sv.add_argument("--out", metavar="FILE", type=Path, help="output (default: FILE.salvaged.mcap)")
    return parser


def run_salvage(args: argparse.Namespace) -> int:
    """The ``salvage`` sub-command: print how many messages were recovered."""
    out = args.out or default_out(args.file)
    try:
        result = salvage(args.file, out)
    except (OSError, NotMcapError, ValueError) as exc:
        print(f"salvage: {args.file}: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    state = "file was whole" if result.complete else f"stopped at byte {result.stopped_at}: {result.reason}"
    print(f"recovered {result.messages} messages in {result.chunks} chunks from {args.file} -> {out} "
          f"({state})")
    return EXIT_OK


def cli(argv: list[str] | None = None) -> int:
    """Entry point of ``hrc-recorder`` and ``python -m services.recorder``."""
    args = build_parser().parse_args(argv)
    if args.command == "salvage":
        return run_salvage(args)
    try:
        conf = runner.launch(args, RecorderConfig)
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    if args.output_dir:
        conf = conf.with_config(msgspec.structs.replace(conf.config, output_dir=args.output_dir))
    return main(conf)


if __name__ == "__main__":
    sys.exit(cli())
