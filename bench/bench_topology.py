"""The CPU floor of the cell's message pattern: five null services that only move the messages.

Command: ``.venv/bin/python -m bench.bench_topology --duration 20 [--out FILE.json]``
Figures in bench/RESULTS.md ("The floor of the message pattern").

Each topology is five processes named after the services, on the cell's Zenoh settings (peers
through a router of their own, history publishers as the services declare them, express at
Priority.REAL_TIME, inline callbacks on the cycle path, the recorder's indirect one), passing
messages of the real encoded sizes at the real rates: the robot's 4 ms cycle paced by absolute
deadlines, the supervisor's 50 Hz heartbeat. A callback copies the payload out (as every service
does before decoding) and, where the service answers, publishes the answer's bytes; nothing is
decoded or computed. So each process's CPU is what Zenoh and the interpreter's entry cost for
that process's share of the pattern: the part of the real services' CPU that no faster Python
can remove, only fewer messages. The unit is a relay hop measured in the same run (bench.relay),
as bench.bench_cpu does, so the two benchmarks' figures compare.

Topologies (``TOPOLOGIES``): ``cell`` is today's (docs/ARCHITECTURE.md, Processes); the others are
candidate protocol changes, measured before any is built.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import zenoh

from bench import REPO
from bench.bench_cell import loadavg, machine
from bench.bench_cpu import SERVICES, find, measure, run_cell, run_relays
from bench.relay import POSE, STEP, approved_command, motion_command
from common import bus
from common.messages import (
    ForceSample,
    Keys,
    RobotState,
    SafetyStatus,
    Wrench,
    Zone,
    encode,
)
from common.procs import child_env, free_port, stop

CYCLE_S = 0.004
HEARTBEAT_HZ = 50.0
RECORDER_WAKE_S = 0.05  # the recorder's writer wakes this often (services/recorder/shell.py)
SETTLE_S = 3.0
ROLES = ("robot_gw", "sensor_gw", "controller", "safety_walls", "recorder")
# what each key's message is in the cell (its size comes from a full-size encoded message)
STATE, WRENCH, COMMAND, APPROVED, STATUS = "robot/state", "ft/wrench", "controller/command", \
    "safety/approved", "safety/status"


@dataclass(frozen=True)
class Role:
    """One null service: what it subscribes, which arrival it answers and with what."""

    subs: tuple[str, ...]  # keys (under hrc/<cell>/) it subscribes inline
    answers: tuple[tuple[str, str], ...] = ()  # (arrival key, key it publishes at once)
    paced: str = ""  # a key it publishes every cycle from its own loop
    carries: tuple[str, ...] = ()  # the messages its published one carries besides its own


def _cell() -> dict[str, Role]:
    return {
        "robot_gw": Role(subs=(APPROVED, STATUS), paced=STATE),
        "sensor_gw": Role(subs=(STATE,), paced=WRENCH),  # the state's arrival: the robot's phase
        "controller": Role(subs=(STATE, WRENCH), answers=((STATE, COMMAND),)),
        "safety_walls": Role(subs=(STATE, WRENCH, COMMAND), answers=((COMMAND, APPROVED),)),
        "recorder": Role(subs=(STATE, WRENCH, COMMAND, APPROVED, STATUS)),
    }


def _state_carries_wrench() -> dict[str, Role]:
    """sensor_gw sends its batch to robot_gw only; the robot state carries it on."""
    return {
        "robot_gw": Role(subs=(WRENCH, APPROVED, STATUS), paced=STATE, carries=(WRENCH,)),
        "sensor_gw": Role(subs=(), paced=WRENCH),
        "controller": Role(subs=(STATE,), answers=((STATE, COMMAND),)),
        "safety_walls": Role(subs=(STATE, COMMAND), answers=((COMMAND, APPROVED),)),
        "recorder": Role(subs=(STATE, COMMAND, APPROVED, STATUS)),
    }


def _one_chain() -> dict[str, Role]:
    """The above, and the command carries the state it answers: the supervisor hears one message."""
    return {
        "robot_gw": Role(subs=(WRENCH, APPROVED, STATUS), paced=STATE, carries=(WRENCH,)),
        "sensor_gw": Role(subs=(), paced=WRENCH),
        "controller": Role(subs=(STATE,), answers=((STATE, COMMAND),), carries=(STATE, WRENCH)),
        "safety_walls": Role(subs=(COMMAND,), answers=((COMMAND, APPROVED),)),
        "recorder": Role(subs=(STATE, COMMAND, APPROVED, STATUS)),
    }


TOPOLOGIES = {"cell": _cell(), "state_carries_wrench": _state_carries_wrench(), "one_chain": _one_chain()}


def payloads() -> dict[str, bytes]:
    """A full-size encoded message per key, as the services fill them."""
    now = time.time_ns()
    rec = ForceSample(123456, 7890, (12.345678, -3.456789, 45.678901), (0.123456, -0.234567, 0.345678),
                      True, 0, now)
    state = RobotState(seq=123456, stamp_ns=now, ipoc=1_000_000, pose=POSE, delay=0, recv_ns=now,
                       last_step=STEP, last_step_ipoc=999_996, last_step_source=999_996,
                       commanded=STEP)
    cmd = motion_command(123456, 1_000_000, now, now)
    return {
        STATE: encode(state),
        WRENCH: encode(Wrench(seq=123456, stamp_ns=now, force=rec.force, torque=rec.torque, valid=True,
                              rdt_sequence=7890, ft_sequence=123456, recv_ns=now, biased=True,
                              earlier=(rec, rec, rec))),
        COMMAND: encode(cmd),
        APPROVED: encode(approved_command(123456, cmd, now)),
        STATUS: encode(SafetyStatus(seq=123456, stamp_ns=now, ok=True, latched=False, epoch=now,
                                    zones=(Zone.INSIDE,) * 6, approved=123456)),
    }


def sized(key: str, role: Role, base: dict[str, bytes]) -> bytes:
    """The bytes ``role`` publishes on ``key``: its own message plus those it carries."""
    return base[key] + b"".join(base[k] for k in role.carries)


class Node:
    """One null service in its process: subscriptions that copy, answers that publish at once."""

    def __init__(self, session: zenoh.Session, keys: Keys, name: str, role: Role) -> None:
        self.role = role
        self.is_recorder = name == "recorder"
        self.prefix = keys.prefix
        self.counts: collections.Counter[str] = collections.Counter()
        base = payloads()
        self.out: dict[str, bytes] = {}
        self.pubs: dict[str, zenoh.ext.AdvancedPublisher] = {}
        published = {k for _, k in role.answers} | ({role.paced} if role.paced else set())
        if name == "safety_walls":
            published.add(STATUS)
        for key in published:
            rate = HEARTBEAT_HZ if key == STATUS else 1.0 / CYCLE_S
            qos: dict = {"express": True}
            if key != STATUS:
                qos["priority"] = zenoh.Priority.REAL_TIME
            if key == STATE:
                qos["congestion_control"] = zenoh.CongestionControl.DROP
            self.pubs[key] = bus.declare_history_publisher(session, f"{self.prefix}/{key}", rate_hz=rate,
                                                           **qos)
            self.out[key] = sized(key, role, base)
        self.answer = dict(role.answers)
        self.arrived = threading.Event()  # robot_gw's cycle waits for its approval
        self.queue: collections.deque[tuple[str, bytes]] = collections.deque()
        self.subs: list[zenoh.Subscriber] = []
        for key in role.subs:
            cb = self.on_sample
            handler = cb if self.is_recorder else bus.inline(cb)  # the recorder's live one is indirect
            self.subs.append(session.declare_subscriber(f"{self.prefix}/{key}", handler))

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Copy the payload out; answer where the service answers; wake robot_gw's cycle."""
        data = sample.payload.to_bytes()
        key = str(sample.key_expr)[len(self.prefix) + 1:]
        self.counts[key] += 1
        if self.is_recorder:
            self.queue.append((key, data))  # the recorder: to its writer
        reply = self.answer.get(key)
        if reply is not None:
            self.pubs[reply].put(self.out[reply])
        if key == APPROVED:
            self.arrived.set()

    def run(self, stopper: bus.Stopper, name: str) -> None:
        """The process's own loop: the robot's cycle, sensor_gw's batch, the heartbeat, the writer."""
        if not (self.role.paced or name in ("safety_walls", "recorder")):
            stopper.wait()  # like the controller's: its main thread only waits for the stop
            return
        period = RECORDER_WAKE_S if name == "recorder" else (
            1.0 / HEARTBEAT_HZ if name == "safety_walls" else CYCLE_S)
        offset = CYCLE_S / 2 if name == "sensor_gw" else 0.0  # the batch goes out between two states
        t_next = time.monotonic() + offset
        while not stopper.stopped:
            t_next += period
            if self.role.paced == STATE:
                self.arrived.clear()
                self.pubs[STATE].put(self.out[STATE])
                self.arrived.wait(CYCLE_S / 2)  # robot_gw's wait budget for this IPOC's approval
            elif self.role.paced:
                self.pubs[self.role.paced].put(self.out[self.role.paced])
            elif name == "safety_walls":
                self.pubs[STATUS].put(self.out[STATUS])
            elif name == "recorder":
                while self.queue:
                    self.queue.popleft()
            delay = t_next - time.monotonic()
            if delay > 0:
                stopper.wait(delay)
            else:
                t_next = time.monotonic()

    def close(self) -> None:
        """Undeclare."""
        for sub in self.subs:
            with contextlib.suppress(zenoh.ZError):
                sub.undeclare()
        for pub in self.pubs.values():
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()


def run_node(args: argparse.Namespace) -> int:
    """One null service until SIGTERM; its message counts to --dump."""
    stopper = bus.Stopper().install()
    sys.setswitchinterval(0.0005)  # the services' GIL switch interval
    keys = Keys(args.cell)
    session = zenoh.open(bus.zenoh_config(connect=[args.connect], mode="peer"))
    try:
        node = Node(session, keys, args.role, TOPOLOGIES[args.topology][args.role])
        token = session.liveliness().declare_token(keys.alive(args.role))
        node.run(stopper, args.role)
        token.undeclare()
        node.close()
    finally:
        session.close()
    Path(args.dump).write_text(json.dumps({"role": args.role, "counts": dict(node.counts)}))
    return 0


def events_per_cycle(topology: dict[str, Role]) -> dict[str, float]:
    """Message events (each receive and each publish) per robot cycle, per process, by design."""
    rate = {k: 1.0 for k in (STATE, WRENCH, COMMAND, APPROVED)} | {STATUS: HEARTBEAT_HZ * CYCLE_S}
    out = {}
    for name, role in topology.items():
        sent = [k for _, k in role.answers] + ([role.paced] if role.paced else []) + \
            ([STATUS] if name == "safety_walls" else [])
        out[name] = round(sum(rate[k] for k in role.subs) + sum(rate[k] for k in sent), 2)
    return out


def run_topology(name: str, args: argparse.Namespace, work: Path) -> dict:
    """One topology's five processes, measured over --duration after --warmup."""
    cell = f"topo{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = child_env(REPO)
    d = work / name
    d.mkdir(parents=True, exist_ok=True)
    log = (d / "nodes.log").open("w")
    procs = [subprocess.Popen([sys.executable, "-m", "hrc.cell.router", "--listen", endpoint],
                              cwd=REPO, env=env, stdout=log, stderr=log)]
    try:
        time.sleep(0.5)
        for role in ROLES:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "bench.bench_topology", "node", "--topology", name, "--role", role,
                 "--cell", cell, "--connect", endpoint, "--dump", str(d / f"{role}.json")],
                cwd=REPO, env=env, stdout=log, stderr=log))
        time.sleep(args.warmup)
        pids = {r: find(f"--role {r} ", str(d)) for r in ROLES}
        pids["router"] = procs[0].pid
        if any(p is None for p in pids.values()):
            raise RuntimeError(f"{name}: not every node started (see {d / 'nodes.log'})")
        res = measure(pids, args.duration)  # type: ignore[arg-type]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            stop(p, timeout=15)
        log.close()
    res["counts"] = {}
    for role in ROLES:
        try:
            res["counts"][role] = json.loads((d / f"{role}.json").read_text())["counts"]
        except (OSError, ValueError):
            res["counts"][role] = None  # it did not finish cleanly: the figures are still its CPU
    res["events_per_cycle"] = events_per_cycle(TOPOLOGIES[name])
    return res


def above_floor(cell: dict, first: dict, again: dict) -> dict[str, dict[str, float]]:
    """Per service: the real CPU and its null pattern's (the mean of the measurements just before and
    just after the real cell), in cores; real / null; and how far the two null measurements differ."""
    out: dict[str, dict[str, float]] = {}
    for s in (*SERVICES, "five"):
        if s == "five":
            real = sum(cell["roles"][x]["cpu"] for x in SERVICES)
            a, b = first["five_cpu"], again["five_cpu"]
        else:
            real, a, b = cell["roles"][s]["cpu"], first["roles"][s]["cpu"], again["roles"][s]["cpu"]
        null = (a + b) / 2
        out[s] = {"real": round(real, 3), "null": round(null, 3), "own": round(real - null, 3),
                  "real_over_null": round(real / null, 2) if null else 0.0,
                  "null_drift": round(b / a - 1.0, 3) if a else 0.0}
    return out


def floor_table(rows: dict[str, dict[str, float]]) -> str:
    """The markdown table for bench/RESULTS.md."""
    lines = ["| service | real (cores) | its null pattern (cores) | its own work (cores) | real / null | "
             "null before -> after |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {s} | {r['real']:.3f} | {r['null']:.3f} | {r['own']:.3f} | {r['real_over_null']:.2f}x | "
              f"{100 * r['null_drift']:+.0f} % |" for s, r in rows.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bench_topology", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    n = sub.add_parser("node", help="one null service (run by the benchmark itself)")
    n.add_argument("--topology", choices=sorted(TOPOLOGIES), required=True)
    n.add_argument("--role", choices=ROLES, required=True)
    n.add_argument("--cell", required=True)
    n.add_argument("--connect", required=True)
    n.add_argument("--dump", required=True)
    p.add_argument("--duration", type=float, default=20.0, help="measured seconds, each topology")
    p.add_argument("--warmup", type=float, default=5.0, help="seconds of cycling before measuring")
    p.add_argument("--only", action="append", choices=sorted(TOPOLOGIES), help="these topologies only")
    p.add_argument("--cell", action="store_true",
                   help="also measure the real cell (bench.bench_cpu's part 1): each service above its floor")
    p.add_argument("--out", help="the JSON file (default: a temporary folder's)")
    args = p.parse_args(argv)
    args.profile = False  # bench.bench_cpu's run_cell reads it
    if args.cmd == "node":
        return run_node(args)
    if not (args.duration > 0 and args.warmup >= 0):
        p.error("--duration must be > 0 and --warmup >= 0")
    work = Path(tempfile.mkdtemp(prefix="bench-topology-"))
    res: dict = {"machine": machine(), "uptime_before": loadavg(), "duration_s": args.duration,
                 "relays": [], "topologies": {}}
    names = list(args.only or TOPOLOGIES)
    if args.cell and "cell" not in names:
        names.insert(0, "cell")

    def relay() -> float:
        time.sleep(SETTLE_S)  # the previous processes' exit is not measured as "others"
        r = run_relays(args, work)
        res["relays"].append(r)
        hop = sum(x["cpu"] for x in r["roles"].values()) / len(r["roles"])
        print(f"relay hop {hop:.4f} cores; others {r['others_cores']} cores meanwhile", flush=True)
        return hop

    def null(name: str) -> dict:
        time.sleep(SETTLE_S)
        t = run_topology(name, args, work)
        t["five_cpu"] = round(sum(t["roles"][r]["cpu"] for r in ROLES), 3)
        t["events"] = round(sum(t["events_per_cycle"].values()), 2)
        print(f"{name}: {t['events']} events/cycle, five {t['five_cpu']:.3f} cores, router "
              f"{t['roles']['router']['cpu']:.3f}, others {t['others_cores']} cores", flush=True)
        return t

    before = relay()
    for name in names:  # each null pattern between two relay measurements: a drifting machine shows
        t = null(name)
        if name == "cell" and args.cell:  # the real cell between two of its null patterns
            time.sleep(SETTLE_S)
            res["cell"] = run_cell(args, work)
            print(f"real cell: five {sum(res['cell']['roles'][s]['cpu'] for s in SERVICES):.3f} cores, "
                  f"others {res['cell']['others_cores']} cores", flush=True)
            res["cell_floor_after"] = again = null(name)
            res["above_floor"] = above_floor(res["cell"], t, again)
        after = relay()
        hop = (before + after) / 2
        t["relay_hop_cpu"] = round(hop, 4)
        t["relay_drift"] = round(after / before - 1.0, 3)  # the machine's own speed moved this much
        t["five_hops"] = round(t["five_cpu"] / hop, 2)
        t["hops"] = {r: round(t["roles"][r]["cpu"] / hop, 2) for r in ROLES}
        res["topologies"][name] = t
        before = after
    res["uptime_after"] = loadavg()
    print("| null pattern | events per cycle | the five (hops) | per process (hops) | "
          "relay hop (cores), drift |")
    print("| --- | --- | --- | --- | --- |")
    for name, t in res["topologies"].items():
        per = ", ".join(f"{r} {v:.1f}" for r, v in t["hops"].items())
        print(f"| {name} | {t['events']} | {t['five_hops']:.1f} | {per} | {t['relay_hop_cpu']:.4f}, "
              f"{100 * t['relay_drift']:+.0f} % |")
    if "above_floor" in res:
        print(floor_table(res["above_floor"]))
    out = Path(args.out) if args.out else work / "bench-topology.json"
    out.write_text(json.dumps(res, indent=1))
    print(f"load {res['uptime_before']} -> {res['uptime_after']}; JSON in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
