"""The simulated hardware of one cell in one process: KUKA controller, ATI sensor and operator.

The robot stand-in owns the clock (4 ms RSI cycles); the sensor stand-in streams what a real
Axia80 would read at the robot's current pose: the load's weight plus the operator's scripted push
(force and torque), both in the sensor frame. The physics is the stand-in's own (sim/physics.py),
never the controller's core.frames / core.payload, so a wrong convention there shows up as motion.
``python -m sim.cell`` runs a scenario and writes a JSON report (cycles, late replies, timeout,
stop times, how far the robot went, how far it drifted after each release).
"""

from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from common.bus import Stopper, realtime_helpers
from sim import physics, profiles, settle
from sim.ati import AtiStandIn
from sim.kuka import KukaOptions, KukaStandIn
from sim.load import Load
from sim.operator import CellArm
from sim.spool import CsvTrace, RowSpool

STOP_SPEED = 0.005  # m/s: below this (and staying there), the robot has stopped
STOP_GRACE_S = 10.0
"""s: after SIGTERM the stand-ins must be gone within this; else every thread's stack goes to stderr
and the process exits (an orphan of a SIGKILLed hrc up must never keep its ports)."""
STALL_LIMIT_S = 10.0
"""s: a process in which no Python thread ran for this long (a deadlock on the GIL, where not even
the SIGTERM handler can run) dumps every stack and exits, by faulthandler's own C thread."""
REARM_S = 1.0  # how often the watchdog thread pushes the stall deadline on
STOP_HOLD_S = 0.2  # how long the speed must stay below STOP_SPEED
SPEED_WINDOW = 5  # cycles over which the speed is differenced
SENT_LOG_RECORDS = 1024  # the sensor's in-memory log of sent records (tests read it; a process does not)
SIM_PAYLOAD = Load(mass=40.0, com=(0.0, 0.0, 0.12))  # the airfoil, c.o.m. 12 cm out
SIM_MOUNT_ABC = (0.0, 0.0, 0.0)  # rad: the sensor's axes on the tool's (the controller's default mount)
START_POSE = (1200.0, 0.0, 1200.0, 0.0, 0.0, 180.0)  # mm, deg: tool pointing down, away from B = 90


SOAK_PERIOD_S = 6.0  # one soak round: push 1 s, release 2 s, reverse 1 s, release 2 s
CONTINUOUS_ARM_N_PER_M = 300.0
"""The continuous scenario's operator: a relaxed arm (sim/operator.py) dragging 0.2 m along x and
back every 7 s, anchored to where the robot started, so it never drifts into a wall however long
it runs (the compose sim profile runs it until stopped)."""


def scenario(name: str, duration: float | None = None) -> profiles.AnyProfile:
    """Scripted operator forces along base x (N). 'default': push, drag, release, reverse, release,
    then a long push into the +x wall and a release; 'soak': push/release/reverse rounds for
    ``duration`` s (benchmarks); 'tilt': torques about base x and z that tilt and twist the part
    and let go (profiles.tilt_and_twist); 'continuous': the closed-loop operator arm's drag, again
    and again (sim.cell runs it until stopped unless ``duration`` is given; the profile itself is
    quiescence, ``duration`` or one drag long, since the arm makes the force)."""
    p, r, v = profiles.push, profiles.release, profiles.reverse
    if name == "continuous":
        length = duration or CellArm(CONTINUOUS_ARM_N_PER_M).duration_s
        return profiles.sequence(r(hold=length, name="operator arm drags along x and back"), lead=0.0)
    if name == "tilt":
        return profiles.tilt_and_twist()
    if name == "soak":
        rounds = max(1, round((duration or 60.0) / SOAK_PERIOD_S))
        one = [*p(25.0, ramp=0.3, hold=0.7, name="push"), *r(hold=2.0, name="release"),
               *v(25.0, ramp=0.3, hold=0.7, name="reverse"), *r(hold=2.0, name="release after reverse")]
        return profiles.sequence(*([one] * rounds), lead=0.5)
    if name == "default":
        return profiles.sequence(
            p(30.0, ramp=0.5, hold=1.0, name="push"), r(hold=3.0, name="release"),
            v(30.0, ramp=0.3, hold=1.2, name="reverse"), r(hold=3.0, name="release after reverse"),
            p(35.0, ramp=0.5, hold=4.0, name="push into the +x wall"),
            r(hold=1.5, name="release at the wall"), lead=1.0,
        )
    if name == "drag":  # a long steady drag: the scenario for fault drills during motion
        return profiles.sequence(p(30.0, ramp=0.5, hold=7.0, name="drag"), r(hold=3.0, name="release"),
                                 lead=0.5)
    if name == "pullback":  # wind-up: how soon a pull moves the robot off the wall it was pushed into
        return profiles.sequence(p(35.0, ramp=0.5, hold=3.0, name="push into the +x wall"),
                                 p(35.0, ramp=0.0, hold=2.0, name="keep pushing at the wall"),
                                 v(30.0, ramp=0.0, hold=2.0, name="pull back"), r(hold=2.0, name="release"),
                                 lead=0.5)
    if name == "push":
        return profiles.sequence(p(30.0, ramp=0.5, hold=1.5), r(hold=2.0), lead=1.0)
    if name == "hold":
        return profiles.sequence(r(hold=5.0, name="quiescence"), lead=1.0)
    if name == "identify":  # nobody touches the part: the controller moves it (core.identify)
        return profiles.sequence(r(hold=IDENTIFY_S, name="payload identification"), lead=0.0)
    raise ValueError(f"unknown scenario {name!r}: choose from {', '.join(SCENARIOS)}")


SCENARIOS = ("default", "drag", "push", "hold", "soak", "pullback", "tilt", "identify", "continuous")
IDENTIFY_S = 180.0  # the identify scenario's longest run; hrc up ends it when the controller reports


def parse_payload(text: str) -> Load:
    """``MASS,CX,CY,CZ`` (kg, m in the sensor frame) -> the stand-in's Load; ValueError if not."""
    parts = text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise ValueError(f"{text!r}: want MASS,CX,CY,CZ (kg, then m), four numbers") from None
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{text!r}: want MASS,CX,CY,CZ (kg, then m), four finite numbers")
    if not 0.0 < values[0] <= 1000.0 or max(abs(v) for v in values[1:]) > 2.0:
        raise ValueError(f"{text!r}: the mass must be within 0-1000 kg and the centre within 2 m")
    return Load(mass=values[0], com=(values[1], values[2], values[3]))


SENSOR_FAULTS = ("stuck", "spike", "silent")
SPIKE_N = 1030.0  # a one-sample overload along the sensor's x: above the supervisor's raw limit (900 N)


@dataclass(frozen=True)
class SensorFault:
    """A fault of the sensor at scenario time ``at_s``: its values freeze (stuck), one sample reads
    SPIKE_N more (spike), or nothing is sent (silent), for ``duration_s``."""

    kind: str
    at_s: float
    duration_s: float = 0.0

    def apply(self, ati: AtiStandIn) -> None:
        """Make the stand-in do it, now."""
        if self.kind == "stuck":
            ati.freeze(self.duration_s)
        elif self.kind == "spike":
            ati.spike((SPIKE_N, 0.0, 0.0, 0.0, 0.0, 0.0))
        else:
            ati.mute(self.duration_s)


def parse_sensor_fault(text: str) -> SensorFault:
    """``KIND@SECONDS[:DURATION]`` (KIND: stuck, spike, silent) -> a SensorFault; ValueError if not."""
    kind, sep, rest = text.partition("@")
    at, _, dur = rest.partition(":")
    if kind not in SENSOR_FAULTS or not sep:
        raise ValueError(f"want KIND@SECONDS[:DURATION] with KIND one of {', '.join(SENSOR_FAULTS)}")
    try:
        t = float(at)
        d = float(dur) if dur else (0.0 if kind == "spike" else 1.0)
    except ValueError:
        raise ValueError(f"{text!r}: SECONDS and DURATION are numbers of seconds") from None
    if not (math.isfinite(t) and t >= 0 and math.isfinite(d) and 0 <= d <= 3600):
        raise ValueError(f"{text!r}: SECONDS must be >= 0 and DURATION within 0-3600 s")
    if kind != "spike" and d <= 0:
        raise ValueError(f"{text!r}: a {kind} sensor needs a DURATION > 0")
    if kind == "spike" and dur:
        raise ValueError(f"{text!r}: a spike is one sample: no DURATION")
    return SensorFault(kind, t, d)


class SimCell:
    """KUKA + ATI + operator, coupled through the robot's pose."""

    def __init__(self, kuka: KukaOptions, ati: AtiStandIn, profile: profiles.AnyProfile,
                 payload: Load = SIM_PAYLOAD, stop_after: float | None = None,
                 mount_abc: tuple[float, float, float] = SIM_MOUNT_ABC,
                 arm: CellArm | None = None, trace_path: Path | None = None,
                 sensor_faults: tuple[SensorFault, ...] = ()) -> None:
        self.profile = profile
        self.sensor_faults = sorted(sensor_faults, key=lambda f: f.at_s)  # still to come
        self.faults_done: list[dict] = []  # when each was applied (scenario time and unix time)
        self.arm = arm  # closed-loop operator arm instead of the scripted push (sim/operator.py)
        self.stop_after = stop_after if stop_after is not None else profiles.duration(profile)
        self.payload = payload
        self.mount_abc = mount_abc
        self.ati = ati
        self.kuka = KukaStandIn(kuka, on_cycle=self._on_cycle)
        self.t0: float | None = None
        # Both on disk as they come (sim/spool.py), so memory stays flat over an hour's soak.
        self.trace = RowSpool(len(settle.TRACE_COLUMNS))  # per cycle: t, x y z (m), push (N), A B C (rad)
        self.cycles = CsvTrace(trace_path, TRACE_COLUMNS)  # unix time, IPOC, correction (mm, deg), RSol
        self._rsol = tuple(self.kuka.rsol)
        self._pose = self.kuka.pose_si()
        self._physics: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
        self._mount = physics.kuka_matrix(mount_abc)
        self._stopping = False
        ati.wrench_at = self.sensor_wrench

    def human_wrench(self, t_rel: float) -> list[float]:
        """The operator's push at scenario time ``t_rel``: force (N) and torque (N m), base axes."""
        if self.arm is not None:
            return [self.arm.last, 0.0, 0.0, 0.0, 0.0, 0.0]
        return profiles.wrench(self.profile, t_rel) if t_rel >= 0 else [0.0] * 6

    def _pose_physics(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Base-to-sensor rotation (9 floats, row-major) and the load's reading at the current pose,
        recomputed only when the pose changed (the sensor asks at 1 kHz, the pose changes at 250 Hz)."""
        pose = self._pose
        cached = self._physics
        if cached is not None and cached[0] is pose:
            return cached[1], cached[2]
        r_base_sensor = physics.kuka_matrix(pose[3:6]) @ self._mount
        f_load, t_load = physics.load_wrench(r_base_sensor, self.payload)
        to_sensor = tuple(float(v) for v in r_base_sensor.T.ravel())
        load = tuple(float(v) for v in (*f_load, *t_load))
        self._physics = (pose, to_sensor, load)
        return to_sensor, load

    def sensor_wrench(self, t: float) -> tuple[float, ...]:
        """What the sensor reads now: the load's weight at the current pose plus the push (plain
        floats: at 1 kHz a numpy product per sample was most of the stand-ins' CPU)."""
        (r00, r01, r02, r10, r11, r12, r20, r21, r22), load = self._pose_physics()
        t_rel = (time.monotonic() - self.t0) if self.t0 is not None else -1.0
        fx, fy, fz, tx, ty, tz = self.human_wrench(t_rel)
        return (load[0] + r00 * fx + r01 * fy + r02 * fz, load[1] + r10 * fx + r11 * fy + r12 * fz,
                load[2] + r20 * fx + r21 * fy + r22 * fz, load[3] + r00 * tx + r01 * ty + r02 * tz,
                load[4] + r10 * tx + r11 * ty + r12 * tz, load[5] + r20 * tx + r21 * ty + r22 * tz)

    def _on_cycle(self, k: KukaStandIn) -> None:
        self._pose = k.pose_si()
        rsol = tuple(k.rsol)
        corr = tuple(a - b for a, b in zip(rsol, self._rsol, strict=True))
        self._rsol = rsol
        self.cycles.append((time.time(), k.ipoc, *corr, *rsol))
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        t_rel = now - self.t0
        while self.sensor_faults and t_rel >= self.sensor_faults[0].at_s:
            fault = self.sensor_faults.pop(0)
            fault.apply(self.ati)
            self.faults_done.append({"kind": fault.kind, "at_s": round(t_rel, 4), "at_unix": time.time(),
                                     "duration_s": fault.duration_s})
        if self.arm is not None:
            self.arm.force(t_rel, self._pose[0])
        push = float(np.linalg.norm(self.human_wrench(t_rel)))
        self.trace.append((t_rel, *self._pose[0:3], push, *self._pose[3:6]))
        if t_rel >= self.stop_after:
            k.stop("scenario done")

    def run(self, rsi_on_again: Callable[[], bool] | None = None) -> dict:
        """Run the scenario to its end (or until stopped); returns the report. After an RSITimeout,
        ``rsi_on_again`` (if given) waits for RSI_ON as an operator restarting the robot's program
        would; True starts a new RSI run from where the robot stands (:meth:`rearm`)."""
        runs = 0
        try:
            while True:
                rep = self.kuka.run()
                runs += 1
                if not rep.timed_out or rsi_on_again is None or self._stopping:
                    break
                ended = time.monotonic()
                if not rsi_on_again():
                    break
                self.rearm(time.monotonic() - ended)
        finally:
            self.cycles.close()
        out = self.summary(rep)
        out["rsi_runs"] = runs
        return out

    def rearm(self, off_s: float) -> None:
        """A new RSI run after ``off_s`` s without one: the robot starts from the pose it was
        commanded to (it came to rest there), its IPOC (a millisecond clock) ran on meanwhile, and
        the scenario's time goes on (the operator did not wait)."""
        old = self.kuka
        o = old.opts
        step = o.ipoc_step if o.ipoc_step is not None else max(1, round(o.cycle_s * 1000))
        cycles_off = max(1, math.ceil(off_s / o.cycle_s))
        opts = dataclasses.replace(o, start_pose=tuple(old.rsol), ipoc_start=old.ipoc + step * cycles_off)
        self.kuka = KukaStandIn(opts, on_cycle=self._on_cycle)
        self._rsol = tuple(self.kuka.rsol)
        self._pose = self.kuka.pose_si()
        if self._stopping:  # a stop that came while the new run was being made
            self.kuka.stop("stopped")

    def summary(self, rep: object) -> dict:
        """Report of the KUKA stand-in plus what the motion looked like."""
        out = {"kuka": _as_dict(rep), "scenario": _phase_list(self.profile),
               "sensor_faults": self.faults_done}
        tr = self.trace.array()
        out["motion"] = motion_metrics(tr, self.profile, self.kuka.opts.cycle_s)
        out["motion"].update(settle.release_drift(tr, self.profile, self.kuka.opts.cycle_s))
        return out

    def stop(self) -> None:
        """End the run early (SIGTERM)."""
        self._stopping = True
        self.kuka.stop("stopped")


def _end_when_gone(go_file: Path, stopper: Stopper, cell: SimCell) -> None:
    """End the robot's run once ``go_file`` is removed (hrc up ending a run early: the sensor
    stand-in streams on until SIGTERM); a thread, never a signal handler."""
    while go_file.exists() and not stopper.wait(0.02):
        pass
    cell.stop()


def _as_dict(rep: object) -> dict:
    import dataclasses

    return dataclasses.asdict(rep) if dataclasses.is_dataclass(rep) else dict(vars(rep))


def _phase_list(profile: profiles.AnyProfile) -> list[dict]:
    return [{"name": n, "start_s": a, "end_s": b} for n, (a, b) in profiles.phases(profile).items()]


def speed_of(trace: np.ndarray, ts: float) -> np.ndarray:
    """TCP speed (m/s) per trace row, differenced over SPEED_WINDOW cycles."""
    if len(trace) <= SPEED_WINDOW:
        return np.zeros(len(trace))
    pos = trace[:, 1:4]
    t = trace[:, 0]
    sp = np.zeros(len(trace))
    d = np.linalg.norm(pos[SPEED_WINDOW:] - pos[:-SPEED_WINDOW], axis=1)
    dt = t[SPEED_WINDOW:] - t[:-SPEED_WINDOW]
    sp[SPEED_WINDOW:] = d / np.maximum(dt, ts)
    return sp


def motion_metrics(trace: np.ndarray, profile: profiles.AnyProfile, ts: float) -> dict:
    """Peak speed, path extent, and the stop time after every release (the push back to zero)."""
    if len(trace) == 0:
        return {"peak_speed_mps": 0.0, "peak_rate_deg_s": 0.0, "x_range_m": [0.0, 0.0], "stops": []}
    sp = speed_of(trace, ts)
    t = trace[:, 0]
    x0 = trace[0, 1]
    stops = []
    for name, a, b in profiles.intervals(profile):  # each release on its own (soak repeats names)
        i0 = int(np.searchsorted(t, a))
        if i0 == 0 or i0 >= len(t) or abs(trace[i0 - 1, 4]) < 1e-9 or abs(trace[i0, 4]) > 1e-9:
            continue  # not a release: the force did not just drop to zero here
        speed_at_release = float(sp[i0])
        stop_t = None
        need = max(1, round(STOP_HOLD_S / ts))
        below = 0
        for i in range(i0, int(np.searchsorted(t, b))):
            below = below + 1 if sp[i] < STOP_SPEED else 0
            if below >= need:
                stop_t = float(t[i - need + 1] - a)
                break
        stops.append({"phase": name, "at_s": round(a, 3), "speed_at_release_mps": round(speed_at_release, 4),
                      "stop_time_s": None if stop_t is None else round(stop_t, 3)})
    _, rate = settle.rates(trace, ts)
    return {
        "peak_speed_mps": round(float(sp.max()), 4),
        "peak_rate_deg_s": round(math.degrees(float(rate.max())), 3),
        "x_range_m": [round(float(trace[:, 1].min() - x0), 4), round(float(trace[:, 1].max() - x0), 4)],
        "stops": stops,
    }


TRACE_COLUMNS = ("t_unix", "ipoc", "dX", "dY", "dZ", "dA", "dB", "dC", "X", "Y", "Z", "A", "B", "C")
"""Columns of the per-cycle trace: correction applied this cycle and RSol after it, mm and deg."""


def read_trace(path: Path) -> np.ndarray:
    """A trace the cell wrote as it ran (sim/spool.py CsvTrace), as an array with TRACE_COLUMNS."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _stop_watchdog(stopper: Stopper) -> None:
    """While running, keep pushing a stall deadline on (STALL_LIMIT_S; it fires only if Python stops
    running at all); once a stop is asked for, give the process STOP_GRACE_S to end. Either way:
    every stack to stderr, then exit. One sim.cell once outlived a SIGKILLed hrc up in futex waits."""
    while not stopper.wait(REARM_S):
        faulthandler.dump_traceback_later(STALL_LIMIT_S, exit=True)
    faulthandler.dump_traceback_later(STOP_GRACE_S, exit=True)


T = TypeVar("T")


def _arg(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type from a parser that raises ValueError: its message is the error line."""
    def check(text: str) -> T:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return check


def parser() -> argparse.ArgumentParser:
    """The stand-in cell's command line: addresses, the scenario, its faults and its payload."""
    ap = argparse.ArgumentParser(prog="python -m sim.cell", description=__doc__.splitlines()[0])
    ap.add_argument("--gateway", default="127.0.0.1:49152", metavar="HOST:PORT",
                    help="robot_gw's RSI address")
    ap.add_argument("--ati-port", type=int, default=49152, help="RDT UDP port of the sensor stand-in")
    ap.add_argument("--http-port", type=int, default=8080, help="HTTP port of the sensor stand-in")
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="sensor output rate")
    ap.add_argument("--scenario", default="default", choices=SCENARIOS,
                    help="continuous: the operator arm's drag again and again until stopped; with "
                         "--go-file, RSI_ON again after an RSITimeout once the go file is back")
    ap.add_argument("--duration", type=float, default=None,
                    help="seconds to run (default: the scenario's length; soak: its length; "
                         "continuous: until stopped)")
    ap.add_argument("--go-file", type=Path, help="wait until this file exists before RSI_ON")
    ap.add_argument("--linger", action="store_true",
                    help="after the robot's run and its report, keep the sensor streaming until SIGTERM; "
                         "with --go-file, removing that file ends the robot's run (hrc up: the sensor's "
                         "silences are judged while it sends, not as it stops)")
    ap.add_argument("--report", type=Path, help="write the JSON report here")
    ap.add_argument("--noise", type=float, default=0.3, help="force noise, N (torque: a tenth, N m)")
    ap.add_argument("--trace", type=Path, help="write every cycle (time, IPOC, correction, RSol) as CSV")
    ap.add_argument("--arm-stiffness", type=float, default=None, metavar="N_PER_M",
                    help="operator = closed-loop arm of this stiffness dragging 0.2 m along x and back")
    ap.add_argument("--cycle-ms", type=float, default=4.0,
                    help="the robot's RSI cycle, ms (hrc up passes the cell spec's, as a robot is set up)")
    ap.add_argument("--sensor-fault", action="append", default=[], type=_arg(parse_sensor_fault),
                    metavar="KIND@T[:DURATION]",
                    help="the sensor's own fault at scenario time T: stuck (values frozen), spike (one "
                         f"sample {SPIKE_N:.0f} N more), silent (nothing sent); DURATION in s (repeatable)")
    ap.add_argument("--ipoc-step", type=int, default=None,
                    help="IPOC units per cycle (default: the cycle in ms)")
    ap.add_argument("--payload", type=_arg(parse_payload), default=SIM_PAYLOAD, metavar="MASS,CX,CY,CZ",
                    help="the load the stand-in carries (kg; m, sensor frame); default: the spec's")
    return ap


def _wait_for(go_file: Path, stopper: Stopper) -> bool:
    """Wait until the go file exists (RSI_ON) or a stop is asked for; True: go on."""
    while not go_file.exists() and not stopper.stopped:
        time.sleep(0.02)
    return not stopper.stopped


def main(argv: list[str] | None = None) -> int:
    """Run the simulated cell hardware for one scenario."""
    args = parser().parse_args(argv)
    host, port = args.gateway.rsplit(":", 1)
    stopper = Stopper().install()
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 PID`: every stack to stderr
    threading.Thread(target=_stop_watchdog, args=(stopper,), name="stop-watchdog", daemon=True).start()
    ati = AtiStandIn(rdt_port=args.ati_port, http_port=args.http_port, rate_hz=args.rate_hz,
                     internal_rate_hz=max(args.rate_hz, 1000.0), noise_std=(args.noise, args.noise / 10),
                     ranges=(500.0, 500.0, 900.0, 40.0, 40.0, 40.0), product_name="Axia80-M50 (stand-in)",
                     log_records=SENT_LOG_RECORDS)
    ati.start()
    # The sensor's own threads at real-time priority too (a real Axia streams on its own clock);
    # the KUKA stand-in's loop asks for its own (30) when it starts.
    print(f"sim cell: sensor threads: {realtime_helpers(29)} at SCHED_FIFO 29", file=sys.stderr)
    kuka = KukaOptions(gateway=(host, int(port)), start_pose=START_POSE, poscorr_mm=2000.0,
                       poscorr_deg=90.0, lag_s=0.008, delay_cycles=1, cycle_s=args.cycle_ms / 1000.0,
                       ipoc_step=args.ipoc_step)
    continuous = args.scenario == "continuous"
    stiffness = CONTINUOUS_ARM_N_PER_M if continuous and args.arm_stiffness is None else args.arm_stiffness
    arm = None if stiffness is None else CellArm(stiffness, kuka.cycle_s, loop=continuous)
    stop_after = math.inf if continuous and args.duration is None else args.duration
    cell = SimCell(kuka, ati, scenario(args.scenario, args.duration), payload=args.payload,
                   stop_after=stop_after, arm=arm,
                   trace_path=args.trace, sensor_faults=tuple(args.sensor_fault))

    def rsi_on_again() -> bool:
        """Continuous: after an RSITimeout (robot_gw gone) wait for the go file again (RSI_ON)."""
        print("sim cell: RSITimeout; waiting for RSI_ON again (the go file)", file=sys.stderr, flush=True)
        if not _wait_for(args.go_file, stopper):
            return False
        print("sim cell: RSI_ON again", file=sys.stderr, flush=True)
        return True
    try:
        print(f"sim cell: sensor on udp {ati.rdt_port}, http {ati.http_port}", file=sys.stderr, flush=True)
        if not (_wait_for(args.go_file, stopper) if args.go_file is not None else not stopper.stopped):
            return 0
        watcher = threading.Thread(target=lambda: (stopper.wait(), cell.stop()), daemon=True)
        watcher.start()
        if args.linger and args.go_file is not None:  # the go file removed: the robot's run ends
            threading.Thread(target=_end_when_gone, args=(args.go_file, stopper, cell), daemon=True).start()
        report = cell.run(rsi_on_again if continuous and args.go_file is not None else None)
        text = json.dumps(report, indent=2, default=float)
        if args.report is not None:
            args.report.write_text(text)
        if args.linger:  # the sensor streams on after the robot's run, as a real one does
            print("sim cell: robot run over, report written; the sensor streams until SIGTERM",
                  file=sys.stderr, flush=True)
            stopper.event.wait()
    finally:
        ati.stop()
    k = report["kuka"]
    print(f"sim cell: {k['cycles']} cycles, late {k['late']}, timeout {k['timed_out']}, "
          f"stopped: {k['stopped_reason']}", file=sys.stderr)
    return 0 if not k["timed_out"] else 3


if __name__ == "__main__":
    sys.exit(main())



