"""``hrc up``: the whole cell on simulated hardware (or on a real robot and sensor), one command.

Starts an embedded Zenoh router, the hardware stand-ins (KUKA, ATI, operator) and the five
services as separate processes, restarts any that crash (with back-off), runs a scenario, stops
everything cleanly and prints a summary a person can read (and, with --summary, JSON).

What runs is decided in hrc/cell/plan.py, what the run's figures mean in hrc/cell/summary.py; this module
carries the plan out and watches the cell while it runs.

Ctrl-C (SIGINT) and SIGTERM stop the cell the same way the end of the scenario does: every process
is stopped in order, and the summary of what ran is printed (and written with --summary). A
second signal while stopping is ignored: the stop is already under way.

Exit codes: 0 the run ended with robot cycles and no RSI timeout; 1 it ended without cycles or
with an RSI timeout; 2 refused to start (arguments, certificates, or a service refused its
config: its message is shown, it is not restarted); 3 the services did not all come alive within
READY_TIMEOUT_S; 130 / 143 stopped by SIGINT / SIGTERM (128 + the signal), summary written.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import yaml
import zenoh

from common.bus import open_when_ready, query_health, zenoh_config
from common.messages import DEFAULT_CELL, SERVICES, Health, Keys
from common.procs import child_env, source_root
from core.params import MODEL_NAMES
from core.vectors import AXES
from hrc import argcheck, findcell, zenohcfg
from hrc.cell import identify, motion_metrics, plan, progress
from hrc.cell.cellwatch import CellWatch
from hrc.cell.summary import RunFacts, build_summary, fault_effect, print_summary
from hrc.cell.supervise import Managed
from hrc.tools import param
from recording import salvage_unfinished
from sim import cell as simcell

READY_TIMEOUT_S = 30.0
ROUTER_WAIT_S = 10.0
POLL_S = 0.05  # the run loop's period: restarts, drills, the end of the scenario
SETTLE_S = 0.5  # before RSI_ON: let the wrench stream settle into the controller and supervisor
DRILL_TIMEOUT_S = 10.0
SIM_REPORT_WAIT_S = 5.0  # after asking the stand-ins to end the robot's run: at most this for its report
EXIT_OK, EXIT_FAILED, EXIT_REFUSED, EXIT_NOT_ALIVE = 0, 1, 2, 3
EXIT_SIGNAL_BASE = 128  # stopped by signal N: exit 128 + N, as a shell reports it
ARM_STIFFNESS = argcheck.number(0.0, 1e5, "N/m", lo_open=True)  # relaxed ~100-300, braced ~1000-2000


def cell_name(text: str) -> str:
    """A cell name: one Zenoh key chunk (no '/', no wildcard or '$', not empty), as Keys wants it."""
    try:
        Keys(text)
    except ValueError:
        want = "want one key chunk without '/', '*', '$', '?', '#'"
        raise argparse.ArgumentTypeError(f"{want}, got {text!r}") from None
    return text


class Cell:
    """The running cell: its processes, hrc up's own session and view, and what happened."""

    def __init__(self, p: plan.Plan, env: dict[str, str], say: Callable[..., None],
                 args: argparse.Namespace | None = None) -> None:
        self.plan = p
        self.args = args  # for what hrc up shows besides its lines (progress, Foxglove live view)
        self.extras: progress.RunExtras | None = None
        self.say = say
        self.procs = {s.name: Managed(s.name, s.argv, p.logs, env, restart=s.restart) for s in p.procs}
        self.events: list[str] = []
        self.drills: list[dict] = []
        self.kill_log: list[tuple[float, str]] = []  # (unix time, service)
        self.log_errors: dict[str, str] = {}  # service -> the last error line of its log (no health)
        self.session: zenoh.Session | None = None
        self.watch: CellWatch | None = None
        self.identify: identify.IdentifyWatch | None = None  # --scenario identify: the controller's report
        self.params: param.ChangeWatch | None = None  # hrc param set during the run
        self.health: dict[str, Health] = {}
        self.baseline: dict[str, Health] = {}  # the answers at RSI_ON: counters before the run
        self.t_unix_start = time.time()
        self.seen: dict = {"wall": {"wall_events": [], "latches": 0}, "alive_log": [], "heartbeat_gaps": []}
        self._kills = list(p.drills.kills)
        self._ats = list(p.drills.ats)
        self.stop_request = threading.Event()  # set by SIGINT/SIGTERM (see on_signal)
        self.signal: int | None = None
        self.t_run: float | None = None  # monotonic time of RSI_ON
        self.t_run_unix: float | None = None  # and its unix time (drills are said relative to it)
        self.t_end = 0.0  # monotonic time the run loop ended
        self.t_health_unix: float | None = None  # when the last health answers were asked for

    def on_signal(self, signum: int, frame: object) -> None:
        """SIGINT/SIGTERM: ask the loops to end; the stop itself runs in the main flow."""
        if self.signal is None:
            self.signal = signum
            self.say(f"hrc up: {signal.Signals(signum).name}: stopping the cell")
        self.stop_request.set()

    def refusals(self) -> dict[str, str]:
        """Services that refused to start, with their own message."""
        return {n: p.refused for n, p in self.procs.items() if p.refused}

    def _ending(self) -> bool:
        """True when the run must end now: a signal, or a service that refused its config."""
        return self.stop_request.is_set() or bool(self.refusals())

    def start(self, own_zenoh: str) -> bool:
        """Start everything and wait until the five services are alive; False if they are not."""
        for name in plan.START_FIRST:
            if name in self.procs:
                self.procs[name].start()
        try:
            self.session = open_when_ready(zenoh_config(own_zenoh, [self.plan.endpoint], None, "client"),
                                           ROUTER_WAIT_S, self.stop_request)
        except zenoh.ZError as exc:
            self.say(f"hrc up: cannot open its own session to the router at {self.plan.endpoint} within "
                     f"{ROUTER_WAIT_S:.0f} s: {exc} (logs in {self.plan.logs})")
            return False
        if self.session is None:
            return False
        self.watch = CellWatch(self.session, Keys(self.plan.cell))
        self.params = param.ChangeWatch(self.session, Keys(self.plan.cell))
        if getattr(self.args, "scenario", "") == identify.SCENARIO:
            self.identify = identify.IdentifyWatch(self.session, Keys(self.plan.cell))
        for name in SERVICES:
            self.procs[name].start()
        self.say(f"hrc up: cell {self.plan.cell!r}, router {self.plan.endpoint}, run dir {self.plan.run_dir}")
        if self.args is not None:
            self.extras = progress.RunExtras(
                self.args, self.session, Keys(self.plan.cell), self.plan.endpoint, own_zenoh,
                self.plan.configs.get("cell"), self.say,  # the scene: the cell spec
                cycle_s=self.plan.spec.cycle.cycle_s, run_dir=self.plan.run_dir)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and not set(SERVICES) <= self.watch.alive and not self._ending():
            self.check(time.monotonic(), quiet=True)
            self.stop_request.wait(POLL_S)
        if self._ending():
            return False
        missing = sorted(set(SERVICES) - self.watch.alive)
        if missing:
            self.say(f"hrc up: services not alive after {READY_TIMEOUT_S:.0f} s: {', '.join(missing)} "
                     f"(logs in {self.plan.logs})")
            for name in missing:
                why = last_error_line(self.plan.logs / f"{name}.log")
                if why:
                    self.say(f"hrc up: {name}'s log says: {why}")
                    self.log_errors[name] = why
            return False
        return True

    def check(self, now: float, quiet: bool = False) -> None:
        """Restart what crashed (with back-off); note each event."""
        for p in self.procs.values():
            ev = p.check(now)
            if ev:
                self.events.append(ev)
                if not quiet or p.refused:
                    self.say(f"hrc up: {ev}")

    def drill_env(self) -> dict[str, str]:
        """A drill's environment: ours plus HRC_PID_<NAME> of every process running now (for a
        drill such as ``kill -STOP $HRC_PID_ROBOT_GW; sleep 0.008; kill -CONT $HRC_PID_ROBOT_GW``)."""
        env = dict(os.environ)
        for name, p in self.procs.items():
            if p.proc is not None and p.proc.poll() is None:
                env[f"HRC_PID_{name.upper()}"] = str(p.proc.pid)
        return env

    def run_drills(self, t_rel: float) -> None:
        """Carry out the fault drills that are due ``t_rel`` s after RSI_ON."""
        while self._ats and t_rel >= self._ats[0][0]:
            at, command = self._ats.pop(0)
            t_unix = time.time()
            try:
                done = subprocess.run(command, shell=True, capture_output=True, text=True,
                                      timeout=DRILL_TIMEOUT_S, env=self.drill_env())
                rc, err = done.returncode, done.stderr[-300:]
            except subprocess.TimeoutExpired:
                rc, err = None, f"still running after {DRILL_TIMEOUT_S:.0f} s: killed"
            self.drills.append({"at_s": at, "at_unix": round(t_unix, 4), "done_unix": round(time.time(), 4),
                                "command": command, "rc": rc, "stderr": err})
            self.say(f"hrc up: drill at {at:.2f} s: {command} (exit {rc})")
        while self._kills and t_rel >= self._kills[0][0]:
            _, victim = self._kills.pop(0)
            self.procs[victim].kill9()
            self.kill_log.append((time.time(), victim))
            self.say(f"hrc up: fault drill: kill -9 {victim} at {t_rel:.2f} s")

    def run_scenario(self) -> None:
        """RSI_ON, then watch until the scenario (or the duration) ends; then ask every health."""
        self.say("hrc up: all five services alive; starting the robot (RSI_ON)")
        t_settle = time.monotonic()
        assert self.session is not None
        self.baseline = query_health(self.session, Keys(self.plan.cell))
        if self.stop_request.wait(max(0.0, SETTLE_S - (time.monotonic() - t_settle))):
            return
        self.plan.go_file.touch()
        if self.extras is not None and self.args is not None:
            a = self.args
            self.extras.on_go(simcell.scenario(a.scenario, a.duration) if "sim" in self.procs else None)
        t_run = self.t_run = time.monotonic()
        self.t_run_unix = time.time()
        sim = self.procs.get("sim")
        while time.monotonic() - t_run < self.plan.limit_s and not self._ending():
            now = time.monotonic()
            self.run_drills(now - t_run)
            self.check(now)
            if sim is not None and (not sim.alive or self.plan.report_file.exists()):
                break  # the robot's run is over (the sensor stand-in streams on until finish())
            if self.identify is not None and self.identify.report is not None:
                break  # identified (or refused) and at rest: the run is done
            self.stop_request.wait(POLL_S)

    def finish(self) -> None:
        """End the robot's run (the stand-in writes its report) and ask every service's health while
        the sensor stand-in still streams (its stop is no silence of the cell's); then stop it."""
        self.t_end = time.monotonic()
        sim = self.procs.get("sim")
        if sim is not None and sim.alive and self.t_run is not None and not self.plan.report_file.exists():
            self.plan.go_file.unlink(missing_ok=True)  # the robot stand-in ends its run, writes its report
            deadline = time.monotonic() + SIM_REPORT_WAIT_S
            while sim.alive and not self.plan.report_file.exists() and time.monotonic() < deadline:
                time.sleep(POLL_S / 5)
        if self.session is not None:
            self.t_health_unix = time.time()
            self.health = query_health(self.session, Keys(self.plan.cell))
        if sim is not None and sim.alive:
            sim.stop()

    def stop(self) -> None:
        """Stop every process in plan.STOP_ORDER; hrc up's session goes before the router."""
        if self.extras is not None:  # the progress line and the live view go before the session
            self.extras.close()
            self.extras = None
        if self.watch is not None:
            with self.watch.lock:
                w = self.watch
                self.seen = {"wall": {"wall_events": list(w.wall_events), "latches": w.latches},
                             "alive_log": list(w.alive_log), "heartbeat_gaps": w.gaps()}
        for name in plan.STOP_ORDER:
            if name not in self.procs:
                continue
            if name == "router":
                self._close_session()
            self.procs[name].stop()
        self._close_session()

    def _close_session(self) -> None:
        if self.identify is not None:
            self.identify.close()
        if self.params is not None:
            self.params.close()
        if self.watch is not None:
            self.watch.close()
            self.watch = None
        if self.session is not None:
            self.session.close()
            self.session = None

    def proc_events(self) -> dict:
        """Restarts and crashes per process."""
        return {
            "events": self.events,
            "restarts": {n: p.restarts for n, p in self.procs.items() if p.restarts},
            "crashes": {n: [c for _, c in p.crashes] for n, p in self.procs.items() if p.crashes},
        }


def summary_refusal(args: argparse.Namespace) -> str | None:
    """Why --summary FILE could not be written at the end, or None: its directory must exist or lie
    inside the run directory (--out, created by hrc up), and be writable."""
    if not args.summary:
        return None
    target = Path(args.summary).resolve()
    if args.out and target.parent.is_relative_to(Path(args.out).resolve()) and not target.is_dir():
        return None  # the run directory is created (and checked by --out's own check)
    try:
        argcheck.writable_file(args.summary)
    except argparse.ArgumentTypeError as exc:
        return f"argument --summary: {exc}"
    return None


def write_configs(run_dir: Path, data: dict[str, dict]) -> dict[str, Path]:
    """Write each service's YAML into the run dir; returns service -> path."""
    out = {}
    for name, content in data.items():
        path = run_dir / f"{name}.yaml"
        path.write_text(yaml.safe_dump(content, sort_keys=False))
        out[name] = path
    return out


RUN_FILE = findcell.RUN_FILE  # in the run dir while and after it runs: who, its cell, endpoint, credentials
live_pid = findcell.live_pid
LEFTOVERS = ("go", "sim-report.json", "robot-trace.csv", "figure.png", RUN_FILE)
"""What a run leaves in its directory that would mislead the next one there (the go file starts the
robot stand-in at once); removed before a run reuses the directory. Recordings are kept (a run
takes only the files written since it started)."""


def clear_last_run(run_dir: Path) -> list[str]:
    """Remove what an earlier run left in ``run_dir`` (LEFTOVERS, its logs); the names removed."""
    gone = []
    for name in LEFTOVERS:
        f = run_dir / name
        if f.is_file():
            f.unlink()
            gone.append(name)
    logs = run_dir / "logs"
    old = sorted(logs.glob("*")) if logs.is_dir() else []
    for f in old:
        if f.is_file():
            f.unlink()
    if old:
        gone.append("logs/")
    return gone


def write_run_file(p: plan.Plan, own_zenoh: str) -> None:
    """run.json: what tools need to find this run's cell (hrc monitor --run DIR and the like)."""
    info = {"pid": os.getpid(), "cell": p.cell, "endpoint": p.endpoint, "zenoh": own_zenoh,
            "started_unix": round(time.time(), 3), "sim": p.sim}
    (p.run_dir / RUN_FILE).write_text(json.dumps(info, indent=2))


def prepare(args: argparse.Namespace) -> tuple[Path, dict[str, Path], dict[str, Path]] | int:
    """The run dir, its Zenoh configs and the service configs; or an exit code if impossible."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or Path.cwd() / "out" / f"run-{stamp}").resolve()
    pid = live_pid(run_dir)
    if pid is not None:
        print(f"hrc up: error: argument --out: {run_dir} is the run directory of an hrc up still running "
              f"(pid {pid}); give another --out", file=sys.stderr)
        return EXIT_REFUSED
    gone = clear_last_run(run_dir) if run_dir.is_dir() else []
    if gone and not args.quiet:
        print(f"hrc up: {run_dir} held an earlier run: removed its {', '.join(gone)} first "
              "(its recordings are kept; this run's are the files written from now on)")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "logs").mkdir(exist_ok=True)
    if args.zenoh_dir:  # an installation's own configs and certificates (deploy/zenoh/ as mounted)
        zdir = Path(args.zenoh_dir)
        zconf = {i: zdir / f"{i}.json5" for i in zenohcfg.IDENTITIES}
    else:  # development certificates and the same access control, generated for this run
        try:
            zconf = zenohcfg.prepare_run(run_dir)
        except (RuntimeError, OSError) as exc:
            print(f"hrc up: cannot make this run's development certificates: {exc} "
                  "(needs bash and openssl; or give an installation's configs with --zenoh-dir)",
                  file=sys.stderr)
            return EXIT_REFUSED
    configs = write_configs(run_dir, plan.sim_config_data(run_dir, args.model, args.cell)) \
        if args.config_dir is None else {s: Path(args.config_dir) / f"{s}.yaml" for s in (*SERVICES, "cell")}
    return run_dir, zconf, configs


def run(args: argparse.Namespace) -> int:
    """Bring the cell up, run the scenario, bring it down, summarise."""
    early: list[int] = []  # a signal before the cell exists: do not start it at all
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: early.append(signum))
    refusal = plan.real_cell_refusal(args) or identify.refusal(args)
    if refusal:
        print(f"hrc up: {refusal}", file=sys.stderr)
        return EXIT_REFUSED
    refusal = plan.drill_refusal(args) or summary_refusal(args)
    if refusal:
        print(f"hrc up: error: {refusal}", file=sys.stderr)
        return EXIT_REFUSED
    prepared = prepare(args)
    if isinstance(prepared, int):
        return prepared
    run_dir, zconf, configs = prepared
    own_zenoh = str(args.zenoh or zconf[zenohcfg.MONITOR])
    p = plan.make_plan(args, run_dir, zconf, plan.pick_ports(), configs)
    write_run_file(p, own_zenoh)  # for every tool's --run DIR (hrc monitor, topic, foxglove, param)
    say = print if not args.quiet else (lambda *a, **k: None)
    cell = Cell(p, child_env(source_root(), die_with_parent=True), say, args)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, cell.on_signal)
    if early:
        return EXIT_SIGNAL_BASE + early[0]
    t_start = time.monotonic()
    alive = False
    try:
        alive = cell.start(own_zenoh)
        if alive:
            cell.run_scenario()
        cell.finish()
    finally:
        cell.stop()
    for name, message in cell.refusals().items():
        print(f"hrc up: {name} refused to start: {message}", file=sys.stderr)
    summary = summarise(cell, time.monotonic() - t_start)
    summary["parameter_changes"] = list(cell.params.changes) if cell.params is not None else []
    if args.scenario == identify.SCENARIO:
        identified(cell, summary, args)
    if summary.get("recording") and not args.no_plot:
        draw_plot(summary, args)
    if args.summary:
        try:
            Path(args.summary).write_text(json.dumps(summary, indent=2))
        except OSError as exc:  # a full disk must not cost the printed summary too
            summary["problems"].append(f"the summary could not be written to {args.summary}: "
                                       f"{exc.strerror or exc}")
    if not args.quiet:
        print_summary(summary)
    code = exit_code(cell, alive, summary)
    if code == EXIT_OK and args.scenario == identify.SCENARIO and not summary.get("payload_identified"):
        return EXIT_FAILED  # refused: the reason is in the summary, nothing was written
    return code


def identified(cell: Cell, summary: dict, args: argparse.Namespace) -> None:
    """The identify scenario's summary block, and the payload written where asked (only if identified)."""
    report = cell.identify.report if cell.identify is not None else None
    trace = motion_metrics.read_trace(cell.plan.trace_file)
    robot = {}
    if cell.plan.report_file.exists():
        robot = json.loads(cell.plan.report_file.read_text()).get("kuka", {})
    summary.update(identify.summary_block(report, trace, cell.plan.spec, robot))
    info = summary["identification"]
    if not info["ok"]:
        summary["problems"].append(f"payload identification refused: {info['reason']}")
        summary["problems_by_kind"].setdefault("identification", []).append(info["reason"])
    elif args.write_payload and report is not None:
        gravity = cell.plan.spec.payload.gravity if cell.plan.spec.payload else (0.0, 0.0, -9.80665)
        try:
            identify.write_payload(Path(args.write_payload), report, gravity)
            summary["payload_written"] = str(Path(args.write_payload).resolve())
        except (identify.ConfigError, OSError) as exc:
            summary["problems"].append(f"the payload could not be written to {args.write_payload}: {exc}")


def exit_code(cell: Cell, alive: bool, summary: dict) -> int:
    """The documented exit code of a run (see the module's docstring)."""
    if cell.refusals():
        return EXIT_REFUSED
    if cell.signal is not None:
        return EXIT_SIGNAL_BASE + cell.signal
    if not alive:
        return EXIT_NOT_ALIVE
    # on real hardware nothing here sees the robot's RSI timeout (rsi_timeouts is None): robot_gw's
    # own cycle count decides
    if cell.plan.sim and summary["rsi_timeouts"] is None:
        return EXIT_FAILED  # the robot stand-in wrote no report: nothing says the run was good
    if "rsi_stopped" in summary["problems_by_kind"]:
        return EXIT_FAILED  # a real robot that stopped before the end of the run
    return EXIT_OK if not summary["rsi_timeouts"] and summary["cycles"] > 0 else EXIT_FAILED


def summarise(cell: Cell, elapsed: float) -> dict:
    """Gather the run's facts (report, health, hrc up's view, traces) and build the summary."""
    p = cell.plan
    sim_report = json.loads(p.report_file.read_text()) if p.report_file.exists() else {}
    chosen = getattr(cell.args, "recordings", None)
    rec_dir = Path(chosen).resolve() if chosen else recorder_dir(p.configs.get("recorder"))
    ev = cell.proc_events()
    gw = cell.health.get("robot_gw")
    extra: dict = {}  # fresh_ratio, stalls, commanded acceleration, braking (hrc/cell/motion_metrics.py)
    motion_metrics.add_to_summary(extra, p.run_dir, dict(gw.counters) if gw else {}, sim_report,
                                  ts=p.spec.cycle.cycle_s)
    motion = extra.pop("motion", {})
    facts = RunFacts(
        sim=p.sim, sim_report=sim_report, health=cell.health, baseline=cell.baseline,
        restarts=ev["restarts"], crashes=ev["crashes"], events=ev["events"],
        killed=[name for _, name in cell.kill_log], heartbeat_gaps=cell.seen["heartbeat_gaps"],
        refusals=cell.refusals(), recordings=[str(f) for f in recordings_since(rec_dir, cell.t_unix_start)],
        run_dir=str(p.run_dir), wall_s=elapsed,
        stopped_by=signal.Signals(cell.signal).name if cell.signal is not None else None,
        phase="running" if cell.t_run is not None else "starting",
        ran_s=None if cell.t_run is None else cell.t_end - cell.t_run, extra=extra,
        log_errors={**cell.log_errors, **{s: e for s in SERVICES if s not in cell.health
                                          and (e := last_error_line(p.logs / f"{s}.log"))}},
    )
    summary = build_summary(facts, latches=cell.seen["wall"]["latches"])
    summary["motion"] = {**summary.get("motion", {}), **motion}
    summary.update(cell.seen["wall"])
    summary["recorder_dir"] = str(rec_dir)
    summary["salvaged"] = salvage_unfinished(rec_dir, since_unix=cell.t_unix_start, elsewhere=p.run_dir)
    for entry in summary["salvaged"]:
        if "error" in entry:
            text = (f"recording {entry['file']} could not be salvaged: {entry['error']} (the file is kept: "
                    "python -m services.recorder salvage FILE --out ELSEWHERE)")
            summary["problems"].append(text)
            summary["problems_by_kind"].setdefault("recording", []).append(text)
    summary["drills"] = cell.drills
    summary["health_at_unix"] = None if cell.t_health_unix is None else round(cell.t_health_unix, 4)
    summary["heartbeat_gaps"] = cell.seen["heartbeat_gaps"]
    sensor_faults = sim_report.get("sensor_faults", [])
    if sensor_faults:  # the stand-in sensor's own faults: how the robot braked after each
        trace = simcell.read_trace(p.trace_file) if p.trace_file.exists() else None
        summary["sensor_faults"] = [
            {**f, "braking": motion_metrics.braking_after(trace, f["at_unix"], p.spec.cycle.cycle_s,
                                                          p.spec.limits.a_max)} for f in sensor_faults]
    if cell.kill_log:
        trace = simcell.read_trace(p.trace_file) if p.trace_file.exists() else None
        alive_log = cell.seen["alive_log"]
        summary["faults"] = [fault_effect(t, name, trace, alive_log) for t, name in cell.kill_log]
        for f, (t, _) in zip(summary["faults"], cell.kill_log, strict=True):  # braking, not a zero step
            f["braking"] = motion_metrics.braking_after(trace, t, p.spec.cycle.cycle_s, p.spec.limits.a_max)
            f["at_s"] = None if cell.t_run_unix is None else round(t - cell.t_run_unix, 3)
            if f["back_after_s"] is None:  # the drill's crash is expected; not coming back is not
                text = f"{f['service']} did not come back after the kill -9 drill"
                summary["problems"].append(text)
                summary["problems_by_kind"].setdefault("drill", []).append(text)
    return summary


ANSI = re.compile(r"\x1b\[[0-9;]*m")


def last_error_line(log: Path) -> str:
    """The last error a service's log holds: its own structured error line, else Zenoh's ERROR line
    (a refused handshake says so there), shortened; '' when there is none or no log."""
    try:
        lines = log.read_text(errors="replace").splitlines()[-400:]
    except OSError:
        return ""
    zenoh_line = ""
    for line in reversed(lines):
        text = ANSI.sub("", line).strip()
        if text.startswith("{") and '"level": "error"' in text:
            try:
                rec = json.loads(text)
            except ValueError:
                continue
            return f"{rec.get('event', '')}: {rec.get('detail') or rec.get('error') or ''}"[:400]
        if not zenoh_line and " ERROR " in text:
            zenoh_line = "Zenoh: " + text[text.index(" ERROR ") + 7:][:200]
    return zenoh_line


def recorder_dir(config: Path | None) -> Path:
    """Where the recorder writes: its config's output_dir, relative to the working directory it
    shares with hrc up (the default when the config cannot be read: the recorder refuses it anyway)."""
    from common.config import ConfigError, load
    from services.recorder.config import RecorderConfig

    try:
        out = load(config, RecorderConfig).output_dir
    except (ConfigError, OSError, ValueError):
        out = RecorderConfig().output_dir
    return Path(out).resolve()


def recordings_since(rec_dir: Path, t_unix: float) -> list[Path]:
    """This run's recordings: MCAP files in ``rec_dir`` written since ``t_unix``, oldest first."""
    if not rec_dir.is_dir():
        return []
    files = [f for f in rec_dir.glob("*.mcap") if not f.name.endswith(".salvaged.mcap")
             and f.stat().st_mtime >= t_unix]
    return sorted(files, key=lambda f: (f.stat().st_mtime, f.name))


PLOT_AXES = {"tilt": ("rx", "rz")}  # the axes a scenario moves (tilt turns the part about x and z); else x


def draw_plot(summary: dict, args: argparse.Namespace) -> None:
    """The recording's figure beside the summary; a failure is a problem, not a crash."""
    try:
        from hrc.tools.plot import draw, read_recording

        pngs = []
        for i, axis in enumerate(PLOT_AXES.get(args.scenario, ("x",))):
            png = Path(summary["run_dir"]) / ("figure.png" if i == 0 else f"figure-{axis}.png")
            title = f"hrc up: {args.scenario}, {args.model} model, axis {axis}"
            k = AXES.index(axis)
            draw(read_recording(Path(summary["recording"]), k), k, png, title)
            pngs.append(str(png))
        summary["plot"], summary["plots"] = pngs[0], pngs
    except Exception as exc:
        summary["problems"].append(f"plot failed: {exc}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc up`` to the umbrella command."""
    p = sub.add_parser("up", help="run the whole cell (simulated hardware by default)", description=__doc__)
    p.add_argument("--scenario", default="default", choices=simcell.SCENARIOS,
                   help="operator scenario (default: push, drag, release, reverse, wall approach)")
    p.add_argument("--model", default="proposed", choices=MODEL_NAMES)
    p.add_argument("--arm-stiffness", type=ARM_STIFFNESS, default=None, metavar="N_PER_M",
                   help="operator: a closed-loop arm of this stiffness dragging 0.2 m and back (no script)")
    p.add_argument("--duration", type=argcheck.positive_seconds, default=None,
                   help="seconds to run (default: the scenario's length)")
    p.add_argument("--summary", metavar="FILE", help="also write the summary as JSON here")
    p.add_argument("--out", metavar="DIR", type=argcheck.usable_dir,
                   help="run directory (default: ./out/run-<time>); an earlier run's go file, report, "
                        "trace and logs there are removed first; refused while another hrc up runs in it")
    p.add_argument("--cell", default=DEFAULT_CELL, type=cell_name)
    p.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer",
                   help="services as Zenoh peers (direct links, the default) or clients of the router")
    p.add_argument("--router", metavar="ENDPOINT", type=argcheck.endpoint,
                   help="use this Zenoh router instead of an embedded one")
    p.add_argument("--zenoh-dir", metavar="DIR", type=argcheck.existing_dir,
                   help="Zenoh configs <identity>.json5 of an installation (e.g. deploy/zenoh as mounted, "
                        "with its certificates); default: development certificates and configs for this run")
    p.add_argument("--zenoh", metavar="FILE", type=argcheck.existing_file,
                   help="Zenoh config of hrc up's own read-only session (default: the monitor's)")
    p.add_argument("--config-dir", metavar="DIR", type=argcheck.existing_dir,
                   help="service configs <service>.yaml (default: the simulated cell's)")
    p.add_argument("--rsi-bind", metavar="HOST:PORT",
                   help="real robot: robot_gw's RSI address (no stand-ins)")
    p.add_argument("--sensor", metavar="HOST", help="real sensor: the ATI's address (no stand-ins)")
    p.add_argument("--no-plot", action="store_true", help="skip the plot of the recording")
    p.add_argument("--recordings", metavar="DIR", type=argcheck.usable_dir,
                   help="where the recorder writes its MCAP files (default: <run dir>/recordings)")
    p.add_argument("--at", action="append", default=[], type=plan.parse_at, metavar="SECONDS=COMMAND",
                   help="fault drill: run a shell COMMAND that many seconds after RSI_ON (repeatable), "
                        "e.g. to cut a network link")
    p.add_argument("--netns", action="append", default=[], type=plan.parse_netns,
                   metavar="SERVICE=NETNS@ENDPOINT",
                   help="run SERVICE in network namespace NETNS (another host), connecting to the "
                        "router at ENDPOINT")
    p.add_argument("--sensor-fault", action="append", default=[], type=plan.parse_sensor_fault,
                   metavar="KIND@SECONDS[:DURATION]",
                   help="fault drill of the stand-in sensor that many seconds after RSI_ON: stuck (its "
                        "values freeze), spike (one sample reads 1030 N more), silent (it sends nothing); "
                        "DURATION in s (repeatable)")
    p.add_argument("--wrap", action="append", default=[], type=plan.parse_wrap, metavar="SERVICE=COMMAND",
                   help="run SERVICE under a wrapper that execs it (env VAR=..., taskset, faketime, "
                        "strace), e.g. to give one service a stepped clock")
    p.add_argument("--router-listen", action="append", default=[], metavar="ENDPOINT", type=argcheck.endpoint,
                   help="extra listen endpoint of the embedded router (for other hosts)")
    p.add_argument("--kill", action="append", default=[], type=plan.parse_kill, metavar="SERVICE@SECONDS",
                   help="fault drill: kill -9 SERVICE that many seconds after RSI_ON (repeatable); "
                        "it is restarted with back-off like any crash")
    identify.add_arguments(p)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--foxglove", type=argcheck.port, metavar="PORT",
                   help="serve the run live to Foxglove on ws://127.0.0.1:PORT (read-only; docs/FOXGLOVE.md)")
    p.set_defaults(func=run)

