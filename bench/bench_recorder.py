"""Recorder throughput: the MCAP writer alone, then the recorder process fed through Zenoh.

Command: ``.venv/bin/python -m bench.bench_recorder`` (from the repo root; ``--quick`` for a
short run). Prints one line per measurement and a Markdown table to paste in bench/RESULTS.md.

1. Writer alone: pre-encoded messages of the five dataflow types through the recorder's public
   RecordingWriter (decode, JSON, MCAP, zstd or lz4), timed end to end including the final summary.
2. Through Zenoh: a recorder process (``python -m services.recorder``, default config, so at
   nice 10) and a publisher process at a fixed total rate for a few seconds; after SIGTERM the
   file is read back and every (key, seq) counted. Loss = published - recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

import zenoh

from bench import REPO
from common import procs
from common.bus import query_one, zenoh_config
from common.messages import Keys, encode
from common.procs import child_env, free_port
from common.samples import messages_of_every_type
from recording import FileSettings, RecordingWriter, iter_messages

TYPES = 5  # the dataflow types: wrench, robot state, command, approved, safety status
BATCH_S = 0.001  # the publisher paces itself in 1 ms batches
STOP_TIMEOUT_S = 120.0  # the recorder drains its queue and finishes the file on SIGTERM


def bench_writer(n: int, compression: str) -> dict:
    """Messages per second through the writer alone."""
    keys = Keys("bench")
    payloads = []
    for seq in range(1, n // TYPES + 1):
        for key, msg in messages_of_every_type(keys, seq, time.time_ns())[:TYPES]:
            payloads.append((key, encode(msg)))
    with tempfile.TemporaryDirectory() as d:
        w = RecordingWriter(FileSettings(output_dir=d, compression=compression), "bench")
        t0 = time.perf_counter()
        for i, (key, data) in enumerate(payloads):
            w.write(key, data, time.time_ns())
            if i % 256 == 0:
                w.tick()
        w.close()
        dt = time.perf_counter() - t0
        size = sum(Path(f).stat().st_size for f in w.stats.files)
    return {"messages": len(payloads), "seconds": dt, "msg_per_s": len(payloads) / dt,
            "payload_mb_per_s": w.stats.payload_bytes / dt / 1e6, "file_bytes_per_msg": size / len(payloads)}


def publish(endpoint: str, cell: str, rate: float, seconds: float) -> None:
    """The publisher process: ``rate`` messages/s in all, round-robin over the five types."""
    keys = Keys(cell)
    session = zenoh.open(zenoh_config(connect=[endpoint]))
    try:
        samples = messages_of_every_type(keys, 1, 1)[:TYPES]
        pubs = [session.declare_publisher(key) for key, _ in samples]
        per_batch = rate * BATCH_S
        sent = 0
        seq = 0
        owed = 0.0
        t0 = time.perf_counter()
        t_next = t0
        while t_next - t0 < seconds:
            owed += per_batch
            while owed >= TYPES:
                seq += 1
                stamp = time.time_ns()
                for pub, (_, msg) in zip(pubs, messages_of_every_type(keys, seq, stamp)[:TYPES],
                                         strict=True):
                    pub.put(encode(msg))
                sent += TYPES
                owed -= TYPES
            t_next += BATCH_S
            delay = t_next - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        elapsed = time.perf_counter() - t0
        time.sleep(0.3)
        for p in pubs:
            p.undeclare()
    finally:
        session.close()
    print(json.dumps({"sent": sent, "seconds": elapsed, "rate": sent / elapsed}), flush=True)


def bench_zenoh(rate: float, seconds: float) -> dict:
    """Start a recorder and a publisher process, count what reached the file."""
    cell = "b" + uuid.uuid4().hex[:8]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = Keys(cell)
    with tempfile.TemporaryDirectory() as d:
        rec = procs.start("services.recorder", "--cell", cell, "--listen", endpoint, "--output-dir", d,
                          cwd=REPO, env=child_env(REPO))
        try:
            session = zenoh.open(zenoh_config(connect=[endpoint]))
            try:
                deadline = time.monotonic() + 30
                while query_one(session, keys.health("recorder"), timeout=0.5) is None:
                    if time.monotonic() > deadline or rec.poll() is not None:
                        raise RuntimeError("recorder did not come up")
            finally:
                session.close()
            pub = procs.run("bench.bench_recorder", "publish", endpoint, cell, str(rate), str(seconds),
                            cwd=REPO, env=child_env(REPO), timeout=seconds + 60)
            if pub.returncode != 0:
                raise RuntimeError(pub.stderr)
            published = json.loads(pub.stdout.strip().splitlines()[-1])
            t_drain = time.monotonic()
        finally:
            _code, out, _err = procs.stop(rec, timeout=STOP_TIMEOUT_S)
        t_stop = time.monotonic() - t_drain
        summary = json.loads(out.strip().splitlines()[-1])
        seen = set()
        for f in summary["files"]:
            for channel, _, message in iter_messages(Path(d) / Path(f).name):
                if channel.topic.endswith(("ft/wrench", "robot/state", "controller/command",
                                           "safety/approved", "safety/status")):
                    seen.add((channel.topic, message.sequence))
    return {"target": rate, "published": published["sent"], "pub_rate": published["rate"],
            "recorded": len(seen), "lost": published["sent"] - len(seen), "drops": summary["drops"],
            "stop_s": t_stop}


def machine() -> str:
    return (f"{os.cpu_count()} cores ({platform.machine()}), {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer messages, shorter runs")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("publish", help="(internal) the publisher process")
    p.add_argument("endpoint")
    p.add_argument("cell")
    p.add_argument("rate", type=float)
    p.add_argument("seconds", type=float)
    args = parser.parse_args()
    if args.command == "publish":
        publish(args.endpoint, args.cell, args.rate, args.seconds)
        return 0

    print(f"machine: {machine()}")
    n = 50_000 if args.quick else 300_000
    rows = []
    for comp in ("zstd", "lz4"):
        r = bench_writer(n, comp)
        print(f"writer alone, {comp}: {r['msg_per_s']:,.0f} msg/s, {r['payload_mb_per_s']:.1f} MB/s in, "
              f"{r['file_bytes_per_msg']:.0f} B/msg on disk ({r['messages']} messages)")
        rows.append(f"| writer alone ({comp}) | {r['msg_per_s']:,.0f} msg/s | - | "
                    f"{r['file_bytes_per_msg']:.0f} B/msg on disk |")
    seconds = 2.0 if args.quick else 5.0
    rates = (10_000, 20_000) if args.quick else (10_000, 20_000, 30_000, 40_000, 60_000)
    best = 0.0
    for rate in rates:
        r = bench_zenoh(rate, seconds)
        print(f"through Zenoh, target {rate:,} msg/s: published {r['published']} at {r['pub_rate']:,.0f}/s, "
              f"recorded {r['recorded']}, lost {r['lost']} (recorder drops {r['drops']}), "
              f"stop took {r['stop_s']:.1f} s")
        rows.append(f"| Zenoh, {rate:,} msg/s target | {r['pub_rate']:,.0f} msg/s published for "
                    f"{seconds:.0f} s | lost {r['lost']} of {r['published']} | recorder drops {r['drops']} |")
        if r["lost"] == 0:
            best = max(best, r["pub_rate"])
    print(f"highest sustained rate without loss: {best:,.0f} msg/s")
    print("\n| measurement | rate | loss | notes |\n| --- | --- | --- | --- |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
