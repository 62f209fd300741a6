"""The whole cell at 4 ms, recorder included, next to raw Zenoh relays measured in the same run.

Command: ``.venv/bin/python -m bench.bench_cell --duration 60`` (and ``--duration 600``).
Figures in bench/RESULTS.md; definitions below and in the JSON it writes (<out>/bench-cell.json).

What runs, all at once:
- ``hrc up --scenario soak --duration D`` as a process (router, KUKA/ATI/operator stand-ins, the five
  services as separate processes), on a Zenoh router this script starts, so that it can listen in;
- the relay chain (bench.relay) on its own cell name and router, started by the cell's RSI_ON
  marker, for the same D seconds: both see the same machine load;
- a probe process: a peer subscriber of the cell's safety/approved with robot_gw's settings
  (inline callback, Zenoh threads at SCHED_FIFO 39), stamping each ApprovedCommand's arrival. It is
  one more subscriber of one 250 Hz key (``--no-probe`` leaves it out; then the third hop is unknown).

Figures:
- on-time ratio, late replies, RSI timeouts: hrc up's summary (robot_gw's counters, the robot's view);
- reply latency (packet in to reply out, robot_gw; the robot's own send-to-reply figure covers every
  cycle) and force-sample-to-reply (robot_gw's e2e): robot_gw keeps its last 5000 cycles, so the
  whole run is covered through its 1 s health replies in the recording (max of their maxima, range
  of their p99s) plus the end-of-run summary;
- per hop, from the recording's stamps joined by IPOC: state (RobotState.stamp_ns, just before
  robot_gw publishes) -> command (MotionCommand.stamp_ns) -> approved (ApprovedCommand.stamp_ns) ->
  approved's arrival at the probe;
- pipeline round trip = probe arrival - RobotState.stamp_ns (three hops and the controller's and
  supervisor's work); raw round trip = the relay origin's arrival - its stamp (three hops, trivial
  work); ratio = pipeline / raw at p50 and p99; the same for the two stamped hops alone;
- recorder: messages recorded per second (whole run and the busiest second), seq gaps per publisher
  on every dataflow key, robot/state and safety/approved recorded vs published, the recorder's drops;
- machine load: ``uptime`` load averages before and after, and the CPU share used by this run's
  processes and by everything else on the machine while the cell cycled (/proc/stat, /proc/<pid>/stat).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import itertools
import json
import os
import platform
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from bench import REPO
from bench.relay import pct
from common import bus
from common.messages import ApprovedCommand, Keys, Wrench, decoder
from common.procs import child_env, cpu_totals, free_port
from core.units import NS_PER_MS, NS_PER_S
from hrc import zenohcfg
from recording import iter_messages

WAIT_BUDGET_MS = 2.0  # robot_gw's default wait budget: 0.5 of the 4 ms cycle, from the packet's arrival
RELAY_BUDGETS_MS = (1.6, 2.0, 4.0, 6.0)  # the old and the new budget, a cycle, a cycle + budget (fresh)
RELAY_WARMUP_S = 1.0  # the relay chain's first second (links settling) is not counted
PROBE_PRIORITY = 39  # robot_gw's Zenoh threads
GOALS = {"on_time_ratio": 0.999, "reply_p99_ms": 2.0, "reply_max_ms": 4.0, "e2e_p99_ms": 2.0,
         "ratio_max": 1.3, "recorder_msg_per_s": 20_000}
DATAFLOW = ("ft/wrench", "robot/state", "controller/command", "safety/approved", "safety/status")


# --- stamps from the recording ------------------------------------------------------------------
class Stamped(msgspec.Struct):
    """The few fields of a dataflow message this benchmark reads (the rest is skipped)."""

    seq: int = 0
    stamp_ns: int = 0
    ipoc: int = 0
    epoch: int = 0
    recv_ns: int = 0
    wrench_recv_ns: int = 0


class HealthRow(msgspec.Struct):
    """A recorded Health reply (only what is read here)."""

    service: str
    stamp_ns: int
    counters: dict[str, int] = {}
    latency_ms: dict[str, dict[str, float]] = {}


class EarlierRow(msgspec.Struct, array_like=True):
    """The sequence and timing fields of one earlier record a Wrench carries (a ForceSample)."""

    ft_sequence: int
    rdt_sequence: int
    force: list[float]
    torque: list[float]
    valid: bool
    status: int
    recv_ns: int


class WrenchRow(msgspec.Struct):
    """The sequence and timing fields of a recorded Wrench, and of the records it carries."""

    seq: int = 0
    stamp_ns: int = 0
    recv_ns: int = 0
    rdt_sequence: int = 0
    ft_sequence: int = 0
    earlier: list[EarlierRow] = []


_stamped = msgspec.json.Decoder(Stamped)
_wrench = msgspec.json.Decoder(WrenchRow)
_health = msgspec.json.Decoder(HealthRow)


def read_recording(path: Path, cell: str) -> dict:
    """Per-IPOC stamps of state, command and approved; seqs per key and epoch; health rows; rates."""
    prefix = f"hrc/{cell}/"
    per_key: dict[str, dict[int, list[int]]] = {k: {} for k in DATAFLOW}
    state: dict[int, tuple[int, int]] = {}  # ipoc -> (recv_ns, stamp_ns)
    command: dict[int, tuple[int, int]] = {}  # ipoc -> (stamp_ns, wrench_recv_ns)
    approved: dict[int, int] = {}  # ipoc -> stamp_ns
    health: list[HealthRow] = []
    log_times: list[int] = []
    wrench: list[tuple[int, int, int, int, int]] = []  # seq, rdt_sequence, ft_sequence, recv_ns, stamp_ns
    topics: dict[str, int] = {}
    for channel, _schema, message in iter_messages(path):
        topic = channel.topic
        topics[topic] = topics.get(topic, 0) + 1
        log_times.append(message.log_time)
        key = topic[len(prefix):] if topic.startswith(prefix) else topic
        if key == "ft/wrench":
            w = _wrench.decode(message.data)
            per_key[key].setdefault(0, []).append(w.seq)
            for e in w.earlier:  # one row per record, oldest first: the stream, not the messages
                wrench.append((w.seq, e.rdt_sequence, e.ft_sequence, e.recv_ns, w.stamp_ns))
            wrench.append((w.seq, w.rdt_sequence, w.ft_sequence, w.recv_ns, w.stamp_ns))
            continue
        if key.startswith("health/"):
            health.append(_health.decode(message.data))
            continue
        if key not in per_key:
            continue
        m = _stamped.decode(message.data)
        per_key[key].setdefault(m.epoch, []).append(m.seq)
        if key == "robot/state":
            state[m.ipoc] = (m.recv_ns, m.stamp_ns)
        elif key == "controller/command":
            command[m.ipoc] = (m.stamp_ns, m.wrench_recv_ns)
        elif key == "safety/approved":
            approved[m.ipoc] = m.stamp_ns
    return {"per_key": per_key, "state": state, "command": command, "approved": approved,
            "health": health, "wrench": np.asarray(wrench, dtype=np.int64).reshape(-1, 5),
            "log_times": np.asarray(log_times, dtype=np.int64), "topics": topics}


def seq_gaps(seqs_by_epoch: dict[int, list[int]]) -> dict:
    """Messages missing between the first and last seq recorded, per publisher epoch (and duplicates)."""
    missing = dup = total = 0
    for seqs in seqs_by_epoch.values():
        a = np.asarray(seqs, dtype=np.int64)
        if len(a) == 0:
            continue
        u = np.unique(a)
        dup += len(a) - len(u)
        missing += int(u[-1] - u[0] + 1 - len(u))
        total += len(a)
    return {"recorded": total, "missing_inside": missing, "duplicates": dup, "publishers": len(seqs_by_epoch)}


STALL_MS = 3.0  # a wrench stream gap longer than this (1 kHz nominal) is a stall


def wrench_stream(w: np.ndarray, t_from: int, t_to: int) -> dict:
    """How regular the force stream was while the cell cycled.

    Between two records (each one's recv_ns is the kernel's arrival stamp of its datagram; a Wrench
    carries every record since the last one, so these are the sensor's records, not the once-a-cycle
    messages), a gap over STALL_MS is a stall. A kernel stamp does not depend on when sensor_gw reads
    the socket, so a stall is the sender's or the network's; sensor_gw's own delay is the read to
    publish time (up to one robot cycle by design: the batch waits for its publish point). A
    Wrench.seq jump is a message published but not recorded (such gaps are counted apart).
    """
    w = w[(w[:, 3] >= t_from) & (w[:, 3] <= t_to)]
    if len(w) < 2:
        return {}
    d_seq, d_rdt = np.diff(w[:, 0]), np.diff(w[:, 1])
    gap = np.diff(w[:, 3])
    span_ns = max(1, int(w[-1, 3] - w[0, 3]))
    ft_per_ns = max(1, int(w[-1, 2] - w[0, 2])) / span_ns  # the stand-in's internal rate
    stall = gap > STALL_MS * NS_PER_MS
    unrecorded = stall & (d_seq > 1)  # published messages fall in the gap: the recording's, not the stream's
    stall &= d_seq <= 1  # the same message (0) or the next (1)
    messages = len(np.unique(w[:, 0]))
    return {
        "records": len(w),
        "messages": int(messages),
        "rate_hz": round(len(w) / (span_ns / NS_PER_S), 1),
        "message_rate_hz": round(messages / (span_ns / NS_PER_S), 1),
        "standin_internal_rate_hz": round(ft_per_ns * NS_PER_S, 1),
        "interarrival_ms": pct(gap),
        "stalls": int(stall.sum()),
        "gaps_over_unrecorded_messages": int(unrecorded.sum()),
        "rdt_records_skipped_by_sensor_gw": int((d_rdt[d_rdt > 1] - 1).sum()),
        "seq_missing_in_recording": int((d_seq[d_seq > 1] - 1).sum()),
        "sensor_gw_read_to_publish_ms": pct(w[:, 4] - w[:, 3]),  # each record: arrival -> its message
    }


# --- the probe ----------------------------------------------------------------------------------
class Probe:
    """Stamps the arrival of every ApprovedCommand of the cell, as robot_gw's inline callback would."""

    def __init__(self, session: zenoh.Session, keys: Keys, wrench: bool = False) -> None:
        self.rows: list[tuple[int, int]] = []  # (ipoc, arrival ns)
        self.wrench_seqs: list[int] = []
        self.dec = decoder(ApprovedCommand)
        self.dec_w = decoder(Wrench)
        self.subs = [session.declare_subscriber(keys.approved, bus.inline(self.on_approved))]
        if wrench:
            self.subs.append(session.declare_subscriber(keys.wrench, bus.inline(self.on_wrench)))

    def on_approved(self, sample: zenoh.Sample) -> None:
        """Inline: stamp first, then decode."""
        t = time.time_ns()
        self.rows.append((self.dec.decode(sample.payload.to_bytes()).ipoc, t))

    def on_wrench(self, sample: zenoh.Sample) -> None:
        """Inline: keep the seq (is a message missing from the recording missing here too?)."""
        self.wrench_seqs.append(self.dec_w.decode(sample.payload.to_bytes()).seq)

    def close(self) -> None:
        """Undeclare."""
        for s in self.subs:
            s.undeclare()


def run_probe(argv: list[str]) -> int:
    """The probe process (``bench_cell.py probe ...``) until SIGTERM; dumps its rows as JSON.

    Its own process, so that this script's bookkeeping (the /proc scans) never holds its GIL.
    """
    ap = argparse.ArgumentParser(prog="bench_cell.py probe")
    ap.add_argument("--cell", required=True)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--dump", required=True)
    ap.add_argument("--wrench", action="store_true")
    ap.add_argument("--zenoh", help="Zenoh config (the cell's monitor identity: TLS, user, password)")
    args = ap.parse_args(argv)
    stopper = bus.Stopper().install()
    sys.setswitchinterval(0.0005)  # robot_gw's
    session = bus.open_when_ready(bus.zenoh_config(args.zenoh, connect=[args.connect],
                                                   listen=["tls/127.0.0.1:0"], mode="peer"),
                                  30.0, stopper.event, every_s=0.2)
    if session is None:  # stopped before the router let it in: it saw nothing
        Path(args.dump).write_text(json.dumps({"rows": [], "wrench_seqs": []}))
        return 0
    try:
        probe = Probe(session, Keys(args.cell), wrench=args.wrench)
        Path(args.dump + ".ready").touch()  # its identity (the recorder's) may not declare tokens
        while not stopper.wait(0.5):
            bus.realtime_helpers(PROBE_PRIORITY)
        probe.close()
    finally:
        session.close()
    Path(args.dump).write_text(json.dumps({"rows": probe.rows, "wrench_seqs": probe.wrench_seqs}))
    return 0


# --- machine load -------------------------------------------------------------------------------
def all_process_jiffies() -> dict[int, int]:
    """utime+stime jiffies of every process now (/proc/<pid>/stat, kernel threads too).

    Unlike /proc/stat's per-CPU counts, a task's times are scaled to the scheduler's exact runtime;
    /proc/stat is sampled at the tick, and with CONFIG_HZ=250 (this machine) the tick beats with the
    cell's own 4 ms cycle, so a machine total from it can be off by most of a core either way. A
    process that starts and ends between two snapshots is not seen."""
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            out[int(d.name)] = int(f[11]) + int(f[12])
    return out


def jiffies_between(before: dict[int, int], after: dict[int, int],
                    skip: frozenset[int] | set[int] = frozenset()) -> int:
    """CPU jiffies every process used between two all_process_jiffies snapshots (new ones: all of
    theirs), those in ``skip`` left out."""
    return sum(t - before.get(pid, 0) for pid, t in after.items() if pid not in skip)


def process_times() -> dict[int, tuple[int, str]]:
    """utime+stime jiffies and command line of this process and all its descendants."""
    info: dict[int, tuple[int, int, str]] = {}  # pid -> (ppid, jiffies, cmdline)
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
        except OSError:
            continue
        info[int(d.name)] = (int(fields[1]), int(fields[11]) + int(fields[12]), cmd)
    me = os.getpid()
    out = {}
    for pid, (_ppid, t, cmd) in info.items():
        p, hops = pid, 0
        while p > 1 and p != me and hops < 64:
            p, hops = info.get(p, (0, 0, ""))[0], hops + 1
        if p == me:
            out[pid] = (t, cmd)
    return out


def role_of(cmd: str) -> str:
    """A short name for one of this run's processes."""
    names = ("bench_cell.py probe", "relay.py", "sim.cell", "hrc.cell.router", "sensor_gw", "controller",
             "safety_walls", "robot_gw", "recorder", "hrc up", "bench_cell")
    short = {"hrc up": "hrc_up", "relay.py": "relay", "bench_cell.py probe": "probe", "bench_cell": "bench",
             "hrc.cell.router": "routers(cell+relay)"}
    for name in names:
        if name in cmd:
            return short.get(name, name)
    return "other"


class LoadWatch:
    """CPU use over the cycling window: this run's processes by role, and the rest of the machine."""

    def __init__(self) -> None:
        self.t0 = self.busy0 = self.total0 = self.steal0 = 0
        self.p0: dict[int, tuple[int, str]] = {}
        self.all0: dict[int, int] = {}
        self.result: dict = {}

    def start(self) -> None:
        """Snapshot at RSI_ON."""
        self.t0 = time.monotonic()
        self.busy0, self.total0, self.steal0 = cpu_totals()
        self.p0 = process_times()
        self.all0 = all_process_jiffies()

    def stop(self) -> None:
        """Snapshot just before the cell stops; fills ``result`` (shares of one CPU, and of the machine)."""
        busy, total, steal = cpu_totals()
        p1 = process_times()
        others = jiffies_between(self.all0, all_process_jiffies(), set(p1))
        ncpu = os.cpu_count() or 1
        jiffies = max(1, total - self.total0)  # all CPUs
        roles: dict[str, int] = {}
        for pid, (t, cmd) in p1.items():
            roles[role_of(cmd)] = roles.get(role_of(cmd), 0) + t - self.p0.get(pid, (0, ""))[0]
        ours = sum(roles.values())
        self.result = {
            "window_s": round(time.monotonic() - self.t0, 1),
            # per process (the scheduler's runtime): this run's, everything else's, their sum
            "machine_busy_share": round((ours + others) / jiffies, 3),
            "this_run_share": round(ours / jiffies, 3),
            "others_share": round(others / jiffies, 3),
            "tick_busy_share": round((busy - self.busy0) / jiffies, 3),  # /proc/stat: see all_process_jiffies
            "steal_share": round((steal - self.steal0) / jiffies, 4),
            "cpus": ncpu,
            "by_role_cpu_share": {k: round(v * ncpu / jiffies, 3) for k, v in sorted(roles.items())},
        }


# --- the run ------------------------------------------------------------------------------------
def loadavg() -> list[float]:
    """The 1, 5 and 15 min load averages (as ``uptime`` prints them)."""
    return [round(v, 2) for v in os.getloadavg()]


def relay_argv(seconds: float, run_dir: Path, name: str, go: Path | None = None) -> list[str]:
    """The relay chain's command line: ``seconds`` measured after RELAY_WARMUP_S, figures in <name>.json."""
    return [sys.executable, "-m", "bench.relay", "chain", "--duration", f"{seconds:g}",
            "--warmup", f"{RELAY_WARMUP_S:g}", *(["--go-file", str(go)] if go else []),
            "--work", str(run_dir / name), "--out", str(run_dir / f"{name}.json"), "--quiet",
            *(a for b in RELAY_BUDGETS_MS for a in ("--budget-ms", f"{b:g}"))]


def relay_alone(seconds: float, run_dir: Path, name: str) -> dict | None:
    """The relay chain with no cell running (before or after it); its figures or None."""
    with (run_dir / "bench-logs" / f"{name}.log").open("w") as log:
        done = subprocess.run(relay_argv(seconds, run_dir, name), cwd=REPO, env=child_env(REPO), stdout=log,
                              stderr=log, timeout=seconds + 120)
    f = run_dir / f"{name}.json"
    return json.loads(f.read_text()) if done.returncode == 0 and f.exists() else None


def run_cell(args: argparse.Namespace, run_dir: Path) -> dict:
    """Router, probe, relay chain and hrc up, concurrently; returns the raw results."""
    cell = "bench" + uuid.uuid4().hex[:8]
    # The cell is all TLS (hrc up): this run's development certificates and configs, the router
    # with the router's identity, the probe with the recorder's (a peer that may only read: the
    # approvals reach it over a direct link, as they reach robot_gw).
    zconf = zenohcfg.prepare_run(run_dir)
    monitor = str(zconf["recorder"])
    endpoint = f"tls/127.0.0.1:{free_port()}"
    env = child_env(REPO)
    logs = run_dir / "bench-logs"
    logs.mkdir(parents=True, exist_ok=True)
    router_log = (logs / "router.log").open("w")
    router = subprocess.Popen([sys.executable, "-m", "hrc.cell.router",
                               "--zenoh", str(zconf[zenohcfg.ROUTER]),
                               "--listen", endpoint], cwd=REPO, env=env, stdout=router_log, stderr=router_log)
    probe = relay = None
    go = run_dir / "go"
    go.unlink(missing_ok=True)
    load = LoadWatch()
    out: dict = {"cell": cell, "router": endpoint}
    try:
        time.sleep(0.3)
        probe_dump = run_dir / "probe.json"
        if args.probe:
            probe_log = (logs / "probe.log").open("w")
            probe = subprocess.Popen(
                [sys.executable, "-m", "bench.bench_cell", "probe", "--cell", cell,
                 "--connect", endpoint, "--dump", str(probe_dump), "--zenoh", monitor,
                 *(["--wrench"] if args.probe_wrench else [])],
                cwd=REPO, env=env, stdout=probe_log, stderr=probe_log)
            ready = Path(str(probe_dump) + ".ready")
            deadline = time.monotonic() + 60.0
            while not ready.exists():
                if time.monotonic() > deadline or probe.poll() is not None:
                    raise RuntimeError("the probe did not come up")
                time.sleep(0.1)
        if args.relay == "concurrent":
            relay_log = (logs / "relay.log").open("w")
            relay = subprocess.Popen(relay_argv(args.duration - RELAY_WARMUP_S, run_dir, "relay", go),
                                     cwd=REPO, env=env, stdout=relay_log, stderr=relay_log)
        argv = [sys.executable, "-m", "hrc", "up", "--scenario", "soak", "--duration", str(args.duration),
                "--summary", str(run_dir / "summary.json"), "--out", str(run_dir), "--no-plot", "--quiet",
                "--cell", cell, "--router", endpoint, "--zenoh-dir", str(run_dir / "zenoh")]
        out["hrc_up_command"] = " ".join(argv[1:])
        with (logs / "hrc-up.log").open("w") as up_log:
            up = subprocess.Popen(argv, cwd=REPO, env=env, stdout=up_log, stderr=up_log)
            t_go = None
            while up.poll() is None:
                time.sleep(0.05)
                if t_go is None and go.exists():
                    t_go = time.monotonic()
                    load.start()
                if t_go is not None and not load.result and time.monotonic() - t_go > args.duration - 1.0:
                    load.stop()
        out["hrc_up_rc"] = up.returncode
        if relay is not None:
            relay.wait(timeout=60)
            out["relay_rc"] = relay.returncode
    finally:
        if relay is not None and relay.poll() is None:
            relay.send_signal(signal.SIGTERM)
            relay.wait(timeout=30)
        if probe is not None:
            probe.send_signal(signal.SIGTERM)
            probe.wait(timeout=30)
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=15)
        router_log.close()
    out["load"] = load.result
    dump = json.loads(probe_dump.read_text()) if probe is not None and probe_dump.exists() else {}
    out["probe_rows"] = dump.get("rows", [])
    out["probe_wrench_seqs"] = dump.get("wrench_seqs", [])
    return out


def windows(health: list[HealthRow], name: str, service: str = "robot_gw") -> dict:
    """A service's latency ``name`` over the whole run from its 1 s health replies (robot_gw: 5000-cycle
    windows; the controller's compute: its last 1000-2000 commands)."""
    rows = [h.latency_ms[name] for h in health if h.service == service and name in h.latency_ms
            and h.latency_ms[name].get("n", 1) > 0]
    if not rows:
        return {}
    p99 = [r["p99"] for r in rows]
    return {"max_ms": round(max(r["max"] for r in rows), 3), "p99_min_ms": round(min(p99), 3),
            "p99_max_ms": round(max(p99), 3),
            "p50_median_ms": round(float(np.median([r["p50"] for r in rows])), 3),
            "snapshots": len(rows)}


def misses_per_second(health: list[HealthRow]) -> list[dict]:
    """Seconds in which robot_gw answered a cycle without its own approved command (from health deltas)."""
    rows = sorted((h for h in health if h.service == "robot_gw"), key=lambda h: h.stamp_ns)
    out = []
    for a, b in itertools.pairwise(rows):
        n = b.counters.get("packets", 0) - a.counters.get("packets", 0)
        ok = b.counters.get("applied_same_ipoc", 0) - a.counters.get("applied_same_ipoc", 0)
        if n > 0 and ok < n:
            out.append({"t_unix": round(b.stamp_ns / NS_PER_S, 1), "cycles": n, "missed": n - ok,
                        "wait_timeouts": b.counters.get("wait_timeouts", 0)
                        - a.counters.get("wait_timeouts", 0)})
    return out


def recorder_figures(rec: dict, summary: dict, run_dir: Path) -> dict:
    """What the recorder kept of the run: messages, rates, sequence gaps per key, drops and lost."""
    lt = rec["log_times"]
    span = (lt.max() - lt.min()) / NS_PER_S if len(lt) > 1 else 0.0
    per_s = np.bincount(((lt - lt.min()) // NS_PER_S).astype(np.int64)) if len(lt) else np.zeros(1)
    rec_health = [h for h in rec["health"] if h.service == "recorder"]
    drops_health = max((h.counters.get("drops", 0) for h in rec_health), default=0)
    rec_log = read_recorder_summary(run_dir / "logs" / "recorder.log")
    gaps = {k: seq_gaps(v) for k, v in rec["per_key"].items()}
    recorder = {
        "messages": len(lt),
        "span_s": round(span, 1),
        "msg_per_s": round(len(lt) / span, 1) if span else 0.0,
        "busiest_second_msgs": int(per_s.max()),
        "seq_gaps": gaps,
        "robot_state_recorded_vs_published": [gaps["robot/state"]["recorded"],
                                              summary.get("replied_packets", 0)],
        "approved_recorded_vs_published": [gaps["safety/approved"]["recorded"],
                                           summary["safety"]["approved"] + summary["safety"]["vetoed"]],
        "drops": max(drops_health, int(rec_log.get("drops", 0))),
        "summary_line": rec_log,
    }
    lost = sum(g["missing_inside"] for g in gaps.values())
    recorder["lost"] = lost + max(0, recorder["robot_state_recorded_vs_published"][1]
                                  - recorder["robot_state_recorded_vs_published"][0])
    return recorder


def analyse(raw: dict, summary: dict, rec: dict, relay: dict | None, run_dir: Path) -> dict:
    """Every figure of the benchmark from the run's pieces."""
    st = CycleStamps.of(rec, dict(raw["probe_rows"]))
    hops = st.hops()
    culprits, late_list = st.late_culprits()
    out = {
        "cycles": summary["cycles"],
        "on_time_ratio": summary["on_time_ratio"],
        "fresh_ratio": summary.get("fresh_ratio"),  # this IPOC's approval or the previous one's
        "stalls": summary.get("stalls"),
        "max_commanded_accel_mps2": summary.get("max_commanded_accel_mps2"),
        "accel_over_limit": summary.get("accel_over_limit"),
        "braking_events": summary.get("braking_events"),
        "rsi_timeouts": summary["rsi_timeouts"],
        "late_replies": summary["late_replies"],
        "holds": summary["holds"],
        "reply_latency_ms": {"robot_gw_last_5000": summary["reply_latency_ms"],
                             "robot_gw_whole_run": windows(rec["health"], "reply"),
                             "robot_side_all_cycles": summary["robot_side_reply_latency_ms"]},
        "e2e_latency_ms": {"robot_gw_last_5000": summary["e2e_latency_ms"],
                           "robot_gw_whole_run": windows(rec["health"], "e2e")},
        "robot_gw_processing_ms": windows(rec["health"], "processing"),
        "robot_gw_wakeup_ms": windows(rec["health"], "wakeup"),
        "controller_compute_ms": windows(rec["health"], "compute", "controller"),
        "misses_per_second": misses_per_second(rec["health"]),
        "stamps": {"cycles_in_recording": len(st.ipocs), "with_command_and_approved": int(st.have.sum()),
                   "seen_by_probe": int(st.havep.sum()), **hops},
        "late_at_probe": {"budget_ms": WAIT_BUDGET_MS, "count": int(st.late.sum()), "culprits": culprits,
                          "first_200": late_list},
        "recorder": recorder_figures(rec, summary, run_dir),
        "wrench_stream": (wrench_stream(rec["wrench"], int(st.recv[0]), int(st.recv[-1]))
                          if len(st.ipocs) else {}),
    }
    if raw.get("probe_wrench_seqs"):
        out["wrench_stream"]["missing_at_probe_vs_recording"] = wrench_cross_check(
            raw["probe_wrench_seqs"], rec["wrench"][:, 0])
    if relay:
        out["relay"] = relay
        out["ratio"] = relay_ratio(hops, relay)
    return out


@dataclass(frozen=True)
class CycleStamps:
    """One cycle's stamps a row, by IPOC: kernel arrival, state, command, wrench read, approved, probe."""

    ipocs: np.ndarray
    recv: np.ndarray
    s_st: np.ndarray
    c_st: np.ndarray
    w_rx: np.ndarray
    a_st: np.ndarray
    p_rx: np.ndarray

    @classmethod
    def of(cls, rec: dict, probe: dict[int, int]) -> CycleStamps:
        """The recording's stamps and the probe's, aligned on the recorded states' IPOCs (0: none)."""
        state, command, approved = rec["state"], rec["command"], rec["approved"]
        ipocs = np.asarray(sorted(state), dtype=np.int64)

        def col(values: list[int]) -> np.ndarray:
            return np.array(values, dtype=np.int64)

        return cls(ipocs=ipocs, recv=col([state[i][0] for i in ipocs]),
                   s_st=col([state[i][1] for i in ipocs]),
                   c_st=col([command.get(i, (0, 0))[0] for i in ipocs]),
                   w_rx=col([command.get(i, (0, 0))[1] for i in ipocs]),
                   a_st=col([approved.get(i, 0) for i in ipocs]), p_rx=col([probe.get(i, 0) for i in ipocs]))

    @property
    def have(self) -> np.ndarray:
        """Cycles with both a command and an approval recorded."""
        return (self.c_st > 0) & (self.a_st > 0)

    @property
    def havep(self) -> np.ndarray:
        """Cycles also seen by the probe."""
        return self.have & (self.p_rx > 0)

    @property
    def path(self) -> np.ndarray:
        """Packet's kernel arrival -> approved at the probe: what the wait budget bounds."""
        return self.p_rx - self.recv

    @property
    def late(self) -> np.ndarray:
        """Cycles the probe did not see approved within the wait budget."""
        return ~self.havep | (self.path > WAIT_BUDGET_MS * NS_PER_MS)

    def hops(self) -> dict[str, dict]:
        """The percentiles of each stretch of the pipeline, over the cycles that have both its ends."""
        have, havep, recv, s_st, c_st, w_rx, a_st, p_rx = (self.have, self.havep, self.recv, self.s_st,
                                                           self.c_st, self.w_rx, self.a_st, self.p_rx)
        return {
            "wake_and_parse_ms": pct((s_st - recv)[have]),  # robot_gw: kernel arrival -> state published
            "state_to_command_ms": pct((c_st - s_st)[have]),  # hop 1 + controller (decode, model, encode)
            "command_to_approved_ms": pct((a_st - c_st)[have]),  # hop 2 + supervisor
            "approved_to_probe_ms": pct((p_rx - a_st)[havep]),  # hop 3
            "state_to_approved_ms": pct((a_st - s_st)[have]),
            "pipeline_round_trip_ms": pct((p_rx - s_st)[havep]),
            "packet_to_approved_at_probe_ms": pct(self.path[havep]),
            "wrench_read_to_approved_at_probe_ms": pct((p_rx - w_rx)[havep & (w_rx > 0)]),
            "wrench_age_at_packet_ms": pct((recv - w_rx)[have & (w_rx > 0)]),
        }

    def late_culprits(self) -> tuple[dict[str, int], list[dict]]:
        """Which stretch made each late cycle late (the one furthest above its median): counts, first 200."""
        culprits: dict[str, int] = {}
        late_list: list[dict] = []
        havep = self.havep
        parts = {"wake_and_parse": self.s_st - self.recv, "hop1_controller": self.c_st - self.s_st,
                 "hop2_supervisor": self.a_st - self.c_st, "hop3_back": self.p_rx - self.a_st}
        med = {k: float(np.median(v[havep])) if havep.any() else 0.0 for k, v in parts.items()}
        t0 = self.recv[0] if len(self.ipocs) else 0
        for k in np.nonzero(self.late)[0]:
            extra: dict[str, float] = {}
            if not havep[k]:
                who = "no command" if self.c_st[k] == 0 else ("no approved" if self.a_st[k] == 0
                                                               else "probe missed")
            else:
                excess = {name: float(v[k]) - med[name] for name, v in parts.items()}
                who = max(excess, key=lambda name: excess[name])
                extra = {name: round(float(v[k]) / NS_PER_MS, 3) for name, v in parts.items()}
            culprits[who] = culprits.get(who, 0) + 1
            if len(late_list) < 200:
                late_list.append({"t_s": round((self.recv[k] - t0) / NS_PER_S, 3), "ipoc": int(self.ipocs[k]),
                                  "culprit": who, **extra})
        return culprits, late_list


def relay_ratio(hops: dict[str, dict], relay: dict) -> dict[str, float]:
    """The pipeline's latencies over the bare relay chain's: what the services add to the transport."""
    rt_p, rt_r = hops["pipeline_round_trip_ms"], relay["round_trip_ms"]
    st_p, st_r = hops["state_to_approved_ms"], relay["state_to_approved_stamp_ms"]

    def ratio(a: dict, b: dict, q: str) -> float:
        return round(a[q] / b[q], 2) if b.get(q) else 0.0

    return {"round_trip_p50": ratio(rt_p, rt_r, "p50"), "round_trip_p99": ratio(rt_p, rt_r, "p99"),
            "state_to_approved_p50": ratio(st_p, st_r, "p50"),
            "state_to_approved_p99": ratio(st_p, st_r, "p99")}


def pooled(a: dict, b: dict) -> dict:
    """Two relay runs as one reference: every percentile the mean of the two, counts summed."""
    out = dict(a)
    for key, va in a.items():
        vb = b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict) and "p50" in va:
            out[key] = {q: round((va[q] + vb[q]) / 2, 4) if q != "n" else va[q] + vb[q] for q in va}
        elif isinstance(va, dict) and isinstance(vb, dict) and key == "within_ms":
            out[key] = {q: round((va[q] + vb[q]) / 2, 5) for q in va}
    out["cycles"], out["lost"] = a["cycles"] + b["cycles"], a["lost"] + b["lost"]
    out["pooled_from"] = "mean of the runs before and after the cell"
    return out


def wrench_cross_check(probe_seqs: list[int], recorded: np.ndarray) -> dict:
    """Wrench seqs missing at the probe and in the recording, over the range both saw."""
    p, r = np.unique(np.asarray(probe_seqs, dtype=np.int64)), np.unique(recorded)
    lo, hi = max(p[0], r[0]), min(p[-1], r[-1])
    every = np.arange(lo, hi + 1)
    miss_p = set(np.setdiff1d(every, p).tolist())
    miss_r = set(np.setdiff1d(every, r).tolist())
    return {"range": [int(lo), int(hi)], "missing_at_probe": len(miss_p), "missing_in_recording": len(miss_r),
            "missing_in_both": len(miss_p & miss_r)}


def read_recorder_summary(path: Path) -> dict:
    """The recorder's one-line JSON summary at exit (messages, drops), if it printed one."""
    if not path.exists():
        return {}
    for line in reversed(path.read_text(errors="replace").splitlines()):
        if '"event": "summary"' in line:
            with_files = json.loads(line)
            with_files.pop("files", None)
            return with_files
    return {}


def machine() -> dict:
    """nproc, uname -m, Python, CPU model, kernel, date."""
    model = ""
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {"nproc": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "cpu": model, "kernel": platform.release(), "zenoh": importlib.metadata.version("eclipse-zenoh"),
            "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M")}


def recorder_bench() -> dict:
    """bench.bench_recorder --quick, parsed: the writer's rate and the highest loss-free Zenoh rate."""
    done = subprocess.run([sys.executable, "-m", "bench.bench_recorder", "--quick"], cwd=REPO,
                          env=child_env(REPO), capture_output=True, text=True, timeout=900)
    text = done.stdout
    best = re.search(r"highest sustained rate without loss: ([\d,]+) msg/s", text)
    writer = re.search(r"writer alone, zstd: ([\d,]+) msg/s", text)
    return {"rc": done.returncode,
            "zenoh_loss_free_msg_per_s": int(best.group(1).replace(",", "")) if best else 0,
            "writer_zstd_msg_per_s": int(writer.group(1).replace(",", "")) if writer else 0,
            "output": text[-3000:]}


def verdicts(f: dict) -> dict[str, bool]:
    """Each goal of the issue: met or not."""
    rl = f["reply_latency_ms"]
    rw = rl["robot_gw_whole_run"] or {}
    reply_p99 = max(rw.get("p99_max_ms", 0.0), rl["robot_gw_last_5000"]["p99"])
    reply_max = max(rw.get("max_ms", 0.0), rl["robot_gw_last_5000"]["max"])
    ew = f["e2e_latency_ms"]["robot_gw_whole_run"] or {}
    out = {
        "on_time_ratio >= 99.9 %": f["on_time_ratio"] >= GOALS["on_time_ratio"],
        "fresh_ratio >= 99.9 %": (f.get("fresh_ratio") or 0.0) >= GOALS["on_time_ratio"],
        "0 stalls, commanded acceleration never over a_max": f.get("stalls") == 0
            and f.get("accel_over_limit") == 0,
        "reply p99 <= 2 ms (every 5000-cycle window)": reply_p99 <= GOALS["reply_p99_ms"],
        "reply never past the cycle (max < 4 ms, no late reply)":
            reply_max < GOALS["reply_max_ms"] and f["late_replies"] == 0,
        "force-sample to reply p99 <= 2 ms (every window)":
            max(ew.get("p99_max_ms", 0.0), f["e2e_latency_ms"]["robot_gw_last_5000"]["p99"])
            <= GOALS["e2e_p99_ms"],
        "recorder lost nothing": f["recorder"]["lost"] == 0 and f["recorder"]["drops"] == 0,
    }
    if "ratio" in f:
        out["pipeline round trip <= 1.3x raw (p50 and p99)"] = (
            0 < f["ratio"]["round_trip_p50"] <= GOALS["ratio_max"]
            and 0 < f["ratio"]["round_trip_p99"] <= GOALS["ratio_max"])
    if "recorder_bench" in f:
        out["recorder >= 20 k msg/s without loss (bench_recorder)"] = (
            f["recorder_bench"]["zenoh_loss_free_msg_per_s"] >= GOALS["recorder_msg_per_s"])
    return out


def wrench_line(w: dict) -> str:
    """The force stream's regularity in one line."""
    if not w:
        return "no wrench recorded"
    return (f"{w['rate_hz']:.0f} records/s in {w.get('message_rate_hz', 0):.0f} messages/s; record gaps "
            f"p99 {w['interarrival_ms']['p99']:.2f} max "
            f"{w['interarrival_ms']['max']:.2f} ms; stalls > {STALL_MS:g} ms at the kernel (the sender's): "
            f"{w['stalls']}; sensor_gw read->publish p99 {w['sensor_gw_read_to_publish_ms']['p99']:.2f} ms")


def print_table(f: dict) -> None:
    """The figures for a person."""
    def p(d: dict) -> str:
        return f"p50 {d.get('p50', 0):.3f}  p99 {d.get('p99', 0):.3f}  max {d.get('max', 0):.3f} ms"

    rl, el, st = f["reply_latency_ms"], f["e2e_latency_ms"], f["stamps"]
    rows = [
        ("RSI cycles", f"{f['cycles']}  (late replies {f['late_replies']}, RSI timeouts {f['rsi_timeouts']}, "
                       f"holds {f['holds']})"),
        ("on-time ratio", f"{100 * f['on_time_ratio']:.3f} %"),
        ("fresh ratio (this or the previous IPOC)", f"{100 * (f.get('fresh_ratio') or 0.0):.3f} %"),
        ("stalls, max commanded accel", f"{f.get('stalls')}, {f.get('max_commanded_accel_mps2')} m/s^2 "
                                        f"({f.get('accel_over_limit')} cycles over a_max)"),
        ("reply latency, robot_gw (last 5000)", p(rl["robot_gw_last_5000"])),
        ("reply latency, robot_gw (whole run)", json.dumps(rl["robot_gw_whole_run"])),
        ("reply latency, robot side (all)", p(rl["robot_side_all_cycles"])),
        ("force-sample to reply (last 5000)", p(el["robot_gw_last_5000"])),
        ("force-sample to reply (whole run)", json.dumps(el["robot_gw_whole_run"])),
        ("  wrench age at packet arrival", p(st["wrench_age_at_packet_ms"])),
        ("  wrench stream", wrench_line(f.get("wrench_stream", {}))),
        ("hop: packet -> state published", p(st["wake_and_parse_ms"])),
        ("hop: state -> command (controller)", p(st["state_to_command_ms"])),
        ("hop: command -> approved (supervisor)", p(st["command_to_approved_ms"])),
        ("hop: approved -> probe", p(st["approved_to_probe_ms"])),
        ("  controller compute (health)", json.dumps(f.get("controller_compute_ms", {}))),
        ("pipeline round trip (3 hops)", p(st["pipeline_round_trip_ms"])),
        ("packet -> approved at probe", p(st["packet_to_approved_at_probe_ms"])),
        (f"late at probe (> {WAIT_BUDGET_MS} ms)",
         f"{f['late_at_probe']['count']}  {f['late_at_probe']['culprits']}"),
    ]
    if "relay" in f:
        r = f["relay"]
        rows += [
            ("raw relay round trip (3 hops)", p(r["round_trip_ms"]) + f"  lost {r['lost']}"),
            ("raw relay: within " + " / ".join(r["within_ms"]) + " ms",
             " / ".join(f"{100 * v:.2f} %" for v in r["within_ms"].values())),
            ("raw relay hops", "  ".join(f"{r[h]['p50']:.3f}/{r[h]['p99']:.3f}"
                                        for h in ("hop_state_ms", "hop_command_ms", "hop_approved_ms"))
             + "  (p50/p99 ms)"),
            ("ratio pipeline / raw", json.dumps(f["ratio"])),
        ]
    rc = f["recorder"]
    rows += [
        ("recorder", f"{rc['messages']} msgs, {rc['msg_per_s']:.0f} msg/s (busiest second "
                     f"{rc['busiest_second_msgs']}), lost {rc['lost']}, drops {rc['drops']}"),
    ]
    if "recorder_bench" in f:
        rb = f["recorder_bench"]
        rows.append(("recorder bench (--quick)",
                     f"loss-free {rb['zenoh_loss_free_msg_per_s']:,} msg/s through Zenoh; "
                     f"writer {rb['writer_zstd_msg_per_s']:,} msg/s"))
    ld = f["load"]
    rows += [
        ("load average before / after", f"{f['loadavg_before']} / {f['loadavg_after']}"),
        ("CPU while cycling", f"machine {100 * ld.get('machine_busy_share', 0):.0f} %, this run "
                              f"{100 * ld.get('this_run_share', 0):.0f} %, others "
                              f"{100 * ld.get('others_share', 0):.0f} % (of {ld.get('cpus')} CPUs), "
                              f"hypervisor steal {100 * ld.get('steal_share', 0):.1f} %"),
    ]
    width = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{width}}  {b}")
    for goal, ok in f["verdicts"].items():
        print(f"{'MET ' if ok else 'MISSED'}  {goal}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table; write <out>/bench-cell.json (and --json)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["probe"]:
        return run_probe(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of RSI cycling")
    ap.add_argument("--out", help="run directory (default out/bench-cell-<time>)")
    ap.add_argument("--json", help="also write the figures here")
    ap.add_argument("--relay", choices=("concurrent", "around", "none"), default="concurrent",
                    help="relay chain next to the cell (same load; default), alone just before and after "
                         "it, or none")
    ap.add_argument("--relay-seconds", type=float, default=20.0, help="each relay run of --relay around")
    ap.add_argument("--no-probe", dest="probe", action="store_false", help="no approved-command probe")
    ap.add_argument("--probe-wrench", action="store_true",
                    help="the probe also counts ft/wrench seqs: is a wrench the recording lacks lost for "
                         "every subscriber (at sensor_gw) or only for the recorder?")
    ap.add_argument("--recorder-bench", action="store_true",
                    help="afterwards run python -m bench.bench_recorder --quick for the throughput goal")
    ap.add_argument("--analyse", metavar="RUN_DIR",
                    help="only redo the figures of a finished run (its bench-raw.json, summary, relay files)")
    args = ap.parse_args(argv)
    if args.analyse:
        run_dir = Path(args.analyse).resolve()
        done = run_dir / "bench-cell.json"
        meta = json.loads(done.read_text()) if done.exists() else {}
        raw = json.loads((run_dir / "bench-raw.json").read_text())
        relay_mode = "around" if (run_dir / "relay-before.json").exists() else \
            ("concurrent" if (run_dir / "relay.json").exists() else "none")
        around = {k: json.loads((run_dir / f"relay-{k}.json").read_text()) for k in ("before", "after")
                  if (run_dir / f"relay-{k}.json").exists()}
        keep = {k: meta[k] for k in ("duration_s", "loadavg_before", "loadavg_after", "wall_s", "machine",
                                     "recorder_bench", "loadavg_after_recorder_bench") if k in meta}
        return report(args, run_dir, raw, relay_mode, around, keep)
    run_dir = Path(args.out or Path("out") / f"bench-cell-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "bench-logs").mkdir(parents=True, exist_ok=True)
    before = loadavg()
    t0 = time.monotonic()
    around: dict = {}
    if args.relay == "around":
        around["before"] = relay_alone(args.relay_seconds, run_dir, "relay-before")
    raw = run_cell(args, run_dir)
    (run_dir / "bench-raw.json").write_text(json.dumps(raw))  # --analyse can redo the figures from it
    if args.relay == "around":
        around["after"] = relay_alone(args.relay_seconds, run_dir, "relay-after")
    keep = {"duration_s": args.duration, "loadavg_before": before, "loadavg_after": loadavg(),
            "wall_s": round(time.monotonic() - t0, 1), "machine": machine()}
    if args.recorder_bench:
        keep["recorder_bench"] = recorder_bench()
        keep["loadavg_after_recorder_bench"] = loadavg()
    return report(args, run_dir, raw, args.relay, around, keep)


def report(args: argparse.Namespace, run_dir: Path, raw: dict, relay_mode: str, around: dict,
           keep: dict) -> int:
    """Figures of one run from its files; printed, and written to <run_dir>/bench-cell.json."""
    summary = json.loads((run_dir / "summary.json").read_text())
    if not summary.get("recording"):
        print(f"bench_cell: no recording in {run_dir}", file=sys.stderr)
        return 1
    rec = read_recording(Path(summary["recording"]), raw["cell"])
    relay_file = run_dir / "relay.json"
    relay = None
    if relay_mode == "concurrent" and relay_file.exists():
        relay = json.loads(relay_file.read_text())
    elif relay_mode == "around" and around.get("before") and around.get("after"):
        relay = pooled(around["before"], around["after"])
    figures = analyse(raw, summary, rec, relay, run_dir)
    figures["relay_mode"] = relay_mode
    if relay_mode == "around":
        figures["relay_before"], figures["relay_after"] = around.get("before"), around.get("after")
    figures.update(keep)
    figures.update(load=raw["load"], hrc_up_command=raw["hrc_up_command"], hrc_up_rc=raw["hrc_up_rc"],
                   relay_rc=raw.get("relay_rc"), probe=bool(raw["probe_rows"]),
                   problems=summary.get("problems", []), run_dir=str(run_dir))
    figures["verdicts"] = verdicts(figures)
    text = json.dumps(figures, indent=2)
    (run_dir / "bench-cell.json").write_text(text)
    if args.json:
        Path(args.json).write_text(text)
    print_table(figures)
    print(f"figures: {run_dir / 'bench-cell.json'}")
    return 0 if raw["hrc_up_rc"] == 0 else 1


if __name__ == "__main__":
    threading.current_thread().name = "bench_cell"
    sys.exit(main())
