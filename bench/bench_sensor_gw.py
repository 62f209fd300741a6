"""sensor_gw at the highest RDT rate: does it keep up without backlog, and how long does a sample take?

Command: ``.venv/bin/python -m bench.bench_sensor_gw [--rate 7812] [--duration 10]``

With ``--stalls N [--stall-ms 80 200]``: the stand-in holds the link N times for a seeded random
80-200 ms (its records delivered in one burst at the end, the gateway's restart request held and
acted on 5 ms late), one stall every 2.5 s, and the benchmark reports per stall the time from the
release to the first wrench published, the share of the records the sensor sent in the second
after the release that were published, and the gateway's counters against the stand-in's and the
kernel's ground truth (records held and sent before acting, datagrams dropped on the socket).

Runs the ATI stand-in (``python -m sim.ati``) and sensor_gw (``python -m services.sensor_gw``) as
separate processes on loopback, subscribes to the wrench key over a real Zenoh session, and prints:
received and published rates, skipped and lost records (from sensor_gw's health), the gateway's
per-drain processing time (poll wake-up to the last put, from health, one window per second), the
time from datagram read to message stamp (from the messages), and the lag from the stand-in's
sendto() to the gateway's stamp and to the subscriber's callback (joined on rdt_sequence through
the stand-in's send log). All clocks are the same host's time.time_ns().
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from common import procs
from common.bus import percentiles, query_one, zenoh_config
from common.messages import Health, Keys, Wrench, decode
from common.procs import child_env, free_port, udp_drops_towards
from core.units import MS_PER_NS, NS_PER_S

STALL_FIRST_S = 4.0  # s after the first stream request: the gateway is warm
STALL_EVERY_S = 2.5  # s between stalls: the second after each is measured
RESUME_GOAL_MS = 20.0
SHARE_GOAL = 0.95


def fmt(p: dict[str, float]) -> str:
    return f"p50 {p['p50']:.3f}  p99 {p['p99']:.3f}  max {p['max']:.3f}  (n={int(p['n'])})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=7812.0, help="stand-in RDT output rate, Hz")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of streaming measured")
    ap.add_argument("--standin-nice", type=int, default=0,
                    help="nice value of the stand-in process (a real sensor costs the host no CPU)")
    ap.add_argument("--pin", action="store_true",
                    help="give sensor_gw CPU 1 to itself; the stand-in and this process share CPU 0")
    ap.add_argument("--stalls", type=int, default=0, help="stalls of the link to play (0: none)")
    ap.add_argument("--stall-ms", type=float, nargs=2, default=(80.0, 200.0), metavar=("LO", "HI"),
                    help="stall length range, ms (seeded uniform)")
    ap.add_argument("--stall-every", type=float, default=STALL_EVERY_S, metavar="S",
                    help=f"s between stall starts (default {STALL_EVERY_S}; keep it > 1.2 so that the "
                         "second after a stall is not the next stall)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    stall_args: list[str] = []
    for i in range(args.stalls):
        at = STALL_FIRST_S + i * args.stall_every
        stall_args += ["--stall", f"{at:.3f}:{rng.uniform(*args.stall_ms):.1f}"]
    if args.stalls:
        args.duration = max(args.duration, STALL_FIRST_S + args.stalls * args.stall_every)
    gw_cpu = {1} if args.pin else None
    if args.pin:
        os.sched_setaffinity(0, {0})  # children inherit it (the stand-in); sensor_gw moves to CPU 1
    cell = f"bench{int(time.time())}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    tmp = Path(tempfile.mkdtemp(prefix="bench_sensor_gw_"))
    send_log = tmp / "send.bin"
    records_kept = int(args.rate * (args.duration + 10))

    hub = zenoh.open(zenoh_config(listen=[endpoint]))
    arrivals: list[tuple[int, int, int, int, bool]] = []  # ft_sequence, stamp, recv, arrival, valid

    raw: list[tuple[int, bytes]] = []  # (arrival time_ns, payload): decoded after the run

    def on_sample(sample: zenoh.Sample) -> None:
        raw.append((time.time_ns(), sample.payload.to_bytes()))  # list.append is atomic

    sub = hub.declare_subscriber(Keys(cell).wrench, on_sample)
    ati = subprocess.Popen(
        ["nice", "-n", str(args.standin_nice), sys.executable, "-m", "sim.ati", "--rdt-port", "0",
         "--http-port", "0", "--rate", str(args.rate),
         "--wrench", "10,-5,40,0.5,-0.2,0.1", "--noise", "0.2", "0.002", "--send-log", str(send_log),
         "--log-records", str(records_kept), *stall_args],
        env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready = json.loads(ati.stdout.readline())
    cfg = tmp / "gw.yaml"
    cfg.write_text("health_window_s: 1.0\n")
    gw = procs.start("services.sensor_gw", "--config", str(cfg), "--cell", cell, "--connect", endpoint,
                     "--sensor", "127.0.0.1", "--rdt-port", str(ready["rdt_port"]),
                     "--http-port", str(ready["http_port"]),
                     preexec_fn=(lambda: os.sched_setaffinity(0, gw_cpu)) if gw_cpu else None)
    health_key = Keys(cell).health("sensor_gw")
    try:
        t_end = time.monotonic() + 60  # start-up on a loaded machine
        while query_one(hub, health_key, timeout=0.5) is None:
            if gw.poll() is not None or time.monotonic() > t_end:
                raise SystemExit(f"sensor_gw did not start: {procs.stop(gw)[2][-2000:]}")
        time.sleep(1.0)  # warm-up (imports, first windows) not measured
        raw.clear()
        first = decode(query_one(hub, health_key), Health)
        windows: list[dict[str, float]] = []
        rates: list[tuple[float, float]] = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.duration:
            time.sleep(1.0)
            h = decode(query_one(hub, health_key), Health)
            if "processing" in h.latency_ms:
                windows.append(h.latency_ms["processing"])
            rates.append((h.rates_hz.get("received", 0.0), h.rates_hz.get("published", 0.0)))
        last = decode(query_one(hub, health_key), Health)
        span = time.monotonic() - t0
        kernel_drops = udp_drops_towards(ready["rdt_port"])  # before the gateway closes its socket
    finally:
        code, _, gw_err = procs.stop(gw)
        _, ati_out, _ = procs.stop(ati, timeout=60)  # it decodes its send log on the way out
        sub.undeclare()
        hub.close()
    sent: dict[int, int] = {}
    data = send_log.read_bytes()
    for _seq, ft, ns in struct.iter_unpack("<IIQ", data):
        sent.setdefault(ft, ns)  # ft_sequence is unique across requests (rdt_sequence restarts)
    c0, c1 = first.counters, last.counters  # type: ignore[attr-defined]
    delta = {k: c1.get(k, 0) - c0.get(k, 0) for k in c1}
    for now, payload in list(raw):
        w = decode(payload, Wrench)
        arrivals.append((w.ft_sequence, w.stamp_ns, w.recv_ns, now, w.valid))  # type: ignore[attr-defined]
    arr = arrivals
    recv_to_stamp = [(s - r) * MS_PER_NS for _, s, r, _, _ in arr]
    send_to_stamp = [(s - sent[q]) * MS_PER_NS for q, s, _, _, _ in arr if q in sent]
    send_to_sub = [(a - sent[q]) * MS_PER_NS for q, _, _, a, _ in arr if q in sent]
    p99s = sorted(w["p99"] for w in windows)
    print(f"machine: {platform.machine()}; nproc {os.cpu_count()}; "
          f"python {platform.python_version()}; {time.strftime('%Y-%m-%d %H:%M')}")
    print(f"stand-in rate {args.rate:g} Hz (nice {args.standin_nice}), pinned {args.pin}, "
          f"measured {span:.1f} s, "
          f"sensor_gw exit code {code}, load average {os.getloadavg()[0]:.2f}")
    print(f"received  {delta['records'] / span:8.1f} /s  (health windows: "
          f"{min(r for r, _ in rates):.0f}-{max(r for r, _ in rates):.0f})")
    print(f"published {delta['published'] / span:8.1f} /s  (subscriber got {len(arr) / span:.1f} /s)")
    print(f"skipped {delta['skipped']}  lost {delta['lost']}  duplicate {delta['duplicate']}  "
          f"reordered {delta['reordered']}  malformed {delta['malformed']}  invalid {delta['invalid']}  "
          f"restarts {delta['restarts']}")
    if p99s:
        print(f"processing per sample, ms: p99 over 1 s windows: median {p99s[len(p99s) // 2]:.3f}, "
              f"worst {p99s[-1]:.3f}; last window {fmt(windows[-1])}")
    print(f"recv -> stamp, ms:          {fmt(percentiles(recv_to_stamp))}")
    print(f"sendto -> stamp (lag), ms:  {fmt(percentiles(send_to_stamp))}")
    print(f"sendto -> subscriber, ms:   {fmt(percentiles(send_to_sub))}")
    standin = json.loads(ati_out.strip().splitlines()[-1])
    print(f"stand-in: {standin['sent']}")
    if args.stalls:
        stall_summary(standin["stalls"], arr, data, c1, kernel_drops)
    if code != 0:
        print(gw_err[-2000:], file=sys.stderr)
    return 0 if code == 0 else 1


def stall_summary(stalls: list[dict], arr: list[tuple[int, int, int, int, bool]], send_log: bytes,
                  counters: dict[str, int], kernel_drops: int | None) -> None:
    """Per stall: release to first publish, share of the next second published; counters vs truth."""
    sent_at = [(ft, ns) for _seq, ft, ns in struct.iter_unpack("<IIQ", send_log)]
    published = {q for q, *_ in arr}
    print(f"stalls (goals: publish within {RESUME_GOAL_MS:g} ms of the release, "
          f">= {SHARE_GOAL:.0%} of the next second's records published):")
    print("  hold ms  held  old after  starts held  release->publish ms  next second published")
    resumes, shares = [], []
    for st in stalls:
        rel = st["release_ns"]
        if not rel:
            print(f"  {st['hold_s'] * 1000:7.1f}  not released before the end")
            continue
        after = sorted(s for _, s, r, _, _ in arr if r >= rel)
        resume = (after[0] - rel) * MS_PER_NS if after else float("inf")
        second = [ft for ft, ns in sent_at if rel <= ns < rel + NS_PER_S]
        share = sum(ft in published for ft in second) / len(second) if second else 0.0
        resumes.append(resume)
        shares.append(share)
        print(f"  {st['hold_s'] * 1000:7.1f}  {st['records_held']:4d}  {st['records_after']:9d}  "
              f"{st['commands_held']:11d}  {resume:19.2f}  {share:8.1%} of {len(second)}")
    if resumes:
        print(f"  worst release->publish {max(resumes):.2f} ms ({sum(r <= RESUME_GOAL_MS for r in resumes)}"
              f"/{len(resumes)} within goal); worst share {min(shares):.1%} "
              f"({sum(s >= SHARE_GOAL for s in shares)}/{len(shares)} at goal)")
    expect_old = sum(st["records_held"] + st["records_after"] for st in stalls if st["commands_held"])
    c = counters
    print(f"  counters: lost {c.get('lost')} (kernel dropped {kernel_drops} datagrams on the socket), "
          f"old_stream {c.get('old_stream')} (stand-in held or sent before acting: {expect_old}), "
          f"stale {c.get('stale')}, reordered {c.get('reordered')}, duplicate {c.get('duplicate')}, "
          f"superseded {c.get('superseded')}, runs {c.get('runs')}, skipped {c.get('skipped')}, "
          f"share_lows {c.get('share_lows')}, silences {c.get('silences')}")


if __name__ == "__main__":
    sys.exit(main())
