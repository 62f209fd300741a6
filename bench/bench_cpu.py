"""Where the cell's CPU goes: per process and per thread, in relay-hop equivalents, with profiles.

Command: ``.venv/bin/python -m bench.bench_cpu --duration 20 [--profile] [--out DIR]``
Figures in bench/RESULTS.md ("CPU per process").

Two measurements, one after the other on the same machine, each over ``--duration`` s:

1. the cell: ``hrc up --scenario soak`` (the five services, the router, the stand-ins), measured
   from /proc once the robot has cycled for ``--warmup`` s: each process's CPU (1.0 = one core), split
   by thread name (``python``: the service's own threads; ``rx-*``, ``tx-*``, ``net-*``, ``acc-*``:
   Zenoh's runtimes, where the inline callbacks run); with ``--profile``, py-spy samples each service
   for the same window (where its Python time goes: the top functions by own samples); and each
   service's own account of its subscriptions' callbacks over the run (the health answer's ``cpu_s``:
   its thread's CPU clock around every call, which sees what py-spy misses on Zenoh's threads);
2. the relay chain (bench.relay): three trivial processes passing one message each per 4 ms cycle
   over the cell's Zenoh settings. One relay hop's CPU is the unit: the services' CPU is given as
   "hop equivalents", a ratio measured in one run (machines differ, ratios less).

Both read the machine load (``uptime``) before and after, and the CPU the rest of the machine used
meanwhile, summed per process (bench.bench_cell.all_process_jiffies: /proc/stat's own per-CPU counts
are sampled at a 250 Hz tick that beats with the cell's 4 ms cycle): figures taken on a busy machine
say little.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from bench import REPO
from bench.bench_cell import all_process_jiffies, jiffies_between, loadavg, machine
from common.procs import child_env, cpu_totals, stop

SERVICES = ("sensor_gw", "controller", "safety_walls", "robot_gw", "recorder")
GOALS = {"services_hops_max": 7.0, "service_hops_max": 1.8, "standins_hops_max": 4.5}


def clock_ticks() -> int:
    return os.sysconf("SC_CLK_TCK")


def threads_of(pid: int) -> dict[str, int]:
    """CPU jiffies per thread name of one process (threads of one name summed)."""
    out: Counter[str] = Counter()
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return {}
    for tid in tids:
        try:
            st = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
            name = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
        except OSError:
            continue
        f = st.rsplit(")", 1)[1].split()
        kind = name.rstrip("0123456789").rstrip("-") or name
        out[kind] += int(f[11]) + int(f[12])
    return dict(out)


def find(pattern: str, under: str) -> int | None:
    """The pid of a process whose command line holds ``pattern`` and ``under`` (its run dir)."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
        except OSError:
            continue
        if pattern in cmd and under in cmd and "bench_cpu" not in cmd:
            return int(d.name)
    return None


def measure(pids: dict[str, int], seconds: float) -> dict:
    """Per role: CPU (cores) over ``seconds``, and its split by thread name; the rest of the machine."""
    hz, ncpu = clock_ticks(), os.cpu_count() or 1
    a = {r: threads_of(p) for r, p in pids.items()}
    busy0, total0, _ = cpu_totals()
    all0 = all_process_jiffies()
    time.sleep(seconds)
    b = {r: threads_of(p) for r, p in pids.items()}
    busy1, total1, _ = cpu_totals()
    others = jiffies_between(all0, all_process_jiffies(), set(pids.values())) / hz / seconds
    out = {}
    ours = 0.0
    for r in pids:
        split = {k: (v - a[r].get(k, 0)) / hz / seconds for k, v in b[r].items()}
        total = sum(split.values())
        ours += total
        by_thread = sorted(split.items(), key=lambda kv: -kv[1])
        out[r] = {"cpu": round(total, 3), "threads": {k: round(v, 3) for k, v in by_thread if v >= 0.001}}
    ticks = (busy1 - busy0) / max(1, total1 - total0) * ncpu  # /proc/stat: beats with a 4 ms cycle
    return {"roles": out, "machine_busy_cores": round(ours + others, 3), "others_cores": round(others, 3),
            "tick_busy_cores": round(ticks, 3)}


def profile(pid: int, seconds: float, out: Path) -> list[tuple[str, float]]:
    """py-spy's own-sample shares of one process (the top 8 functions), or [] without py-spy."""
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).exists():
        return []
    raw = out.with_suffix(".txt")
    subprocess.run([spy, "record", "-d", str(int(seconds)), "-r", "100", "-f", "raw", "-o", str(raw),
                    "-p", str(pid), "--nonblocking"], capture_output=True, timeout=seconds + 30)
    own: Counter[str] = Counter()
    total = 0
    try:
        lines = raw.read_text().splitlines()
    except OSError:
        return []
    for line in lines:
        stack, _, n = line.rpartition(" ")
        frames = stack.split(";")
        mine = [f for f in frames if any(p in f for p in ("services/", "common/", "core/", "sim/"))]
        own[(mine[-1] if mine else frames[-1]).split(" (")[0]] += int(n)
        total += int(n)
    return [(k, round(v / total, 3)) for k, v in own.most_common(8)] if total else []


def run_cell(args: argparse.Namespace, work: Path) -> dict:
    """The cell alone: per-process CPU while it cycles, and the profiles."""
    run_dir = work / "cell"
    argv = [sys.executable, "-m", "hrc", "up", "--scenario", "soak", "--duration",
            str(args.warmup + args.duration + 10), "--out", str(run_dir), "--quiet", "--no-plot",
            "--summary", str(work / "summary.json")]
    up = subprocess.Popen(argv, cwd=REPO, env=child_env(REPO), stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120
        while not (run_dir / "go").exists():
            if up.poll() is not None or time.monotonic() > end:
                raise RuntimeError("the cell did not start (see its logs)")
            time.sleep(0.2)
        time.sleep(args.warmup)
        pids = {s: find(f"services.{s} ", str(run_dir)) for s in SERVICES}
        pids["standins"] = find("sim.cell", str(run_dir))
        pids["router"] = find("hrc.cell.router", str(run_dir))
        missing = [r for r, p in pids.items() if p is None]
        if missing:
            raise RuntimeError(f"not found: {missing}")
        profiles: dict[str, list] = {}
        spies = []
        if args.profile:
            import threading
            for s in (*SERVICES, "standins"):
                t = threading.Thread(target=lambda s=s: profiles.__setitem__(
                    s, profile(pids[s], args.duration, work / f"py-spy-{s}")), daemon=True)
                t.start()
                spies.append(t)
        result = measure(pids, args.duration)  # type: ignore[arg-type]
        for t in spies:
            t.join(timeout=args.duration + 40)
        result["profiles"] = profiles
        with contextlib.suppress(subprocess.TimeoutExpired):
            up.wait(timeout=120)  # its own end: the summary with the services' last health answers
    finally:
        stop(up, timeout=60)  # SIGTERM, wait, SIGKILL if it will not go
    try:  # the services' own account of their callbacks, RSI_ON to the end (hrc.summary.cpu_figures)
        result["callbacks"] = json.loads((work / "summary.json").read_text()).get("cpu", {})
    except (OSError, ValueError):
        result["callbacks"] = {}
    return result


def run_relays(args: argparse.Namespace, work: Path) -> dict:
    """The relay chain alone: one relay hop's CPU, the unit of the comparison."""
    go = work / "relay-go"
    chain = subprocess.Popen([sys.executable, "-m", "bench.relay", "chain", "--duration",
                              str(args.warmup + args.duration + 5), "--go-file", str(go), "--work",
                              str(work / "relay"), "--quiet"], cwd=REPO, env=child_env(REPO),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(3.0)
        go.touch()
        time.sleep(args.warmup + 1.0)
        pids = {}
        for role in ("controller", "supervisor"):
            pid = find(f"--role {role}", str(work / "relay"))
            if pid is not None:
                pids[role] = pid
        if not pids:
            raise RuntimeError("the relay hops did not start")
        return measure(pids, args.duration)
    finally:
        stop(chain, timeout=60)  # SIGTERM, wait, SIGKILL if it will not go


def table(res: dict) -> str:
    """The markdown table for bench/RESULTS.md."""
    hop = res["relay_hop_cpu"]
    lines = ["| process | CPU (cores) | relay-hop equivalents | threads (cores) |",
             "| --- | --- | --- | --- |"]
    for role, r in res["cell"]["roles"].items():
        th = ", ".join(f"{k} {v:.3f}" for k, v in r["threads"].items())
        lines.append(f"| {role} | {r['cpu']:.3f} | {r['cpu'] / hop:.1f} | {th} |")
    lines.append(f"| **five services** | **{res['services_cpu']:.3f}** | **{res['services_hops']:.1f}** | |")
    return "\n".join(lines)


def callback_table(cpu: dict[str, dict], hop: float) -> str:
    """The services' callbacks, from their own CPU clocks: what Python runs on Zenoh's threads."""
    lines = ["| service | callback | calls/s | us per call | cores | relay hops |",
             "| --- | --- | --- | --- | --- | --- |"]
    for svc, fig in cpu.items():
        for name, c in fig["callbacks"].items():
            if c["calls"]:
                lines.append(f"| {svc} | {name} | {c['calls'] / fig['span_s']:.0f} | {c['us_per_call']} | "
                             f"{c['cores']:.4f} | {c['cores'] / hop:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bench_cpu", description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0, help="measured seconds, each part")
    p.add_argument("--warmup", type=float, default=5.0, help="seconds of cycling before measuring")
    p.add_argument("--profile", action="store_true", help="also sample each service with py-spy")
    p.add_argument("--out", help="folder for the JSON and the profiles (default: a temporary one)")
    args = p.parse_args(argv)
    if not (args.duration > 0 and args.warmup >= 0):
        p.error("--duration must be > 0 and --warmup >= 0")
    work = Path(args.out or tempfile.mkdtemp(prefix="bench-cpu-"))
    work.mkdir(parents=True, exist_ok=True)
    res: dict = {"machine": machine(), "uptime_before": loadavg()}
    res["cell"] = run_cell(args, work)
    res["relays"] = run_relays(args, work)
    res["uptime_after"] = loadavg()
    hops = [r["cpu"] for r in res["relays"]["roles"].values()]
    res["relay_hop_cpu"] = hop = round(sum(hops) / len(hops), 4)
    services = sum(res["cell"]["roles"][s]["cpu"] for s in SERVICES)
    res["services_cpu"] = round(services, 3)
    res["services_hops"] = round(services / hop, 2)
    res["max_service_hops"] = round(max(res["cell"]["roles"][s]["cpu"] for s in SERVICES) / hop, 2)
    res["standins_hops"] = round(res["cell"]["roles"]["standins"]["cpu"] / hop, 2)
    res["goals"] = {"services_hops": res["services_hops"] <= GOALS["services_hops_max"],
                    "max_service_hops": res["max_service_hops"] <= GOALS["service_hops_max"],
                    "standins_hops": res["standins_hops"] <= GOALS["standins_hops_max"]}
    (work / "bench-cpu.json").write_text(json.dumps(res, indent=1))
    print(table(res))
    print(f"relay hop: {hop:.4f} cores; services {res['services_hops']} hops (goal <= 7), largest "
          f"{res['max_service_hops']} (<= 1.8), stand-ins {res['standins_hops']} (<= 4.5); load "
          f"{res['uptime_before']} -> {res['uptime_after']}; others used {res['cell']['others_cores']} "
          f"cores meanwhile; JSON in {work}")
    print(callback_table(res["cell"]["callbacks"], hop))
    for role, prof in res["cell"].get("profiles", {}).items():
        print(f"  {role}: " + "; ".join(f"{name} {100 * share:.0f} %" for name, share in prof))
    return 0


if __name__ == "__main__":
    sys.exit(main())
