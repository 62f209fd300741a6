"""How much of the dataflow a recorder crash lost: run the simulated cell, kill -9 the recorder in the
middle (``hrc up --kill recorder@T``; hrc up restarts it), then read every file it wrote (the killed
one up to its cut, the restarted one whole) and look for holes in each dataflow key's sequence.

    .venv/bin/python -m bench.recorder_gap --duration 40 --kill-at 15
    .venv/bin/python -m bench.recorder_gap --run-dir out/some-run   # analyse an existing run

A hole is a run of sequence numbers in no file; its length in time is the distance between the
stamps (the publishers' own ``stamp_ns``) of the samples on either side. Goal (issue 8): at most
0.25 s of dataflow lost around a crash.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from common.messages import DEFAULT_CELL, TYPE_BY_TOPIC
from common.procs import child_env, source_root
from core.units import NS_PER_S
from recording import iter_messages

GOAL_S = 0.25


def holes(samples: dict[int, int]) -> list[dict]:
    """Runs of missing sequence numbers in ``{seq: stamp_ns}``, each with its length in seconds."""
    seqs = sorted(samples)
    out = []
    for a, b in itertools.pairwise(seqs):
        if b > a + 1:
            out.append({"after_seq": a, "missing": b - a - 1,
                        "seconds": round((samples[b] - samples[a]) / NS_PER_S, 4)})
    return out


def analyse(rec_dir: Path, cell: str) -> dict:
    """Every dataflow key's samples over all files in ``rec_dir``; holes and repeats across files."""
    files = sorted(p for p in rec_dir.glob("*.mcap") if not p.name.endswith(".salvaged.mcap"))
    per_key: dict[str, dict[int, int]] = {f"hrc/{cell}/{t}": {} for t in TYPE_BY_TOPIC}
    per_file = []
    for path in files:
        seen = 0
        for channel, _schema, message in iter_messages(path):  # reads a cut file up to the cut
            if channel.topic in per_key:
                m = json.loads(message.data)
                per_key[channel.topic].setdefault(m["seq"], m["stamp_ns"])
                seen += 1
        per_file.append({"file": path.name, "dataflow_messages": seen})
    report = {"files": per_file, "keys": {}}
    worst = 0.0
    for key, samples in per_key.items():
        if not samples:
            continue
        hs = holes(samples)
        lost_s = max((h["seconds"] for h in hs), default=0.0)
        worst = max(worst, lost_s)
        report["keys"][key.split("/", 2)[2]] = {
            "samples": len(samples), "first_seq": min(samples), "last_seq": max(samples),
            "holes": hs[:10], "missing": sum(h["missing"] for h in hs), "largest_hole_s": lost_s}
    report["largest_hole_s"] = worst
    report["goal_met"] = worst <= GOAL_S
    return report


def main(argv: list[str] | None = None) -> int:
    """Run the drill (or take a run directory) and print the report."""
    ap = argparse.ArgumentParser(prog="python -m bench.recorder_gap", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="seconds of RSI cycling")
    ap.add_argument("--kill-at", type=float, default=15.0, help="kill -9 the recorder this long after RSI_ON")
    ap.add_argument("--run-dir", type=Path, help="analyse this existing hrc up run instead")
    ap.add_argument("--cell", default=DEFAULT_CELL)
    ap.add_argument("--json", type=Path, help="also write the report here")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    run_dir = args.run_dir
    if run_dir is None:
        run_dir = Path("out").resolve() / f"recorder-gap-{time.strftime('%Y%m%d-%H%M%S')}"
        cmd = [sys.executable, "-m", "hrc", "up", "--scenario", "soak", "--duration", str(args.duration),
               "--kill", f"recorder@{args.kill_at}", "--out", str(run_dir), "--cell", args.cell,
               "--summary", str(run_dir / "summary.json"), "--no-plot", "--quiet"]
        subprocess.run(cmd, env=child_env(source_root()), check=False, timeout=args.duration + 300)
    report = analyse(run_dir / "recordings", args.cell)
    report.update(run_dir=str(run_dir), load_before=[round(x, 2) for x in load0],
                  load_after=[round(x, 2) for x in os.getloadavg()],
                  date_utc=time.strftime("%Y-%m-%d %H:%M", time.gmtime()))
    events = run_dir / "summary.json"
    if events.exists():
        s = json.loads(events.read_text())
        report["hrc_up_events"] = s.get("events", [])
        report["recorder_restarts"] = s.get("restarts", {}).get("recorder", 0)
    print(json.dumps(report, indent=2))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0 if report["goal_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
