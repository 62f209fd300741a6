"""What a history cache costs a 4 ms publisher: plain Zenoh publisher vs common.bus's history
publisher (a zenoh-ext AdvancedPublisher with a cache), same key, same QoS, same subscriber.

Two sessions in one process, linked over loopback TCP (one clock, so the one-way latency is exact);
the publisher puts a 120-byte payload every ``--period-ms``, the subscriber (inline callback, as on
the cycle path) notes the arrival. Blocks of the two kinds alternate (ABAB...) so that the
machine's load falls on both alike. Reported per kind: the time inside ``put()`` and the one-way
latency, p50 / p99 / max, in microseconds.

    .venv/bin/python -m bench.bench_history --blocks 6 --per-block 2000
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import struct
import sys
import time
from pathlib import Path

import zenoh

from common.bus import declare_history_publisher, inline, percentiles
from common.procs import free_port
from core.units import NS_PER_US

PAYLOAD_BYTES = 120  # about a RobotState's MessagePack size
STAMP = struct.Struct("<q")
DRAIN_S = 0.5  # after a block, how long late samples may still arrive and count


def session(listen: str | None = None, connect: str | None = None) -> zenoh.Session:
    """A peer session with multicast scouting off."""
    c = zenoh.Config()
    c.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        c.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps([connect]))
    return zenoh.open(c)


def run_block(pub: object, n: int, period_s: float,
              arrivals: dict[int, int]) -> tuple[list[float], list[float]]:
    """``n`` paced puts; returns (put call times, one-way latencies), microseconds."""
    calls, lats = [], []
    pad = bytes(PAYLOAD_BYTES - STAMP.size)
    t_next = time.perf_counter()
    for _ in range(n):
        t_next += period_s
        delay = t_next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t0 = time.perf_counter_ns()
        pub.put(STAMP.pack(t0) + pad)  # type: ignore[attr-defined]
        calls.append((time.perf_counter_ns() - t0) / NS_PER_US)
    time.sleep(DRAIN_S)  # the last samples arrive; later ones are not counted (n < sent)
    for sent, got in arrivals.items():
        lats.append((got - sent) / NS_PER_US)
    arrivals.clear()
    return calls, lats


def main(argv: list[str] | None = None) -> int:
    """Run the ABAB comparison and print a table (and JSON with --json)."""
    ap = argparse.ArgumentParser(prog="python -m bench.bench_history", description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=6, help="blocks per kind")
    ap.add_argument("--per-block", type=int, default=2000, help="puts per block")
    ap.add_argument("--period-ms", type=float, default=4.0)
    ap.add_argument("--history-s", type=float, default=5.0, help="the history publisher's window")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = session(listen=ep)
    b = session(connect=ep)
    arrivals: dict[int, int] = {}

    def on_sample(s: zenoh.Sample) -> None:
        arrivals[STAMP.unpack_from(s.payload.to_bytes())[0]] = time.perf_counter_ns()

    rate = 1000.0 / args.period_ms
    kinds = {
        "plain": lambda k: a.declare_publisher(k, express=True, priority=zenoh.Priority.REAL_TIME),
        "history": lambda k: declare_history_publisher(a, k, rate_hz=rate, history_s=args.history_s,
                                                       express=True, priority=zenoh.Priority.REAL_TIME),
    }
    res: dict[str, dict[str, list[float]]] = {k: {"put": [], "latency": []} for k in kinds}
    load0 = os.getloadavg()
    try:
        for i in range(args.blocks):
            for kind, make in kinds.items():
                key = f"bench/history/{kind}/{i}"
                sub = b.declare_subscriber(key, inline(on_sample))
                pub = make(key)
                time.sleep(0.3)  # discovery
                run_block(pub, 50, args.period_ms / 1000, arrivals)  # warm-up, not counted
                calls, lats = run_block(pub, args.per_block, args.period_ms / 1000, arrivals)
                res[kind]["put"] += calls
                res[kind]["latency"] += lats
                pub.undeclare()
                sub.undeclare()
    finally:
        b.close()
        a.close()
    load1 = os.getloadavg()
    out = {"machine": f"{platform.machine()}, nproc {os.cpu_count()}, Python {platform.python_version()}",
           "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
           "load_before": [round(x, 2) for x in load0], "load_after": [round(x, 2) for x in load1],
           "per_kind": {k: {m: percentiles(v) for m, v in d.items()} for k, d in res.items()},
           "sent": args.blocks * args.per_block}
    print(f"{out['machine']}, {out['date_utc']} UTC, load {load0[0]:.2f} -> {load1[0]:.2f}; "
          f"{args.blocks} blocks x {args.per_block} puts per kind, every {args.period_ms} ms")
    print(f"{'kind':8s} {'what':8s} {'n':>7s} {'p50 us':>8s} {'p99 us':>8s} {'max us':>9s}")
    for k, d in out["per_kind"].items():
        for m, p in d.items():
            print(f"{k:8s} {m:8s} {int(p['n']):7d} {p['p50']:8.1f} {p['p99']:8.1f} {p['max']:9.1f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
