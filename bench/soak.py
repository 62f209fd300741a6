"""Soak: run the simulated cell (``hrc up --scenario soak``) for a long time and watch its memory.

Every ``--every`` seconds the resident set (VmRSS) of every process of the cell is read from
/proc: ``hrc up`` itself, the router, the stand-ins (``sim.cell``) and the five services. After
the run, the growth of each is a least-squares slope over the samples after ``--warmup`` seconds
(start-up allocations, imports and Zenoh's first buffers are not growth), reported in MB per hour,
together with ``hrc up``'s own count of RSI timeouts and its problems list.

    .venv/bin/python -m bench.soak --duration 3600 --out out/soak-1h

Goals (issue 8): under 1 MB per service per hour after the first minute, 0 timeouts, 0 problems.
Exit 0 when all three are met, 1 when one is missed, 2 when the cell did not run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from common.procs import child_env, source_root
from core.params import MODEL_NAMES
from core.units import MIB, S_PER_H

KIB = 1024
GOAL_MB_PER_H = 1.0
STOP_GRACE_S = 60.0  # after the scenario: hrc up stops the cell, writes the summary
ROLES = {  # the module in a process's command line -> its name in the report
    "hrc.cell.router": "router", "sim.cell": "sim", "services.robot_gw": "robot_gw",
    "services.sensor_gw": "sensor_gw", "services.controller": "controller",
    "services.safety_walls": "safety_walls", "services.recorder": "recorder",
}


@dataclass
class Series:
    """RSS samples of one role: (seconds since RSI_ON, pid, bytes)."""

    samples: list[tuple[float, int, int]] = field(default_factory=list)
    cpu: list[tuple[float, int, float]] = field(default_factory=list)  # (s since RSI_ON, pid, CPU s)

    def pids(self) -> list[int]:
        """Every PID seen, in order (more than one: the process was restarted)."""
        seen: list[int] = []
        for _, pid, _ in self.samples:
            if pid not in seen:
                seen.append(pid)
        return seen


def children(root: int) -> list[int]:
    """Every descendant of ``root`` (by /proc/<pid>/stat's parent field)."""
    parent: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        parent[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.extend(kids)
        todo.extend(kids)
    return out


def role_of(pid: int) -> str | None:
    """The cell role of a process from its command line (``python -m <module>``), or None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    for i, a in enumerate(argv[:-1]):
        if a == b"-m":
            return ROLES.get(argv[i + 1].decode(errors="replace"))
    return None


def rss_bytes(pid: int) -> int | None:
    """VmRSS of a process in bytes, or None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * KIB
    except OSError:
        return None
    return None


CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float | None:
    """User plus system CPU time of a process so far (/proc/<pid>/stat), or None if it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def cpu_share(series: Series, warmup_s: float) -> float | None:
    """Cores the last PID of a role used after warm-up (CPU seconds over wall seconds), or None."""
    if not series.cpu:
        return None
    pid = series.cpu[-1][1]
    after = [(t, c) for t, p, c in series.cpu if p == pid and t >= warmup_s]
    if len(after) < 2 or after[-1][0] <= after[0][0]:
        return None
    return round((after[-1][1] - after[0][1]) / (after[-1][0] - after[0][0]), 4)


def slope_per_hour(points: list[tuple[float, int]]) -> float | None:
    """Least-squares slope of (seconds, bytes) in MB per hour; None with fewer than 3 points."""
    if len(points) < 3:
        return None
    n = len(points)
    mt = sum(t for t, _ in points) / n
    mv = sum(v for _, v in points) / n
    var = sum((t - mt) ** 2 for t, _ in points)
    if var <= 0:
        return None
    cov = sum((t - mt) * (v - mv) for t, v in points)
    return cov / var * S_PER_H / MIB


def growth(series: Series, warmup_s: float) -> dict:
    """Figures of one role: RSS at the start, after warm-up, at the end, the max, and the slope
    after warm-up of the last PID (a restarted process starts over)."""
    s = series.samples
    pid = s[-1][1]
    mine = [(t, v) for t, p, v in s if p == pid]
    after = [(t, v) for t, v in mine if t >= warmup_s]
    at_warm = after[0][1] if after else None
    return {
        "pids": series.pids(),
        "samples": len(s),
        "rss_first_mb": round(s[0][2] / MIB, 2),
        "rss_after_warmup_mb": None if at_warm is None else round(at_warm / MIB, 2),
        "rss_last_mb": round(s[-1][2] / MIB, 2),
        "rss_max_mb": round(max(v for _, _, v in s) / MIB, 2),
        "growth_after_warmup_mb": None if at_warm is None else round((after[-1][1] - at_warm) / MIB, 2),
        "slope_mb_per_h": None if (sl := slope_per_hour(after)) is None else round(sl, 3),
        "span_s": round(after[-1][0] - after[0][0], 1) if after else 0.0,
    }


def load_average() -> str:
    """The 1/5/15-minute load averages, for the record (the machine is shared)."""
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def parser() -> argparse.ArgumentParser:
    """The soak's command line: how long, how often to sample, the warm-up, where, which model."""
    ap = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="seconds of RSI cycling (default 300)")
    ap.add_argument("--every", type=float, default=5.0, help="sampling period, s (default 5)")
    ap.add_argument("--warmup", type=float, default=60.0,
                    help="seconds after RSI_ON not counted as growth (default 60)")
    ap.add_argument("--out", type=Path, help="run directory (default out/soak-<time>)")
    ap.add_argument("--model", default="proposed", choices=MODEL_NAMES)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the soak, sample, report (stdout and ``<out>/soak.json``)."""
    args = parser().parse_args(argv)
    out = (args.out or Path("out") / f"soak-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    summary_file = out / "summary.json"
    cmd = [sys.executable, "-m", "hrc", "up", "--scenario", "soak", "--duration", str(args.duration),
           "--model", args.model, "--out", str(out / "run"), "--summary", str(summary_file),
           "--no-plot", "--quiet"]
    load_before = load_average()
    t_wall0 = time.time()
    with (out / "hrc-up.log").open("w") as log:
        up = subprocess.Popen(cmd, env=child_env(source_root()), stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)
    # hrc up touches the go file at RSI_ON: time 0 of the soak
    deadline = time.monotonic() + args.duration + 120.0 + STOP_GRACE_S  # start-up, run, stop
    series, interrupted = sample_memory(up, out / "run" / "go", args.every, deadline)
    load_after = load_average()
    run_summary = json.loads(summary_file.read_text()) if summary_file.exists() else None
    report = {
        "command": " ".join(["python -m bench.soak", *(argv if argv is not None else sys.argv[1:])]),
        "hrc_up": " ".join(cmd[1:]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t_wall0)),
        "machine": f"{platform.machine()}, nproc {os.cpu_count()}, {platform.python_version()}",
        "load_before": load_before, "load_after": load_after,
        "duration_s": args.duration, "every_s": args.every, "warmup_s": args.warmup,
        "hrc_up_exit": up.returncode, "interrupted": interrupted,
        "memory": {role: growth(s, args.warmup) for role, s in sorted(series.items()) if s.samples},
        "cpu_cores_after_warmup": {role: cpu_share(s, args.warmup) for role, s in sorted(series.items())},
        "samples_mb": {role: [[t, pid, round(v / MIB, 2)] for t, pid, v in s.samples]
                       for role, s in sorted(series.items())},
    }
    if run_summary is None:
        report["verdict"] = "the cell did not run to a summary"
        (out / "soak.json").write_text(json.dumps(report, indent=2))
        print(json.dumps(report, indent=2))
        print(f"soak: no summary from hrc up (see {out / 'hrc-up.log'})", file=sys.stderr)
        return 2
    met = judge(report, run_summary)
    (out / "soak.json").write_text(json.dumps(report, indent=2))
    print_report(report)
    return 0 if met else 1


def sample_memory(up: subprocess.Popen, go: Path, every: float,
                  deadline: float) -> tuple[dict[str, Series], bool]:
    """Every process's RSS each ``every`` s from RSI_ON (the go file) until hrc up ends, the deadline or a
    signal, then stop hrc up; returns the series by role and whether a signal cut the soak short."""
    series: dict[str, Series] = {}
    t_go: float | None = None
    interrupted = False

    def stop(signum: int, frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        while up.poll() is None and not interrupted and time.monotonic() < deadline:
            now = time.monotonic()
            if t_go is None and go.exists():
                t_go = now
            if t_go is not None:
                procs = [(up.pid, "hrc_up")] + [(p, r) for p in children(up.pid) if (r := role_of(p))]
                for pid, role in procs:
                    rss, cpu = rss_bytes(pid), cpu_seconds(pid)
                    if rss is not None:
                        series.setdefault(role, Series()).samples.append((round(now - t_go, 2), pid, rss))
                    if cpu is not None:
                        series.setdefault(role, Series()).cpu.append((round(now - t_go, 2), pid, cpu))
            time.sleep(max(0.0, every - (time.monotonic() - now)))
    finally:
        if up.poll() is None:
            up.send_signal(signal.SIGTERM)  # hrc up stops the cell in order and writes the summary
            try:
                up.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                os.killpg(up.pid, signal.SIGKILL)
                up.wait()
    return series, interrupted


def judge(report: dict, run_summary: dict) -> bool:
    """Add the run's figures and the goals to the report; True: every goal met."""
    report.update({
        "cycles": run_summary.get("cycles"), "on_time_ratio": run_summary.get("on_time_ratio"),
        "rsi_timeouts": run_summary.get("rsi_timeouts"), "late_replies": run_summary.get("late_replies"),
        "restarts": run_summary.get("restarts"), "problems": run_summary.get("problems", []),
    })
    slopes = {r: m["slope_mb_per_h"] for r, m in report["memory"].items()}
    over = {r: s for r, s in slopes.items() if s is None or s >= GOAL_MB_PER_H}
    report["goals"] = {"memory_under_1_mb_per_h": not over, "over": over,
                       "zero_timeouts": report["rsi_timeouts"] == 0, "zero_problems": not report["problems"]}
    return not over and report["rsi_timeouts"] == 0 and not report["problems"]


def print_report(r: dict) -> None:
    """The report for a person."""
    print(f"soak {r['duration_s']:.0f} s, {r['date_utc']} UTC, {r['machine']}, "
          f"load {r['load_before']} -> {r['load_after']}")
    print(f"cycles {r['cycles']}, on-time {100 * (r['on_time_ratio'] or 0):.2f} %, RSI timeouts "
          f"{r['rsi_timeouts']}, late replies {r['late_replies']}, restarts {r['restarts'] or 'none'}")
    print(f"{'process':14s} {'first MB':>9s} {'at warm-up':>10s} {'last MB':>8s} {'max MB':>7s} "
          f"{'MB/h after warm-up':>19s} {'CPU (cores)':>11s}")
    cores = r.get("cpu_cores_after_warmup", {})
    for role, m in r["memory"].items():
        sl = "n/a" if m["slope_mb_per_h"] is None else f"{m['slope_mb_per_h']:+.3f}"
        warm = "n/a" if m["rss_after_warmup_mb"] is None else f"{m['rss_after_warmup_mb']:.1f}"
        cpu = "n/a" if cores.get(role) is None else f"{cores[role]:.3f}"
        print(f"{role:14s} {m['rss_first_mb']:9.1f} {warm:>10s} {m['rss_last_mb']:8.1f} "
              f"{m['rss_max_mb']:7.1f} {sl:>19s} {cpu:>11s}"
              + ("  (restarted)" if len(m["pids"]) > 1 else ""))
    five = [cores.get(s) for s in ("sensor_gw", "controller", "safety_walls", "robot_gw", "recorder")]
    if all(c is not None for c in five):
        print(f"the five services: {sum(c for c in five if c is not None):.3f} cores after warm-up")
    print("problems:" if r["problems"] else "problems: none")
    for p in r["problems"]:
        print(f"  - {p}")
    g = r["goals"]
    mem = "met" if g["memory_under_1_mb_per_h"] else f"MISSED {g['over']}"
    print(f"goals: memory < {GOAL_MB_PER_H} MB/h {mem}"
          f", 0 timeouts {'met' if g['zero_timeouts'] else 'MISSED'}"
          f", 0 problems {'met' if g['zero_problems'] else 'MISSED'}")


if __name__ == "__main__":
    sys.exit(main())
