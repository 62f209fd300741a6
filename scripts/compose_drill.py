"""The compose deployment, run for real: the part of scripts/compose-check.sh that drives the cell.

Run by compose-check.sh once the engine runs, the image is built, the certificates are made and the
host-side monitor config is written (all paths given on the command line); run with the project's
own venv, as a person on the host would. It brings up deploy/docker-compose.yml with the sim
profile, watches the cell from outside the containers with ``hrc monitor --json`` (robot/state
rate, the robot's motion, braking), kills each service's main process once with SIGKILL from the
host (as a crash would: ``docker kill`` counts as a manual stop, after which Docker does not
restart), checks that the restart policy brings it back healthy, that the robot braked meanwhile
and moves again afterwards; then runs the safety host's file as its own compose project and the
monitor host's file against the cell; brings everything down and keeps the recordings.

DIR/compose-check.json says only what was measured; the exit code is 0 only if every goal was met,
else 1 with each reason on stderr (2: bad command line).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from common.procs import cpu_totals

SERVICES = ("sensor_gw", "controller", "safety_walls", "recorder", "robot_gw")  # the kill order
HEALTHY_WITHIN_S = 30.0  # the goal: healthy again this soon after the SIGKILL
STARTUP_TIMEOUT_S = 120.0  # every service healthy after `up`
MIN_STATE_HZ = 240.0  # robot/state seen from outside, over RATE_WINDOW_S
RATE_WINDOW_S = 20.0
# The rate is judged once the cell has run this long after its first motion: in the first seconds the
# seven containers and the monitor start on 2 cores (Python imports, TLS, history queries), and the
# monitor outside saw 227-233 Hz there while the robot sent 250, then 245-250 (2026-12-22). That
# span is measured and reported too (robot_state_hz_settling), not judged.
SETTLE_S = 15.0
MOVING_MPS = 0.02  # the robot is moving (speed over 0.1 s, robot/state)
AT_REST_MPS = 0.005  # ... and at rest
WAIT_MOVING_S = 20.0  # how long to wait for motion before a kill, and after a restart
BRAKE_WINDOW_S = 1.0  # the robot must be at rest this soon after the kill
BRAKING_SHARE = 0.5  # a stop by the cell: this share of robot states braking, or of snapshots holding
MONITOR_INTERVAL_S = 0.25
CONTAINER = "{project}-{service}-1"


class Failure(Exception):
    """A goal not met, or a step that could not be done: the message says which and why."""


def log(msg: str) -> None:
    print(f"compose-check: {msg}", file=sys.stderr, flush=True)


def run(cmd: list[str], *, check: bool = True, timeout: float = 300.0, env: dict | None = None,
        capture: bool = True) -> subprocess.CompletedProcess:
    """One command; a Failure naming it and its last output if it fails and ``check``."""
    try:
        res = subprocess.run(cmd, capture_output=capture, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        raise Failure(f"`{' '.join(cmd)}` did not finish within {timeout:.0f} s") from None
    if check and res.returncode != 0:
        tail = ((res.stderr or "") + (res.stdout or "")).strip().splitlines()[-8:]
        raise Failure(f"`{' '.join(cmd)}` failed (exit {res.returncode}): " + " | ".join(tail))
    return res


def inspect(container: str) -> dict:
    """docker inspect of one container ({} if it does not exist)."""
    res = run(["docker", "inspect", container], check=False)
    if res.returncode != 0:
        return {}
    return json.loads(res.stdout)[0]


def health_of(info: dict) -> str:
    state = info.get("State", {})
    if not state:
        return "missing"
    if state.get("Health"):
        return state["Health"]["Status"]
    return state.get("Status", "?")


class Monitor:
    """``hrc monitor --json`` from the host, one snapshot per line, kept with the time it came."""

    def __init__(self, argv: list[str], out: Path) -> None:
        self.snaps: list[dict] = []
        self.lock = threading.Lock()
        self.file = out.open("w")
        # At SCHED_FIFO only with the router at SCHED_FIFO above it (--monitor-fifo): a monitor at
        # SCHED_FIFO behind a router at normal priority took the router's CPU on a 2-core host.
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.file.write(line)
            try:
                snap = json.loads(line)
            except json.JSONDecodeError:
                continue
            with self.lock:
                self.snaps.append(snap)

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line.rstrip())

    def latest(self) -> dict:
        with self.lock:
            return self.snaps[-1] if self.snaps else {}

    def between(self, t0: float, t1: float) -> list[dict]:
        with self.lock:
            return [s for s in self.snaps if t0 <= s["t_unix"] <= t1]

    def wait_for(self, pred, timeout: float, what: str) -> dict:
        """The first snapshot after this call for which ``pred`` holds, within ``timeout`` s."""
        end = time.time() + timeout
        with self.lock:
            seen = len(self.snaps)
        while time.time() < end:
            if self.proc.poll() is not None:
                raise Failure(f"hrc monitor exited ({self.proc.returncode}): {' | '.join(self.stderr[-3:])}")
            with self.lock:
                fresh = self.snaps[seen:]
                seen = len(self.snaps)
            for s in fresh:
                if pred(s):
                    return s
            time.sleep(MONITOR_INTERVAL_S / 2)
        raise Failure(f"{what}: not seen within {timeout:.0f} s")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.file.close()


def speed(s: dict) -> float:
    return s.get("robot", {}).get("speed_mps") or 0.0


def state_time(s: dict) -> float:
    """When the newest robot state of a snapshot arrived (the snapshot's time less its age): a
    monitor that fell behind on a loaded host still dates the motion right."""
    return s["t_unix"] - (s.get("robot", {}).get("age_s") or 0.0)


def state_hz(a: dict, b: dict) -> float:
    """robot/state arrivals a second at the monitor between two of its snapshots."""
    return (b["robot"]["states"] - a["robot"]["states"]) / (b["t_unix"] - a["t_unix"])


def host_loop_s(n: int = 1_000_000) -> float:
    """Seconds for a fixed Python loop, best of three: how fast Python runs on this host right now,
    the running cell's load included (here 0.037 s idle, 0.069-0.078 s beside the cell; this
    machine also has slow phases where the same loop takes 2.5x longer with nothing else running)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        x = 0
        for i in range(n):
            x += i
        best = min(best, time.perf_counter() - t0)
    return best


def rate_failure(hz: float, robot_hz: float, host: dict) -> str:
    """The reason a too-low robot/state rate fails the drill, with what tells a reader whose it was:
    the robot's own cycle rate by its IPOC (under 240 too: the stand-in itself fell behind; 250: the
    states were lost on their way out) and the host's steal share and loop time in the window."""
    return (f"robot/state at {hz:.1f} Hz from outside, below {MIN_STATE_HZ:.0f} Hz (the robot's own cycles "
            f"{robot_hz:.1f} Hz by its IPOC; host steal {host['steal_share']:.1%}, a fixed Python loop "
            f"{host['loop_s_before']:.3f} s before and {host['loop_s_after']:.3f} s after)")


def moving(s: dict) -> bool:
    r = s.get("robot", {})
    return speed(s) > MOVING_MPS and r.get("age_s", 99) < 0.5


class Drill:
    def __init__(self, args: argparse.Namespace) -> None:
        self.a = args
        self.out: Path = args.out
        self.compose = ["docker", "compose", "-p", args.project, *files(args.file),
                        "--env-file", args.env_file, "--profile", "sim"]
        self.env = {**os.environ, "HRC_PKI_DIR": str(args.pki), "HRC_IMAGE": args.image,
                    "HRC_ZENOH_DIR": str(args.zenoh_dir), "HRC_CONFIG_DIR": str(args.config_dir)}
        self.result: dict = {"healthy": {}, "robot_state_hz": None, "restarts": {}, "layouts": {},
                             "recordings": [], "scheduling": {}, "failures": []}
        self.monitor: Monitor | None = None

    def dc(self, *args: str, check: bool = True, timeout: float = 300.0, env: dict | None = None):
        return run([*self.compose, *args], check=check, timeout=timeout, env=env or self.env)

    def container(self, service: str) -> str:
        return CONTAINER.format(project=self.a.project, service=service)

    def fail(self, reason: str) -> None:
        log(f"FAILED: {reason}")
        self.result["failures"].append(reason)

    # -- steps -------------------------------------------------------------------------------
    def up(self) -> None:
        t0 = time.time()
        self.dc("up", "-d", timeout=STARTUP_TIMEOUT_S)
        waiting = {*SERVICES, "router", "sim"}
        end = t0 + STARTUP_TIMEOUT_S
        while waiting and time.time() < end:
            for svc in sorted(waiting):
                if health_of(inspect(self.container(svc))) == "healthy":
                    waiting.discard(svc)
                    if svc in SERVICES:
                        self.result["healthy"][svc] = True
            time.sleep(0.5)
        for svc in sorted(waiting):
            if svc in SERVICES:
                self.result["healthy"][svc] = False
            self.fail(f"{svc} not healthy within {STARTUP_TIMEOUT_S:.0f} s of `up` "
                      f"(status {health_of(inspect(self.container(svc)))})")
        if waiting:
            raise Failure("the cell did not come up")
        self.result["up_healthy_s"] = round(time.time() - t0, 1)
        log(f"every service healthy {self.result['up_healthy_s']} s after `up`")

    def start_monitor(self) -> None:
        argv = [self.a.hrc, "monitor", "--cell", self.a.cell, "--zenoh", str(self.a.monitor_zenoh),
                "--mode", "client", "--connect", self.a.connect,
                "--json", "--interval", str(MONITOR_INTERVAL_S)]
        if self.a.monitor_fifo:  # below the router (20) and the cycle (30-40), above normal priority
            argv = ["chrt", "--fifo", str(self.a.monitor_fifo), *argv]
        self.result["monitor_scheduling"] = (f"SCHED_FIFO {self.a.monitor_fifo}" if self.a.monitor_fifo
                                             else "SCHED_OTHER")
        self.monitor = Monitor(argv, self.out / "monitor.jsonl")
        self.monitor.wait_for(lambda s: s.get("robot", {}).get("states", 0) > 0, 30,
                              "robot/state at the monitor")

    def rate(self) -> None:
        m = self.monitor
        assert m is not None
        first = m.wait_for(moving, WAIT_MOVING_S, f"the robot moving (> {MOVING_MPS} m/s) after RSI_ON")
        time.sleep(SETTLE_S)
        a = m.latest()
        self.result["robot_state_settle_s"] = SETTLE_S
        self.result["robot_state_hz_settling"] = round(state_hz(first, a), 1)
        # the host meanwhile: steal (the hypervisor ran someone else on this VM's CPUs) is one reason
        # a cell falls behind that is not its own
        host = {"loop_s_before": round(host_loop_s(), 4)}
        _, all0, steal0 = cpu_totals()
        time.sleep(RATE_WINDOW_S)
        b = m.latest()
        _, all1, steal1 = cpu_totals()
        host["steal_share"] = round((steal1 - steal0) / max(all1 - all0, 1), 4)
        host["loop_s_after"] = round(host_loop_s(), 4)
        self.result["host_in_rate_window"] = host
        states = b["robot"]["states"] - a["robot"]["states"]
        hz = state_hz(a, b)
        self.result["robot_state_hz"] = round(hz, 1)
        # what the robot sent meanwhile, by its own clock (IPOC, ipoc_per_cycle of the cell spec)
        cycles = (b["robot"]["ipoc"] - a["robot"]["ipoc"]) / self.a.ipoc_per_cycle
        self.result["robot_cycles_in_window"] = round(cycles)
        window_s = b["t_unix"] - a["t_unix"]
        robot_hz = cycles / window_s
        self.result["robot_cycle_hz"] = round(robot_hz, 1)
        self.result["robot_states_in_window"] = states
        window = m.between(a["t_unix"], b["t_unix"])
        self.result["robot_state_window_s"] = round(window_s, 2)
        self.result["peak_speed_mps"] = round(max(speed(s) for s in window), 4)
        brakes = b["robot"]["braking_states"] - a["robot"]["braking_states"]
        self.result["braking_share_undisturbed"] = round(brakes / states, 4) if states else None
        for svc, h in b.get("health", {}).items():
            self.result["scheduling"][svc] = h.get("scheduling", "")
        log(f"robot/state {self.result['robot_state_hz_settling']:.1f} Hz from outside over the first "
            f"{SETTLE_S:.0f} s of motion (not judged), then {hz:.1f} Hz over {RATE_WINDOW_S:.0f} s "
            f"(the robot's own cycles {robot_hz:.1f} Hz), "
            f"peak speed {self.result['peak_speed_mps']} m/s, {brakes} of {states} states braking")
        if hz < MIN_STATE_HZ:
            self.fail(rate_failure(hz, robot_hz, host))

    def kill(self, service: str) -> None:
        m = self.monitor
        assert m is not None
        name = self.container(service)
        rec: dict = {}
        self.result["restarts"][service] = rec
        m.wait_for(moving, WAIT_MOVING_S, f"{service}: the robot moving before the kill")
        before = inspect(name)
        pid = before["State"]["Pid"]
        count = before["RestartCount"]
        start_snap = m.latest()
        t_kill = time.time()
        os.kill(pid, signal.SIGKILL)  # the container's main process, from the host: a crash
        log(f"{service}: SIGKILL to pid {pid} (robot at {speed(start_snap):.3f} m/s)")
        t_restarted = t_healthy = None
        while time.time() - t_kill < HEALTHY_WITHIN_S + 30:
            info = inspect(name)
            if info and info["RestartCount"] > count and t_restarted is None:
                t_restarted = time.time()
            if t_restarted is not None and health_of(info) == "healthy":
                t_healthy = time.time()
                break
            time.sleep(0.2)
        rec["restart_count"] = inspect(name).get("RestartCount", count) - count
        rec["restarted"] = t_restarted is not None
        rec["restarted_after_s"] = round(t_restarted - t_kill, 2) if t_restarted else None
        rec["healthy_again_s"] = round(t_healthy - t_kill, 2) if t_healthy else None
        if t_healthy is None:
            self.fail(f"{service}: not healthy again within {HEALTHY_WITHIN_S + 30:.0f} s of the SIGKILL "
                      f"(restarted: {t_restarted is not None})")
            return
        if t_healthy - t_kill > HEALTHY_WITHIN_S:
            self.fail(f"{service}: healthy again only after {t_healthy - t_kill:.1f} s "
                      f"(goal {HEALTHY_WITHIN_S:.0f} s)")
        checks = inspect(name).get("State", {}).get("Health", {}).get("Log", [])
        rec["health_checks"] = [[c["ExitCode"], c["Output"].strip()[:100]] for c in checks
                                if c.get("Start", "") >= before["State"].get("StartedAt", "")][-6:]
        self.braking(service, rec, t_kill, t_healthy)
        if service == "robot_gw":  # the robot stopped with RSITimeout: RSI_ON again, as a person would
            self.dc("start", "sim_start")
            rec["rsi_on_again"] = True
        t_ok = time.time()
        try:
            s = m.wait_for(moving, WAIT_MOVING_S, f"{service}: the robot moving again")
            rec["moved_again"] = True
            rec["moved_again_s"] = round(s["t_unix"] - t_ok, 2)
        except Failure as exc:
            rec["moved_again"] = False
            self.fail(str(exc))
        latched = (m.latest().get("safety") or {}).get("latched")
        if latched:
            self.fail(f"{service}: the supervisor latched after the restart: "
                      f"{m.latest()['safety']['reasons']}")
        log(f"{service}: {json.dumps(rec)}")

    def sim_log_since(self, t: float) -> str:
        """What the stand-ins' container logged since unix time ``t`` (stdout and stderr)."""
        res = run(["docker", "logs", "--since", str(int(t)), self.container("sim")], check=False)
        return res.stdout + res.stderr

    def braking(self, service: str, rec: dict, t_kill: float, t_healthy: float) -> None:
        """Did the robot brake to rest and hold still while the service was gone (from the kill
        until its liveliness token was back)? robot_gw: did the robot stop at all (RSITimeout)?"""
        m = self.monitor
        assert m is not None
        during = m.between(t_kill, t_healthy)
        gone = next((i for i, s in enumerate(during) if not s["alive"].get(service)), None)
        back = None if gone is None else next(
            (i for i, s in enumerate(during) if i > gone and s["alive"].get(service)), None)
        down = during[:back] if back is not None else during
        rec["down_s"] = round(down[-1]["t_unix"] - t_kill, 2) if down else None
        rec["braking_expected"] = service != "recorder"  # the recorder is not on the cycle's path
        if service == "robot_gw":
            # no replies: the robot itself stops (RSITimeout, as a KUKA does) and robot/state ends
            # until RSI_ON again, which comes only after t_healthy: judged over that whole span, since
            # a robot_gw back within 0.5 s (0.07-0.4 s seen) leaves `down` shorter than the test
            timeout = "RSITimeout" in self.sim_log_since(t_kill - 1)
            stopped = any(s["robot"].get("age_s", 0) > 0.5 for s in during)
            rec["braked"] = timeout and stopped
            rec["braked_how"] = (f"RSITimeout in the robot stand-in's log: {timeout}; robot/state "
                                 f"stopped at the monitor: {stopped} (no replies: the robot stops "
                                 "itself, as a KUKA does)")
        else:
            first, last = (down[0]["robot"], down[-1]["robot"]) if down else ({}, {})
            states = last.get("states", 0) - first.get("states", 0)
            brakes = last.get("braking_states", 0) - first.get("braking_states", 0)
            share = brakes / states if states else 0.0
            rest = next((i for i, s in enumerate(down) if speed(s) < AT_REST_MPS
                         and t_kill < state_time(s) <= t_kill + BRAKE_WINDOW_S), None)
            held = rest is not None and all(speed(s) < AT_REST_MPS for s in down[rest:])
            holding = sum(1 for s in down if not (s.get("safety") or {}).get("ok", True))
            cause = share >= BRAKING_SHARE or holding >= BRAKING_SHARE * len(down)
            rec["braking_share"] = round(share, 3)
            rec["at_rest_within_s"] = round(state_time(down[rest]) - t_kill, 2) if rest is not None else None
            rec["braked"] = bool(held and cause)
            rec["braked_how"] = (f"at rest {rec['at_rest_within_s']} s after the kill, held still while "
                                 f"it was down: {held}; {brakes} of {states} robot states braking, "
                                 f"supervisor holding in {holding} of {len(down)} snapshots")
        if rec["braked"] != rec["braking_expected"]:
            self.fail(f"{service}: braked {rec['braked']}, expected {rec['braking_expected']} "
                      f"({rec['braked_how']})")

    def safety_host(self) -> None:
        """Two hosts: safety_walls out of the cell's project, run from compose.safety-host.yml as
        its own project on the same engine (HRC_ROUTER_HOST and HRC_CELL_IP: this host)."""
        m = self.monitor
        assert m is not None
        rec: dict = {"file": "deploy/compose.safety-host.yml", "project": "hrc-safety"}
        self.result["layouts"]["safety_host"] = rec
        env = {**self.env, "HRC_ROUTER_HOST": "127.0.0.1", "HRC_CELL_IP": "127.0.0.1"}
        safety = ["docker", "compose", "-p", "hrc-safety", *files(self.a.safety_file),
                  "--env-file", self.a.env_file]
        t0 = time.time()
        self.dc("up", "-d", "--no-deps", "--scale", "safety_walls=0", "safety_walls")
        try:
            run([*safety, "up", "-d", "--wait"], env=env, timeout=120)
            rec["healthy_s"] = round(time.time() - t0, 1)
            try:
                m.wait_for(lambda s: s["alive"].get("safety_walls") and moving(s), WAIT_MOVING_S,
                           "safety host: supervisor alive and the robot moving")
                rec["moved"] = True
            except Failure as exc:
                rec["moved"] = False
                self.fail(str(exc))
            rec["healthy"] = health_of(inspect("hrc-safety-safety_walls-1")) == "healthy"
            rec["scheduling"] = m.latest().get("health", {}).get("safety_walls", {}).get("scheduling")
            if not rec["healthy"]:
                self.fail("safety host: its safety_walls is not healthy")
        finally:  # the second project never outlives its step, whatever failed
            run([*safety, "down"], env=env, timeout=60, check=False)
            self.dc("up", "-d", "--no-deps", "--scale", "safety_walls=1", "safety_walls")
        log(f"safety host: {json.dumps(rec)}")

    def monitor_host(self) -> None:
        """Three hosts: compose.monitor-host.yml's own monitor service (its image, its monitor-only
        mounts, its command) against the cell's router, with ``--once --json`` added to the
        command so that it ends by itself: its exit code is its verdict (0: all five alive and ok).

        Not the live form with a stop: in the live form, that container outlived `docker stop`'s
        grace (exit 137) in 5 of 6 runs here, its main thread found in a health query past the
        query's timeout (common.bus.query_health, under load); that is a finding, not this check."""
        rec: dict = {"file": "deploy/compose.monitor-host.yml", "project": "hrc-monitor"}
        self.result["layouts"]["monitor_host"] = rec
        env = {**self.env, "HRC_ROUTER_HOST": "127.0.0.1"}
        mon = ["docker", "compose", "-p", "hrc-monitor", "-f", self.a.monitor_file,
               "--env-file", self.a.env_file]
        config = json.loads(run([*mon, "config", "--format", "json"], env=env).stdout)
        command = [*config["services"]["monitor"]["command"], "--once", "--json", "--window", "3"]
        rec["command"] = " ".join(command)
        assert self.monitor is not None
        self.monitor.wait_for(lambda s: all(s["alive"].values()), 60,
                              "every service alive before the monitor host")
        res = run([*mon, "run", "--rm", "-T", "monitor", *command], env=env, check=False, timeout=180)
        rec["exit_code"] = res.returncode
        lines = [ln for ln in res.stderr.splitlines() if ln.startswith("hrc monitor:")]
        rec["verdict"] = lines[-1] if lines else ""
        try:
            snap = json.loads(res.stdout)
            rec["alive"] = snap["alive"]
            rec["robot_state_hz"] = snap["rates_hz"].get("robot/state")
        except (json.JSONDecodeError, KeyError):
            rec["output_tail"] = (res.stdout + res.stderr)[-600:]
        log(f"monitor host: {json.dumps(rec)}")
        if rec["exit_code"] != 0:
            self.fail(f"monitor host: its monitor exited {rec['exit_code']}: "
                      f"{rec['verdict'] or 'no verdict line'}")

    def down(self) -> None:
        """Stop (the recorder finishes its file on SIGTERM), copy the recordings out, remove all."""
        if self.monitor is not None:
            self.monitor.stop()
        self.dc("stop", "-t", "20", timeout=120, check=False)
        logs = self.out / "logs"
        logs.mkdir(exist_ok=True)
        text = self.dc("logs", "--no-color", "--timestamps", check=False, timeout=120)
        (logs / "compose.log").write_text(text.stdout + text.stderr)
        rec_dir = self.out / "recordings"
        rec_dir.mkdir(exist_ok=True)
        res = run(["docker", "cp", f"{self.container('recorder')}:/var/lib/hrc/recordings/.", str(rec_dir)],
                  check=False)
        if res.returncode != 0:
            self.fail(f"could not copy the recordings out: {res.stderr.strip()}")
        self.dc("down", "-v", "--remove-orphans", timeout=120, check=False)

    def recordings(self) -> None:
        """Every MCAP file read to its end by the mcap library; one cut short by the recorder's kill
        is salvaged (python -m services.recorder salvage) and the salvaged file read the same way."""
        files = sorted((self.out / "recordings").glob("*.mcap"))
        if not files:
            self.fail("no recording in the recorder's volume")
            return
        whole = 0
        for f in files:
            entry = {"file": str(f.relative_to(self.out)), "bytes": f.stat().st_size}
            entry.update(read_mcap(f))
            if not entry["read_to_end"]:
                salvaged = f.with_suffix(".salvaged.mcap")
                run([self.a.python, "-m", "services.recorder", "salvage", str(f), "--out", str(salvaged)],
                    check=False)
                if salvaged.exists():
                    got = read_mcap(salvaged)
                    entry["salvaged"] = {"file": str(salvaged.relative_to(self.out)), **got}
            else:
                whole += 1
            self.result["recordings"].append(entry)
        last = self.result["recordings"][-1]
        if not last["read_to_end"] or not last["messages"]:
            self.fail(f"the last recording {last['file']} does not read to its end: {last.get('error')}")
        for e in self.result["recordings"]:
            if not e["read_to_end"] and not e.get("salvaged", {}).get("read_to_end"):
                self.fail(f"{e['file']} neither reads to its end nor could be salvaged")


def files(paths: list[str]) -> list[str]:
    """-f FILE for each compose file."""
    return [arg for p in paths for arg in ("-f", p)]


def read_mcap(path: Path) -> dict:
    """Messages and channels of one MCAP file, read to its end (summary section included)."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            n = 0
            topics: set[str] = set()
            for _schema, channel, _message in reader.iter_messages():
                n += 1
                topics.add(channel.topic)
            summary = reader.get_summary()
        return {"read_to_end": summary is not None, "messages": n, "channels": len(topics),
                "robot_state": any(t.endswith("robot/state") for t in topics),
                **({} if summary is not None else {"error": "no summary section"})}
    except Exception as exc:  # the library's own errors for a cut file: the reason is the result
        return {"read_to_end": False, "messages": 0, "channels": 0, "error": f"{type(exc).__name__}: {exc}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/compose_drill.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--project", default="hrc-cell")
    ap.add_argument("--file", action="append", required=True, help="compose files of the cell, in order")
    ap.add_argument("--safety-file", action="append", required=True)
    ap.add_argument("--monitor-file", required=True)
    ap.add_argument("--env-file", required=True)
    ap.add_argument("--pki", type=Path, required=True)
    ap.add_argument("--zenoh-dir", type=Path, required=True, help="the Zenoh configs the containers mount")
    ap.add_argument("--config-dir", type=Path, required=True, help="the service configs the containers mount")
    ap.add_argument("--image", required=True)
    ap.add_argument("--monitor-zenoh", type=Path, required=True, help="host-side monitor config")
    ap.add_argument("--connect", default="tls/127.0.0.1:7447")
    ap.add_argument("--cell", default="cell1")
    ap.add_argument("--cell-spec", type=Path, default=Path("deploy/config/cell.yaml"),
                    help="the cell spec the containers mount (its cycle.ipoc_per_cycle)")
    ap.add_argument("--hrc", required=True, help="the venv's hrc command")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--monitor-fifo", type=int, default=0, metavar="PRIO",
                    help="run the watching hrc monitor at SCHED_FIFO PRIO (chrt; 0: normal priority); "
                         "only with the router at SCHED_FIFO above it (deploy/overrides/router-fifo.yml)")
    ap.add_argument("--skip-layouts", action="store_true", help="only the one-host cell")
    args = ap.parse_args(argv)
    from common.cell import load_cell

    args.ipoc_per_cycle = load_cell(args.cell_spec).cycle.ipoc_per_cycle
    args.out.mkdir(parents=True, exist_ok=True)
    drill = Drill(args)
    t0 = time.time()
    try:
        try:
            drill.up()
            drill.start_monitor()
            drill.rate()
            for svc in SERVICES:
                try:
                    drill.kill(svc)
                except Failure as exc:
                    drill.fail(str(exc))
            if not args.skip_layouts:
                for step in (drill.safety_host, drill.monitor_host):
                    try:
                        step()
                    except Failure as exc:
                        drill.fail(str(exc))
        finally:
            with contextlib.suppress(Failure):
                drill.down()
        drill.recordings()
    except Failure as exc:
        drill.fail(str(exc))
    for svc in SERVICES:
        drill.result["healthy"].setdefault(svc, False)
    drill.result["drill_s"] = round(time.time() - t0, 1)
    drill.result["ok"] = not drill.result["failures"]
    (args.out / "compose-check.json").write_text(json.dumps(drill.result, indent=2) + "\n")
    if drill.result["failures"]:
        log(f"{len(drill.result['failures'])} failure(s); see {args.out / 'compose-check.json'}")
        return 1
    log(f"all goals met in {drill.result['drill_s']} s; {args.out / 'compose-check.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
