"""Raw Zenoh hop latency: trivial relays in place of the services, over the pipeline's three hops.

Command: ``.venv/bin/python -m bench.relay chain --duration 60 [--out FILE.json]``
(bench.bench_cell runs it next to the cell; alone it prints its figures).

The chain mirrors the cell's dataflow with the cell's Zenoh settings (common.bus.zenoh_config,
peers connected through an hrc.cell.router of their own, inline callbacks, express publishers at
Priority.REAL_TIME, SCHED_FIFO through common.bus.enter_realtime at the services' priorities):

  origin (robot_gw's part, FIFO 40) --RobotState--> "controller" relay (FIFO 36)
      --MotionCommand--> "supervisor" relay (FIFO 38) --ApprovedCommand--> origin

The relays decode the message and publish a full-size message of the next type for the same IPOC;
they compute nothing. The origin is paced by absolute 4 ms deadlines (the robot paces robot_gw),
stamps each RobotState just before publishing it and waits for the ApprovedCommand of that IPOC as
robot_gw does (an Event set by the inline callback). Every process keeps, per IPOC, when the sample
arrived in its callback and when it published, so each hop is known: hop k = arrival at the next
process - publish stamp of the previous one; the round trip = origin's arrival - origin's stamp.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import zenoh

from bench import REPO
from common import bus
from common.cell import Cycle
from common.messages import (
    ApprovedCommand,
    Intention,
    Keys,
    MotionCommand,
    RobotState,
    Zone,
    decoder,
    encode,
)
from common.procs import child_env, free_port
from core.units import NS_PER_MS, NS_PER_S

CELL_CYCLE = Cycle()  # the cell spec's default cycle (deploy/config/cell.yaml leaves it so)
IPOC_PER_CYCLE_MS = CELL_CYCLE.ipoc_per_cycle
SWITCH_INTERVAL_S = 0.0005  # the services' GIL switch interval
PRIORITY = {"origin": 40, "supervisor": 38, "controller": 36}  # robot_gw, safety_walls, controller
GC_EVERY_CYCLES = 250  # robot_gw's gen-0 collection period
HELPERS_EVERY_S = 1.0  # re-apply SCHED_FIFO to Zenoh threads started since (the services do)
READY_TIMEOUT_S = 30.0
WAIT_FRACTION = 0.9  # the origin waits for its approved command up to this share of the cycle
POSE = (1.2012882982, 0.0000012345, 1.2000001234, 0.0000123456, 0.0000234567, 3.1415926536)
STEP = (0.00012345678, -0.00001234567, 0.00000123456, 0.0000012345, -0.0000023456, 0.0000034567)


def motion_command(seq: int, ipoc: int, epoch: int, state_recv_ns: int) -> MotionCommand:
    """A MotionCommand of the controller's size (every field filled as the controller fills it)."""
    return MotionCommand(
        seq=seq, stamp_ns=time.time_ns(), ipoc=ipoc, delta=STEP, epoch=epoch, velocity=STEP,
        intention=(Intention.ACCELERATION,) * 6, b_v=(120.123, 120.123, 120.123, 30.123, 30.123, 30.123),
        m_v=(150.123, 150.123, 150.123, 37.5123, 37.5123, 37.5123), tank_energy=(0.4987,) * 6,
        wrench_seq=seq, wrench_recv_ns=state_recv_ns, state_recv_ns=state_recv_ns, model="proposed",
    )


def approved_command(seq: int, cmd: MotionCommand, epoch: int) -> ApprovedCommand:
    """An ApprovedCommand of the supervisor's size for ``cmd``."""
    return ApprovedCommand(
        seq=seq, stamp_ns=time.time_ns(), ipoc=cmd.ipoc, delta=cmd.delta, epoch=epoch, command_seq=cmd.seq,
        zones=(Zone.INSIDE,) * 6, scaled=False, wrench_recv_ns=cmd.wrench_recv_ns,
        state_recv_ns=cmd.state_recv_ns,
    )


class Relay:
    """One trivial relay: decode the input, publish the next message type for the same IPOC."""

    def __init__(self, session: zenoh.Session, keys: Keys, role: str) -> None:
        self.role = role
        self.epoch = time.time_ns()
        self.seq = 0
        self.lock = threading.Lock()  # callbacks may run on several Zenoh threads, as in the services
        self.rows: list[tuple[int, int, int]] = []  # (ipoc, arrival ns, publish stamp ns)
        if role == "controller":
            src, dst, self.dec = keys.robot_state, keys.command, decoder(RobotState)
        else:
            src, dst, self.dec = keys.command, keys.approved, decoder(MotionCommand)
        self.pub = session.declare_publisher(dst, express=True, priority=zenoh.Priority.REAL_TIME)
        self.sub = session.declare_subscriber(src, bus.inline(self.on_sample))

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Inline: stamp arrival, decode, build and publish the next message."""
        t_in = time.time_ns()
        msg = self.dec.decode(sample.payload.to_bytes())
        with self.lock:
            self.seq += 1
            if self.role == "controller":
                out = motion_command(self.seq, msg.ipoc, self.epoch, msg.recv_ns)
            else:
                out = approved_command(self.seq, msg, self.epoch)
        self.pub.put(encode(out))
        self.rows.append((msg.ipoc, t_in, out.stamp_ns))

    def close(self) -> None:
        """Undeclare."""
        for e in (self.sub, self.pub):
            with contextlib.suppress(zenoh.ZError):
                e.undeclare()


def run_relay(args: argparse.Namespace) -> int:
    """A relay process until SIGTERM; dumps its per-IPOC rows to --dump."""
    stopper = bus.Stopper().install()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    keys = Keys(args.cell)
    session = zenoh.open(bus.zenoh_config(connect=args.connect, mode="peer"))
    try:
        relay = Relay(session, keys, args.role)
        token = session.liveliness().declare_token(keys.alive(f"relay_{args.role}"))
        rt = bus.enter_realtime(PRIORITY[args.role])
        print(json.dumps({"relay": args.role, "scheduling": rt}), file=sys.stderr, flush=True)
        gc.collect()
        gc.freeze()
        while not stopper.wait(HELPERS_EVERY_S):
            bus.realtime_helpers(PRIORITY[args.role] - 1)
        token.undeclare()
        relay.close()
    finally:
        session.close()
    Path(args.dump).write_text(json.dumps({"role": args.role, "scheduling": rt, "rows": relay.rows}))
    return 0


class Origin:
    """robot_gw's part: publish RobotState every cycle, wait for the ApprovedCommand of that IPOC."""

    def __init__(self, session: zenoh.Session, keys: Keys, n: int) -> None:
        self.pub = session.declare_publisher(
            keys.robot_state, express=True, priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self.dec = decoder(ApprovedCommand)
        self.arrived = threading.Event()
        self.ipoc0 = 1_000_000
        self.n = n
        self.t_arrive = np.zeros(n, dtype=np.int64)  # approved command's arrival in the callback
        self.t_pub = np.zeros(n, dtype=np.int64)  # state stamp, just before publishing
        self.t_seen = np.zeros(n, dtype=np.int64)  # the cycle thread saw it (0: not within the wait)
        self.t_late = np.zeros(n, dtype=np.int64)  # how late the timer woke the cycle
        self.t_approved = np.zeros(n, dtype=np.int64)  # the approved command's own stamp
        self.foreign = 0
        self.sub = session.declare_subscriber(keys.approved, bus.inline(self.on_approved))

    def on_approved(self, sample: zenoh.Sample) -> None:
        """Inline: stamp, decode, store by IPOC, wake the cycle."""
        t = time.time_ns()
        cmd = self.dec.decode(sample.payload.to_bytes())
        k = (cmd.ipoc - self.ipoc0) // IPOC_PER_CYCLE_MS
        if 0 <= k < self.n:
            self.t_arrive[k] = t
            self.t_approved[k] = cmd.stamp_ns
            self.arrived.set()
        else:
            self.foreign += 1

    def cycle(self, k: int, wait_ns: int) -> None:
        """Publish the state of cycle ``k`` and wait (as robot_gw does) for its approved command."""
        t_pub = time.time_ns()
        self.t_pub[k] = t_pub
        self.arrived.clear()
        self.pub.put(encode(RobotState(seq=k + 1, stamp_ns=t_pub, ipoc=self.ipoc0 + IPOC_PER_CYCLE_MS * k,
                                       pose=POSE, delay=0, recv_ns=t_pub)))
        deadline = t_pub + wait_ns
        while self.t_arrive[k] == 0:
            remaining = deadline - time.time_ns()
            if remaining <= 0:
                return
            self.arrived.wait(remaining / NS_PER_S)
            self.arrived.clear()
        self.t_seen[k] = time.time_ns()

    def close(self) -> None:
        """Undeclare."""
        for e in (self.sub, self.pub):
            with contextlib.suppress(zenoh.ZError):
                e.undeclare()


def wait_alive(session: zenoh.Session, keys: Keys, names: set[str], timeout: float) -> bool:
    """True once every liveliness token alive/<name> is present."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = session.liveliness().get(keys.alive_all, timeout=1.0)
        seen = {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}
        if names <= seen:
            return True
        time.sleep(0.1)
    return False


def pct(values: np.ndarray) -> dict[str, float]:
    """p50, p99, p99.9 and max in ms of nanosecond values (empty: zeros)."""
    if len(values) == 0:
        return {"p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "n": 0}
    p50, p99, p999 = np.percentile(values, (50, 99, 99.9)) / NS_PER_MS
    return {"p50": round(float(p50), 4), "p99": round(float(p99), 4), "p999": round(float(p999), 4),
            "max": round(float(values.max()) / NS_PER_MS, 4), "n": len(values)}


def analyse(origin: Origin, relays: dict[str, list], budgets_ms: tuple[float, ...]) -> dict:
    """Round trip and per-hop latencies of the measured cycles (rows joined by IPOC)."""
    n = origin.n
    idx = {}
    for role, rows in relays.items():
        arr = np.zeros((n, 2), dtype=np.int64)
        for ipoc, t_in, t_out in rows:
            k = (ipoc - origin.ipoc0) // IPOC_PER_CYCLE_MS
            if 0 <= k < n:
                arr[k] = (t_in, t_out)
        idx[role] = arr
    c, s = idx["controller"], idx["supervisor"]
    ok = (origin.t_arrive > 0) & (c[:, 0] > 0) & (s[:, 0] > 0)
    rt = (origin.t_arrive - origin.t_pub)[origin.t_arrive > 0]
    out = {
        "cycles": int(n),
        "answered": int((origin.t_arrive > 0).sum()),
        "lost": int(n - (origin.t_arrive > 0).sum()),
        "round_trip_ms": pct(rt),
        "within_ms": {f"{b:g}": round(float((rt <= b * NS_PER_MS).sum()) / n, 5) for b in budgets_ms},
        "seen_by_cycle_thread_ms": pct((origin.t_seen - origin.t_pub)[origin.t_seen > 0]),
        "timer_wake_late_ms": pct(origin.t_late),
        # pure Zenoh hops: arrival in the next callback - the previous publisher's stamp
        "hop_state_ms": pct((c[:, 0] - origin.t_pub)[ok]),
        "hop_command_ms": pct((s[:, 0] - c[:, 1])[ok]),
        "hop_approved_ms": pct((origin.t_arrive - s[:, 1])[ok]),
        # the same spans the pipeline's stamps give (publish stamp to publish stamp)
        "state_to_command_stamp_ms": pct((c[:, 1] - origin.t_pub)[ok]),
        "command_to_approved_stamp_ms": pct((s[:, 1] - c[:, 1])[ok]),
        "state_to_approved_stamp_ms": pct((s[:, 1] - origin.t_pub)[ok]),
        "relay_work_ms": {"controller": pct((c[:, 1] - c[:, 0])[ok]),
                          "supervisor": pct((s[:, 1] - s[:, 0])[ok])},
        "foreign": origin.foreign,
        "unix_start": round(float(origin.t_pub[0]) / NS_PER_S, 3) if n else 0.0,
    }
    return out


def run_chain(args: argparse.Namespace) -> int:
    """Router, two relay processes and the origin in this process; writes and prints the figures."""
    cell = args.cell or "relay" + uuid.uuid4().hex[:8]
    keys = Keys(cell)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    work = Path(args.work or f"/tmp/relay-{cell}")
    work.mkdir(parents=True, exist_ok=True)
    env = child_env(REPO)
    procs: list[subprocess.Popen] = []
    log = (work / "relay.log").open("w")
    stopper = bus.Stopper().install()
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "hrc.cell.router", "--listen", endpoint],
                                      cwd=REPO, env=env, stdout=log, stderr=log))
        time.sleep(0.3)
        for role in ("supervisor", "controller"):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "bench.relay", "hop", "--role", role, "--cell", cell,
                 "--connect", endpoint, "--dump", str(work / f"{role}.json")],
                cwd=REPO, env=env, stdout=log, stderr=log))
        result = origin_run(args, keys, endpoint, procs, stopper)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()
    if result is None:
        return 1
    origin, scheduling = result
    relays = {}
    for role in ("controller", "supervisor"):
        dump = json.loads((work / f"{role}.json").read_text())
        relays[role] = dump["rows"]
        scheduling[role] = dump["scheduling"]
    figures = analyse(origin, relays, tuple(args.budget_ms))
    figures["scheduling"] = scheduling
    figures["cell"] = cell
    figures["cycle_s"] = args.cycle
    figures["warmup_s"] = args.warmup
    if args.out:
        Path(args.out).write_text(json.dumps(figures, indent=2))
    if not args.quiet:
        r = figures["round_trip_ms"]
        print(f"relay chain ({cell}): {figures['cycles']} cycles at {1000 * args.cycle:g} ms, "
              f"lost {figures['lost']}; round trip p50 {r['p50']:.3f} p99 {r['p99']:.3f} "
              f"max {r['max']:.3f} ms; "
              + ", ".join(f"<= {b} ms: {100 * v:.2f} %" for b, v in figures["within_ms"].items()))
        for h in ("hop_state_ms", "hop_command_ms", "hop_approved_ms"):
            f = figures[h]
            print(f"  {h}: p50 {f['p50']:.3f} p99 {f['p99']:.3f} max {f['max']:.3f}")
    return 0


def origin_run(args: argparse.Namespace, keys: Keys, endpoint: str, procs: list[subprocess.Popen],
               stopper: bus.Stopper) -> tuple[Origin, dict] | None:
    """The origin's session and cycle loop (after the relays are up and, if asked, the go file exists)."""
    cycle_ns = int(args.cycle * NS_PER_S)
    warm = round(args.warmup / args.cycle)
    n = round(args.duration / args.cycle)
    session = zenoh.open(bus.zenoh_config(connect=[endpoint], mode="peer"))
    try:
        origin = Origin(session, keys, warm + n)
        if not wait_alive(session, keys, {"relay_controller", "relay_supervisor"}, READY_TIMEOUT_S):
            print("relay chain: relays did not come up", file=sys.stderr)
            return None
        if args.go_file:
            deadline = time.monotonic() + args.go_timeout
            while not Path(args.go_file).exists():
                if time.monotonic() > deadline or stopper.stopped:
                    print(f"relay chain: {args.go_file} did not appear", file=sys.stderr)
                    return None
                time.sleep(0.01)
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        rt = bus.enter_realtime(PRIORITY["origin"])
        gc.collect()
        gc.freeze()
        gc.disable()
        wait_ns = int(WAIT_FRACTION * cycle_ns)
        t_next = time.monotonic_ns() + cycle_ns
        t_helpers = time.monotonic()
        try:
            for k in range(warm + n):
                if stopper.stopped:
                    break
                delay = t_next - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay / NS_PER_S)
                origin.t_late[k] = max(0, time.monotonic_ns() - t_next)
                origin.cycle(k, wait_ns)
                t_next += cycle_ns
                if k % GC_EVERY_CYCLES == 0:
                    gc.collect(0)
                if time.monotonic() - t_helpers > HELPERS_EVERY_S:
                    bus.realtime_helpers(PRIORITY["origin"] - 1)
                    t_helpers = time.monotonic()
                if any(p.poll() is not None for p in procs):
                    print("relay chain: a relay process ended early", file=sys.stderr)
                    return None
        finally:
            gc.enable()
        time.sleep(0.05)  # the last cycle's answer
        origin.close()
    finally:
        session.close()
    # drop the warm-up cycles
    kept = Origin.__new__(Origin)
    kept.ipoc0 = origin.ipoc0 + IPOC_PER_CYCLE_MS * warm
    kept.n = n
    for name in ("t_arrive", "t_pub", "t_seen", "t_late", "t_approved"):
        setattr(kept, name, getattr(origin, name)[warm:])
    kept.foreign = origin.foreign
    return kept, {"origin": rt}


def build_parser() -> argparse.ArgumentParser:
    """Command line: ``chain`` (the benchmark) and ``hop`` (one relay process, internal)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("chain", help="run the relay chain and print its figures")
    c.add_argument("--duration", type=float, default=20.0, help="measured seconds (after the warm-up)")
    c.add_argument("--warmup", type=float, default=1.0, help="seconds of cycles not counted")
    c.add_argument("--cycle", type=float, default=CELL_CYCLE.cycle_s,
                   help=f"cycle time (s; the cell spec's default {CELL_CYCLE.cycle_s:g})")
    c.add_argument("--budget-ms", type=float, action="append", default=None,
                   help="report the share of round trips within this (repeatable; default 1.6 and 2)")
    c.add_argument("--cell", help="cell name (default: a unique one)")
    c.add_argument("--go-file", help="start cycling once this file exists (hrc up's RSI_ON marker)")
    c.add_argument("--go-timeout", type=float, default=120.0)
    c.add_argument("--work", help="folder for the relays' dumps and log")
    c.add_argument("--out", help="write the figures as JSON here")
    c.add_argument("--quiet", action="store_true")
    h = sub.add_parser("hop", help="(internal) one relay process")
    h.add_argument("--role", choices=("controller", "supervisor"), required=True)
    h.add_argument("--cell", required=True)
    h.add_argument("--connect", action="append", required=True)
    h.add_argument("--dump", required=True)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = build_parser().parse_args(argv)
    if args.command == "hop":
        return run_relay(args)
    if args.budget_ms is None:
        args.budget_ms = [1.6, 2.0]
    return run_chain(args)


if __name__ == "__main__":
    sys.exit(main())
