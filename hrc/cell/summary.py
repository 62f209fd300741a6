"""``hrc up``'s summary: from the services' counters, the stand-ins' report and hrc up's own view to
the figures of a run and the list of what went wrong.

Pure: no sessions, no processes. The run loop gathers the facts (RunFacts); this module only judges
them. A figure nothing measured is None ("not measured"), never a reassuring 0. "Nothing went wrong"
is printed only when no rule below fires. Each rule and its threshold:

| rule | problem when | kind |
|---|---|---|
| health | a service gave no health answer at the end, or reports a last error | health, error |
| refusal | a service refused its config or arguments (exit 2) | refused |
| crash, restart | a crash or restart no kill -9 drill explains (a drill: shown as such) | crash, restart |
| RSI timeout | the robot stopped with an RSI timeout | rsi_timeout |
| no cycles | the run ended without one RSI cycle (a real robot: counted from RSI_ON) | no_cycles |
| robot stopped | a real robot's last packet came over ROBOT_SILENT_MAX_S (1 s) before the end | rsi_stopped |
| on-time ratio | below ON_TIME_MIN (99.9 %, the cell's goal) | timing |
| fresh ratio | (when measured) below FRESH_MIN (99.9 %) | timing |
| late replies | the robot saw any reply after its deadline | timing |
| skipped cycles | the robot stand-in skipped a cycle (its host stalled it; a real robot does not) | timing |
| stalls | (when measured) a zero step between two moving cycles going the same way (robot's trace) | motion |
| commanded acceleration | (when measured) a step change above a_max (the robot stand-in counts) | motion |
| robot_gw holds | more than HOLD_SHARE_MAX (0.1 %) of cycles held; every reason listed | timing, hold |
| supervisor vetoes | more than HOLD_SHARE_MAX of cycles vetoed; every reason listed | timing, hold |
| latch | the supervisor latched a stop | hold |
| heartbeat gap | the supervisor published nothing for over HEARTBEAT_GAP_S (100 ms) | timing |
| sensor | a sensor silence or stream restart after RSI_ON; lost over SENSOR_LOST_MAX_SHARE | sensor |
| release drift | after a release the part moved on from rest, or never rested (sim/settle.py) | motion |
| malformed input | any malformed message or datagram counted after RSI_ON | input |
| recording | the recorder failed to write (a full disk) or missed samples; a file not salvaged | recording |
| non-finite force | the controller's model was handed any non-finite force component (held at 0) | error |

What hrc up itself missed (published heartbeats that did not reach it, heartbeats it received
late) is no problem of the cell: ``observer_notes``, printed apart.

Kind "timing" is what a loaded machine can cause by scheduling alone; tests that check function
rather than timing ignore it (timing goals are benchmarks: bench/RESULTS.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.cyclecheck import PENDING_REASON, confirmation_cycles
from common.messages import SERVICES, Health
from sim import settle

ON_TIME_MIN = 0.999  # share of cycles that carried the command computed for their own IPOC
FRESH_MIN = 0.999  # share of cycles that carried a fresh command (when a service measures it)
HOLD_SHARE_MAX = 0.001  # share of cycles held (by robot_gw or vetoed by the supervisor)
HEARTBEAT_GAP_S = 0.1  # a safety heartbeat later than this (50 Hz nominal: 5 beats missed) is a gap
SENSOR_LOST_MAX_SHARE = 0.001  # share of the sensor's records lost on the way
ROBOT_SILENT_MAX_S = 1.0  # a real robot whose last packet is older than this at the end stopped early
TIMING = "timing"
TIMING_VETOES = ("wrench stale", "robot state stale", "command stale",  # vetoes that lateness causes
                 "command does not answer the newest robot state")
TIMING_HOLDS = ("no_new_command", "rejected_stale")  # robot_gw holds that lateness causes
NOT_MEASURED = "not measured"


@dataclass(frozen=True)
class Problem:
    """One thing that went wrong: its kind (see the table above) and a sentence for a person."""

    kind: str
    text: str


@dataclass
class RunFacts:
    """What the run loop saw, as plain data."""

    sim: bool = True  # stand-ins for robot and sensor (False: real hardware, no robot-side report)
    sim_report: dict = field(default_factory=dict)  # the stand-ins' report ({}: none written)
    health: dict[str, Health] = field(default_factory=dict)  # answers at the end
    baseline: dict[str, Health] = field(default_factory=dict)  # answers at RSI_ON
    restarts: dict[str, int] = field(default_factory=dict)
    crashes: dict[str, list[int]] = field(default_factory=dict)  # exit codes
    events: list[str] = field(default_factory=list)
    killed: list[str] = field(default_factory=list)  # services a kill -9 drill killed
    heartbeat_gaps: list[dict] = field(default_factory=list)
    refusals: dict[str, str] = field(default_factory=dict)  # service -> its own message
    recordings: list[str] = field(default_factory=list)  # this run's files, oldest first
    run_dir: str = ""
    wall_s: float = 0.0
    stopped_by: str | None = None  # the signal that ended the run early
    phase: str = "running"  # where the run was when it ended: starting, running
    ran_s: float | None = None  # seconds from RSI_ON to the end (None: the robot never started)
    extra: dict = field(default_factory=dict)  # figures other modules measured (e.g. fresh_ratio)
    log_errors: dict[str, str] = field(default_factory=dict)  # service -> last error line of its log


STEP_EPS_MM = 1e-9  # a correction component above this is motion
HOLD_RUN_CYCLES = 25  # 100 ms without a correction: the robot is holding


def fault_effect(t_kill: float, name: str, trace: np.ndarray | None,
                 alive_log: list[tuple[float, str, bool]]) -> dict:
    """What a kill -9 did to the robot: cycles it kept moving, when it resumed, how hard.

    From the robot's own per-cycle trace (what it was told to do): ``moving_cycles_after_kill`` is
    how many cycles after the kill still carried a correction before the robot held still (for
    HOLD_RUN_CYCLES or more); ``resume_first_step_mm`` is the first correction after that hold and
    ``resume_step_change_mm`` the largest cycle-to-cycle change of the translation correction in
    the 100 cycles from there (from rest, the first step is that change).
    """
    back = [t for t, s, up in alive_log if s == name and up and t > t_kill]
    t_back = back[0] if back else None
    out: dict = {"service": name, "killed_at_unix": round(t_kill, 3),
                 "back_after_s": None if t_back is None else round(t_back - t_kill, 3)}
    if trace is None or len(trace) == 0:
        return out
    t = trace[:, 0]
    step = np.linalg.norm(trace[:, 2:5], axis=1)
    i0 = int(np.searchsorted(t, t_kill))
    moving = step[i0:] > STEP_EPS_MM
    # cycles until the last correction that came before the robot settled into a hold
    settled, held_from = 0, None
    for k in range(len(moving)):
        if moving[k]:
            settled = k + 1
        elif k + 1 - settled >= HOLD_RUN_CYCLES:
            held_from = k + 1
            break
    out["moving_cycles_after_kill"] = int(settled)
    if held_from is None:
        return out  # it never held (a recorder kill does not concern the robot)
    after = np.nonzero(moving[held_from:])[0]
    if len(after):
        j = i0 + held_from + int(after[0])  # first cycle of motion after the hold
        seg = trace[j - 1:j + 100, 2:5]  # from the last held cycle on
        out["resumed_after_s"] = round(float(t[j] - t_kill), 3)
        out["resume_first_step_mm"] = round(float(step[j]), 5)
        out["resume_step_change_mm"] = round(float(np.abs(np.diff(seg, axis=0)).max()), 5)
    return out


KILL9 = -9  # the exit code a kill -9 drill leaves (subprocess: minus the signal)


def unexpected_crashes(codes: list[int], drills: int) -> list[int]:
    """The exit codes of ``codes`` that no kill -9 drill explains (each drill explains one -9)."""
    out = list(codes)
    for _ in range(drills):
        if KILL9 in out:
            out.remove(KILL9)
    return out


def _counters(h: Health | None) -> dict[str, int]:
    return dict(h.counters) if h is not None else {}


def run_counters(facts: RunFacts, service: str) -> dict[str, int]:
    """A service's counters since RSI_ON: the end's minus the baseline's (a restart resets them)."""
    end, base = _counters(facts.health.get(service)), _counters(facts.baseline.get(service))
    if service in facts.restarts:
        return end  # restarted: its counters began again after the baseline
    return {k: v - base.get(k, 0) if v >= base.get(k, 0) else v for k, v in end.items()}


def _pct(d: dict | None) -> dict | None:
    if not d:
        return None
    return {k: round(float(d.get(k, 0.0)), 3) for k in ("p50", "p99", "max")}


def figures(facts: RunFacts) -> dict:
    """What the run measured; None where nothing measured it."""
    kuka = facts.sim_report.get("kuka") if facts.sim else None
    gw = facts.health.get("robot_gw")
    c = _counters(gw)
    lat = gw.latency_ms if gw else {}
    packets = int(c.get("packets", 0))
    confirming = confirmation_cycles(c)  # held by design until the cycle matched the spec: not timing
    judged = packets - confirming
    safety = _counters(facts.health.get("safety_walls"))
    safety_confirming = confirmation_cycles(safety)
    sensor = run_counters(facts, "sensor_gw") if "sensor_gw" in facts.health else None
    if kuka:
        cycles, source = int(kuka.get("cycles", 0)), "robot stand-in"
    else:  # a real robot: robot_gw's packets since RSI_ON (its count since it started holds the ones before)
        cycles, source = int(run_counters(facts, "robot_gw").get("packets", 0)), "robot_gw"
    age_ms = c.get("last_packet_age_ms", -1)
    holds = {k: int(c[k]) for k in c if (k in TIMING_HOLDS or k.startswith("rejected_")) and c[k]}
    return {
        "cycles": cycles,
        "cycles_source": source,
        "replied_packets": packets,
        "on_time_ratio": round(c.get("applied_same_ipoc", 0) / judged, 5) if judged > 0 else None,
        "cycle_check": {"robot_gw": c.get("cycle_check"), "held_while_confirming": confirming},
        "rsi_timeouts": (1 if kuka.get("timed_out") else 0) if kuka else None,
        "late_replies": int(kuka.get("late", 0)) if kuka else None,
        # cycles the stand-in itself skipped while its host stalled it (a real controller never skips):
        # like a late reply, a zero step the robot made itself
        "robot_skipped_cycles": int(kuka.get("sim_skipped_cycles", 0)) if kuka else None,
        "reply_latency_ms": _pct(lat.get("reply")),
        "e2e_latency_ms": _pct(lat.get("e2e")),
        "robot_side_reply_latency_ms": _pct(kuka.get("reply_latency_ms")) if kuka else None,
        "holds": max(0, int(c.get("holds", 0)) - confirming),
        "hold_reasons": holds,
        "motion": facts.sim_report.get("motion", {}) if facts.sim else {},
        "safety": {
            "approved": int(safety.get("approved", 0)),
            "vetoed": int(safety.get("vetoed", 0)),
            "scaled": int(safety.get("scaled", 0)),
            "veto_reasons": {k[len("veto: "):]: v for k, v in safety.items() if k.startswith("veto: ")
                             and not (safety_confirming and k == "veto: " + PENDING_REASON)},
        },
        "sensor": None if sensor is None else {k: int(sensor.get(k, 0)) for k in
                                               ("records", "published", "lost", "silences", "restarts")},
        "final_pose_mm_deg": kuka.get("final_pose", []) if kuka else None,
        "robot_silent_at_end_s": round(age_ms / 1000, 3) if gw is not None and age_ms >= 0 else None,
        **facts.extra,
    }


def _share(n: int, cycles: int) -> str:
    return f"{n} of {cycles} cycles ({100 * n / cycles:.2f} %)" if cycles else f"{n}"


def _reasons(d: dict[str, int]) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(d.items(), key=lambda kv: -kv[1]))


def problems(facts: RunFacts, fig: dict, latches: int = 0) -> list[Problem]:
    """Every rule of the module's table that fires, in the table's order."""
    out = [*_process_problems(facts), *_robot_problems(facts, fig), *_timing_problems(fig),
           *_motion_problems(fig), *_hold_problems(fig, latches), *_heartbeat_problems(facts),
           *_recording_problems(facts), *_controller_problems(facts)]
    if facts.ran_s is None:
        return out  # the robot never started: the rules below judge what happened after RSI_ON
    return out + _after_rsi_on_problems(facts, fig)


def _process_problems(facts: RunFacts) -> list[Problem]:
    """The services' own ends: no health answer, a last error, a refused start, crashes, restarts."""
    out: list[Problem] = []
    add = out.append
    for s in SERVICES:
        h = facts.health.get(s)
        if s in facts.refusals or (facts.refusals and h is None):
            continue  # a refused start ends the run before every service answers
        if h is None:
            why = facts.log_errors.get(s)
            said = f"; its log says: {why}" if why else ""
            add(Problem("health", f"{s}: no health answer at the end{said}"))
        elif h.last_error:
            add(Problem("error", f"{s}: {h.last_error}"))
    for s, msg in facts.refusals.items():
        add(Problem("refused", f"{s} refused to start: {msg}"))
    for s, codes in facts.crashes.items():
        if s in facts.refusals:
            continue
        other = unexpected_crashes(codes, facts.killed.count(s))
        if other:
            drilled = " besides the kill -9 drill's" if s in facts.killed else ""
            add(Problem("crash", f"{s} crashed {len(other)} time(s){drilled} (exit codes {other})"))
    for s, n in facts.restarts.items():
        extra = n - facts.killed.count(s)  # the drill's own restart is the drill (shown as such)
        if extra > 0:
            drilled = " besides the kill -9 drill's" if s in facts.killed else ""
            add(Problem("restart", f"{s} was restarted {extra} time(s){drilled}"))
    return out


def _robot_problems(facts: RunFacts, fig: dict) -> list[Problem]:
    """Whether the robot ran its cycles: an RSI timeout, no stand-in report, no cycle, an early stop."""
    out: list[Problem] = []
    add = out.append
    if fig["rsi_timeouts"]:
        error = facts.sim_report.get("kuka", {}).get("error", "")
        add(Problem("rsi_timeout", f"robot stopped with RSI timeout: {error}"))
    if facts.sim and facts.ran_s is not None and not facts.sim_report.get("kuka"):
        add(Problem("no_report", "the robot stand-in wrote no report: its cycles, timeouts and late "
                                 "replies were not measured (see its log)"))
    cycles = fig["cycles"]
    if cycles == 0 and facts.stopped_by is None and not facts.refusals:
        add(Problem("no_cycles", "the robot made no RSI cycle"))
    silent = fig.get("robot_silent_at_end_s")
    if not facts.sim and cycles and silent is not None and silent > ROBOT_SILENT_MAX_S:
        add(Problem("rsi_stopped", f"the robot stopped sending {silent:.1f} s before the run ended (RSI_OFF, "
                                   "or an RSI timeout or stop on the controller: read its message log)"))
    return out


def _timing_problems(fig: dict) -> list[Problem]:
    """The cycle's timing: each cycle carried its own fresh approved command, no reply came late."""
    out: list[Problem] = []
    ratio = fig["on_time_ratio"]
    if ratio is not None and ratio < ON_TIME_MIN:
        out.append(Problem(TIMING, f"on-time ratio {100 * ratio:.2f} % is below {100 * ON_TIME_MIN:.1f} %: "
                                   f"{fig['replied_packets'] - round(ratio * fig['replied_packets'])} cycles "
                                   "did not carry their own approved command"))
    fresh = fig.get("fresh_ratio")
    if fresh is not None and fresh < FRESH_MIN:
        out.append(Problem(TIMING, f"fresh-command ratio {100 * fresh:.2f} % is below "
                                   f"{100 * FRESH_MIN:.1f} %"))
    if fig["late_replies"]:
        out.append(Problem(TIMING, f"the robot saw {fig['late_replies']} late replies"))
    if fig.get("robot_skipped_cycles"):
        out.append(Problem(TIMING, f"the robot stand-in skipped {fig['robot_skipped_cycles']} cycle(s), its "
                                   "own host stalling it: a zero step the robot made itself each"))
    return out


def _motion_problems(fig: dict) -> list[Problem]:
    """What the robot was commanded to do: no stall inside a motion, no step change above a_max."""
    out: list[Problem] = []
    if fig.get("stalls"):
        out.append(Problem("motion", f"{fig['stalls']} stall(s): a zero step between two moving cycles"))
    if fig.get("accel_over_limit"):
        out.append(Problem("motion", f"{fig['accel_over_limit']} commanded step change(s) above a_max "
                                     f"(largest {fig.get('max_commanded_accel_mps2')} m/s^2)"))
    return out


def _hold_problems(fig: dict, latches: int) -> list[Problem]:
    """How often the robot was held: by robot_gw, by the supervisor's vetoes, by its latched stops."""
    out: list[Problem] = []
    cycles, held = fig["cycles"], fig["holds"]
    if cycles and held > HOLD_SHARE_MAX * cycles:
        reasons = fig["hold_reasons"]
        kind = TIMING if set(reasons) <= set(TIMING_HOLDS) else "hold"
        # the reasons are robot_gw's counts over the run (a cycle without a new approval mostly goes
        # on with the last one): what may have led to the holds, not a count of holds each
        why = (f"; over the run robot_gw counted {_reasons(reasons)}, cycles that could lead to a hold"
               if reasons else "; no reason counted")
        out.append(Problem(kind, f"robot_gw held the robot (no correction) in {_share(held, cycles)}{why}"))
    vetoes = fig["safety"]["veto_reasons"]
    vetoed = sum(vetoes.values())
    if cycles and vetoed > HOLD_SHARE_MAX * cycles:
        kind = TIMING if set(vetoes) <= set(TIMING_VETOES) else "hold"
        out.append(Problem(kind, f"the supervisor held the robot in {_share(vetoed, cycles)} "
                                 f"({_reasons(vetoes)})"))
    if latches:
        out.append(Problem("hold", f"the supervisor latched a stop {latches} time(s)"))
    return out


def _heartbeat_problems(facts: RunFacts) -> list[Problem]:
    """Gaps in the supervisor's heartbeat by its own stamps: times it published nothing."""
    own = [g["stamp_gap_s"] for g in facts.heartbeat_gaps if g.get("stamp_gap_s", 0.0) > HEARTBEAT_GAP_S]
    if not own:
        return []
    return [Problem(TIMING, f"{len(own)} gap(s) in the supervisor's heartbeat (by its own stamps: it "
                            f"published nothing) longer than {1000 * HEARTBEAT_GAP_S:.0f} ms (longest "
                            f"{1000 * max(own):.0f} ms)")]


def _recording_problems(facts: RunFacts) -> list[Problem]:
    """What the recorder failed to keep: failed writes, samples neither live nor from history."""
    out: list[Problem] = []
    rec = _counters(facts.health.get("recorder"))
    if rec.get("file_write_errors"):
        out.append(Problem("recording", f"the recorder could not write: {rec['file_write_errors']} failed "
                                        f"write(s), {rec.get('lost', 0)} records not recorded (each file is "
                                        "kept up to its last whole chunk)"))
    if rec.get("missed"):
        out.append(Problem("recording", f"the recorder missed {rec['missed']} samples (neither live nor from "
                                        "the publishers' history)"))
    return out


def _controller_problems(facts: RunFacts) -> list[Problem]:
    """A non-finite force that reached the admittance model: the shell should have filtered it."""
    nonfinite = _counters(facts.health.get("controller")).get("nonfinite_forces", 0)
    if nonfinite <= 0:
        return []
    return [Problem("error", f"controller: its admittance model was handed {nonfinite} non-finite force "
                             "component(s), each held at 0")]


def _after_rsi_on_problems(facts: RunFacts, fig: dict) -> list[Problem]:
    """What happened after RSI_ON: sensor silences and losses, drift at rest, malformed input."""
    out: list[Problem] = []
    add = out.append
    sensor = fig["sensor"]
    if sensor is not None:
        if sensor["silences"] or sensor["restarts"]:
            add(Problem("sensor", f"the sensor fell silent {sensor['silences']} time(s) and its stream was "
                                  f"restarted {sensor['restarts']} time(s) after RSI_ON"))
        if sensor["lost"] > SENSOR_LOST_MAX_SHARE * max(sensor["records"], 1):
            add(Problem("sensor", f"{sensor['lost']} of the sensor's records were lost "
                                  f"({sensor['records']} received)"))
    for text in settle.drift_problems(fig.get("motion", {})):
        add(Problem("motion", text))
    for s in SERVICES:
        bad = {k: v for k, v in run_counters(facts, s).items() if "malformed" in k and v > 0}
        if bad:
            add(Problem("input", f"{s} counted malformed input: {_reasons(bad)}"))
    return out


def observer_notes(facts: RunFacts) -> list[str]:
    """What hrc up itself missed while it watched: no problem of the cell (the cell's own counters
    judge the cell), said apart so that a reader knows what the watch did not see."""
    notes = []
    lost = [g for g in facts.heartbeat_gaps if g.get("beats_missed", 0) > 0]
    if lost:
        longest = max(g["to_unix"] - g["from_unix"] for g in lost)
        notes.append(f"{len(lost)} time(s) the supervisor's heartbeat did not reach hrc up although it was "
                     f"published ({sum(g['beats_missed'] for g in lost)} beats missed, longest "
                     f"{1000 * longest:.0f} ms): hrc up's own link or scheduling, or the router; robot_gw's "
                     "holds and rejections above judge whether the cell lost them too")
    late = [g for g in facts.heartbeat_gaps if not g.get("beats_missed") and not g.get("supervisor_restarted")
            and g.get("stamp_gap_s", 0.0) <= HEARTBEAT_GAP_S]
    if late:
        longest = max(g["to_unix"] - g["from_unix"] for g in late)
        notes.append(f"{len(late)} time(s) heartbeats reached hrc up late though stamped on time (longest "
                     f"wait {1000 * longest:.0f} ms): hrc up's own scheduling")
    return notes


def cpu_figures(health: dict[str, Health], baseline: dict[str, Health],
                restarts: dict[str, int]) -> dict[str, dict]:
    """Per service, between its health answers at RSI_ON and at the end: the process's CPU in cores,
    and each subscription's callback (its thread's CPU clock around every call: the part of the
    cycle Python runs on Zenoh's threads), from what the service measured itself."""
    out = {}
    for name, h in sorted(health.items()):
        b = baseline.get(name)
        if (b is None or restarts.get(name) or "process" not in h.cpu_s or "process" not in b.cpu_s
                or h.uptime_s <= b.uptime_s):
            continue  # not measured: no answer at RSI_ON, a restart since, or a sender without the field
        span = h.uptime_s - b.uptime_s
        callbacks = {}
        for k, v in sorted(h.cpu_s.items()):
            if k == "process":
                continue
            calls = h.calls.get(k, 0) - b.calls.get(k, 0)
            cpu = v - b.cpu_s.get(k, 0.0)
            callbacks[k] = {"cores": round(cpu / span, 4), "calls": calls,
                            "us_per_call": round(1e6 * cpu / calls, 1) if calls > 0 else None}
        out[name] = {"cores": round((h.cpu_s["process"] - b.cpu_s["process"]) / span, 4),
                     "span_s": round(span, 2), "callbacks": callbacks}
    return out


def build_summary(facts: RunFacts, latches: int = 0) -> dict:
    """The run's figures and problems, as plain data (the --summary JSON)."""
    fig = figures(facts)
    found = problems(facts, fig, latches)
    by_kind: dict[str, list[str]] = {}
    for p in found:
        by_kind.setdefault(p.kind, []).append(p.text)
    return {
        **fig,
        "counters": {name: dict(h.counters) for name, h in sorted(facts.health.items())},
        "cpu": cpu_figures(facts.health, facts.baseline, facts.restarts),
        "restarts": dict(facts.restarts),
        "events": list(facts.events),
        "refused": dict(facts.refusals),
        "problems": [p.text for p in found],
        "problems_by_kind": by_kind,
        "observer_notes": observer_notes(facts),
        "stopped_by": facts.stopped_by,
        "stopped_while": facts.phase if facts.stopped_by else None,
        "ran_s": None if facts.ran_s is None else round(facts.ran_s, 2),
        "recording": facts.recordings[-1] if facts.recordings else None,
        "recordings": list(facts.recordings),
        "run_dir": facts.run_dir,
        "wall_time_s": round(facts.wall_s, 1),
    }


def _or_not_measured(value: object, fmt: str = "{}") -> str:
    return NOT_MEASURED if value is None else fmt.format(value)


def _lat(d: dict | None) -> str:
    if d is None:
        return NOT_MEASURED
    return f"p50 {d['p50']:.3f} ms, p99 {d['p99']:.3f} ms, max {d['max']:.3f} ms"


def print_summary(s: dict) -> None:
    """The summary for a person."""
    from rich.console import Console
    from rich.table import Table

    con = Console()
    t = Table(title="hrc up: run summary", show_header=False)
    t.add_column("what")
    t.add_column("figure")
    if s.get("stopped_by"):
        ran = "before RSI_ON" if s.get("ran_s") is None else f"{s['ran_s']:.1f} s after RSI_ON"
        t.add_row("stopped", f"by {s['stopped_by']}, {ran} (while {s['stopped_while']})")
    t.add_row("RSI cycles", f"{s['cycles']} (counted by the {s['cycles_source']}; robot_gw replied to "
                            f"{s['replied_packets']})")
    ratio = s["on_time_ratio"]
    t.add_row("on-time ratio", NOT_MEASURED if ratio is None else
              f"{100 * ratio:.2f} % of cycles carried their own approved command")
    fresh = s.get("fresh_ratio")
    t.add_row("fresh ratio", NOT_MEASURED if fresh is None else
              f"{100 * fresh:.2f} % of cycles executed an approval of this or the previous state")
    if s.get("stalls") is not None:
        t.add_row("smoothness (robot's trace)",
                  f"{s['stalls']} stalls, commanded acceleration max {s.get('max_commanded_accel_mps2')} "
                  f"m/s^2 ({s.get('accel_over_limit', 0)} cycles over a_max), "
                  f"{s.get('braking_events')} braking events")
    timeouts = s["rsi_timeouts"]
    t.add_row("RSI timeout", NOT_MEASURED if timeouts is None else
              "[green]no[/green]" if timeouts == 0 else "[red]YES[/red]")
    t.add_row("late replies (robot side)", _or_not_measured(s["late_replies"]))
    if s.get("robot_skipped_cycles"):
        t.add_row("cycles the robot stand-in skipped (its host)", str(s["robot_skipped_cycles"]))
    t.add_row("reply latency (robot_gw)", _lat(s["reply_latency_ms"]))
    t.add_row("force-sample to reply (robot_gw)", _lat(s["e2e_latency_ms"]))
    m = s.get("motion") or {}
    if m:
        for what, figure in motion_rows(m, s.get("pullback_delay_s", m.get("pullback_delay_s"))):
            t.add_row(what, figure)
    sf = s["safety"]
    t.add_row("supervisor",
              f"approved {sf['approved']}, vetoed {sf['vetoed']}, scaled (caps/walls) {sf['scaled']}")
    walls = s.get("wall_events", [])
    if walls:
        t.add_row("wall events", "; ".join(f"{w['axis']} {w['zone']} at {w['t_s']:.1f} s" for w in walls[:6]))
    if s["restarts"]:
        t.add_row("restarts", ", ".join(f"{k} x{v}" for k, v in s["restarts"].items()))
    from hrc.cell.identify import rows as identify_rows  # --scenario identify

    for what, figure in identify_rows(s):
        t.add_row(what, figure)
    for what, figure in drill_rows(s):
        t.add_row(what, figure)
    t.add_row("recording", "see below" if s["recording"] else "none")
    con.print(t)
    # paths whole, outside the table (a table cuts them at the terminal's width)
    for what in ("run_dir", "recording"):
        if path := s.get(what):
            print(f"{what.replace('_', ' ')}: {path}")
    for path in s.get("plots") or ([s["plot"]] if s.get("plot") else []):
        print(f"plot: {path}")
    if s.get("observer_notes"):
        con.print("what hrc up itself missed (no problem of the cell):")
        for n in s["observer_notes"]:
            con.print(f"  - {n}")
    if s["problems"]:
        con.print("[yellow]what went wrong:[/yellow]")
        for p in s["problems"]:
            con.print(f"  - {p}")
    else:
        con.print("nothing went wrong.")


AT_REST = (f"below {settle.REST_SPEED_MPS * 1000:g} mm/s and {math.degrees(settle.REST_RATE_RAD_PER_S):g} "
           f"deg/s for {settle.REST_HOLD_S:g} s")
"""The one definition of "at rest" the summary uses (sim/settle.py), stated once in its table."""


def motion_rows(m: dict, pullback_delay_s: float | None = None) -> list[tuple[str, str]]:
    """The robot stand-in's motion as rows: peak speed and rotation rate, each release with its rest
    (one definition, AT_REST), the pullback delay where the scenario has a pull, the travel."""
    rows = [("peak TCP speed", f"{1000 * m.get('peak_speed_mps', 0):.0f} mm/s"
             + (f", peak rotation rate {m['peak_rate_deg_s']:.1f} deg/s" if "peak_rate_deg_s" in m else ""))]
    releases = m.get("releases", [])
    if releases:
        rows.append(("at rest means", AT_REST))
    for r in releases:
        start = f"from {r['speed_at_release_mm_s']:.0f} mm/s, {r['rate_at_release_deg_s']:.1f} deg/s"
        if r["rest_after_s"] is None:
            rest = (f"not at rest within {r['watched_s']:.1f} s (at the end {r['speed_at_end_mm_s']:.1f} "
                    f"mm/s, {r['rate_at_end_deg_s']:.2f} deg/s; moved {r['moved_mm']:.1f} mm, "
                    f"{r['moved_deg']:.2f} deg)")
        else:
            rest = (f"at rest after {r['rest_after_s']:.2f} s, coasting {r['coast_mm']:.1f} mm, "
                    f"{r['coast_deg']:.2f} deg; then drifted {r['drift_mm']:.2f} mm, "
                    f"{r['drift_deg']:.3f} deg")
        rows.append((f"release at {r['at_s']:.1f} s ({r['phase']})", f"{start}: {rest}"))
    if pullback_delay_s is not None:
        rows.append(("pullback delay", f"{pullback_delay_s:.2f} s from the pull to 1 mm off the wall"))
    xr = m.get("x_range_m")
    if xr:
        rows.append(("x travel", f"{1000 * xr[0]:+.0f} to {1000 * xr[1]:+.0f} mm from the start"))
    return rows


def _braking(b: dict | None) -> str:
    if not b:
        return "braking not measured"
    began, rest = b.get("braking_began_cycles"), b.get("at_rest_cycles")
    if began is None and rest is None:
        return f"from {1000 * b.get('speed_at_fault_mps', 0):.0f} mm/s: no braking seen"
    return (f"from {1000 * b.get('speed_at_fault_mps', 0):.0f} mm/s braking began after {began} cycle(s), "
            f"at rest after {rest} (budget {b.get('at_rest_budget_cycles')})")


def drill_rows(s: dict) -> list[tuple[str, str]]:
    """The fault drills of a run as table rows: what was done, and what the robot did (measured)."""
    rows = []
    for f in s.get("faults") or []:
        at = f"at {f['at_s']:.2f} s" if f.get("at_s") is not None else ""
        back = "not back" if f.get("back_after_s") is None else f"back after {f['back_after_s']:.2f} s"
        again = f.get("resumed_after_s")
        moving = "not moving again" if again is None else f"moving again after {again:.2f} s"
        rows.append((f"drill: kill -9 {f['service']} {at}".strip(),
                     f"{back}; {moving}; {_braking(f.get('braking'))}"))
    for f in s.get("sensor_faults") or []:
        what = f"drill: sensor {f.get('kind')} at {f.get('at_s', 0):.2f} s"
        rows.append((what, _braking(f.get("braking"))))
    for d in s.get("drills") or []:
        rows.append((f"drill at {d['at_s']:.2f} s", f"{d['command']} (exit {d['rc']})"))
    return rows
