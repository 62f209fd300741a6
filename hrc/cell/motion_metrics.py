"""How smooth the robot's motion was: figures from the robot stand-in's trace and robot_gw's counters.

Pure functions over plain data (the per-cycle trace of sim.cell, robot_gw's health counters, the
scenario's phase list), so ``hrc up``'s summary and the benchmarks say the same thing:

- ``fresh_ratio``: share of cycles whose reply carried an approval computed from that IPOC's state
  or the previous one (robot_gw's ``applied_same_ipoc`` + ``applied_previous_ipoc`` over packets);
- ``stalls``: zero steps between two moving cycles that go the same way (a hold inside a motion:
  a jolt; a reversal through zero on the ramp is not one);
- ``max_commanded_accel_mps2``: the largest change of the commanded translation step, over ts^2;
- ``braking_events``: times robot_gw started braking from motion (no approval covered the cycle);
- ``motion.pullback_delay_s``: from the start of the phase named "... pull back ..." to the
  commanded position 1 mm back from the furthest it reached after that start.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from common.cyclecheck import confirmation_cycles
from core.units import MM_PER_M

MOVING_MM = 1e-6  # a correction longer than this (mm per cycle) is motion
PULLBACK_MM = 1.0  # the pull has worked once the robot is this far off the wall
PULL_PHASE = "pull back"
# Columns of sim.cell's robot-trace.csv (sim.cell.TRACE_COLUMNS), read here without importing sim.
T_UNIX, D_XYZ, X_COL = 0, slice(2, 5), 8


def stalls(d_mm: np.ndarray) -> int:
    """Zero steps between two moving steps that go the same way (per-cycle translation, N x 3 mm).

    A reversal on the ramp passes through a zero step with neighbours pointing apart: that is the
    smoothest way to turn round, not a stall.
    """
    if len(d_mm) < 3:
        return 0
    moving = np.linalg.norm(d_mm, axis=1) > MOVING_MM
    same_way = np.einsum("ij,ij->i", d_mm[:-2], d_mm[2:]) > 0.0
    return int(np.count_nonzero(~moving[1:-1] & moving[:-2] & moving[2:] & same_way))


def commanded_accel(d_mm: np.ndarray, ts: float) -> np.ndarray:
    """Per cycle: norm of the change of the translation correction (mm), as m/s^2."""
    if len(d_mm) < 2:
        return np.zeros(0)
    return np.linalg.norm(np.diff(d_mm, axis=0), axis=1) / MM_PER_M / (ts * ts)


def pullback_delay(trace: np.ndarray, scenario: list[dict]) -> float | None:
    """Seconds from the pull's start to the commanded x 1 mm back from its furthest point, or None."""
    pull = next((p for p in scenario if PULL_PHASE in str(p.get("name", ""))), None)
    if pull is None or len(trace) == 0:
        return None
    t = trace[:, T_UNIX] - trace[0, T_UNIX]
    i0 = int(np.searchsorted(t, float(pull["start_s"])))
    x = trace[i0:, X_COL]
    if len(x) == 0:
        return None
    back = np.maximum.accumulate(x) - x
    hit = np.nonzero(back >= PULLBACK_MM)[0]
    if len(hit) == 0:
        return None
    return round(float(t[i0 + int(hit[0])] - float(pull["start_s"])), 4)


def motion_figures(trace: np.ndarray | None, counters: dict, scenario: list[dict], ts: float) -> dict:
    """The smoothness figures of one run (see the module doc); a key is None where nothing was measured."""
    packets = int(counters.get("packets", 0)) - confirmation_cycles(counters)  # not the start-up check
    fresh = int(counters.get("applied_same_ipoc", 0)) + int(counters.get("applied_previous_ipoc", 0))
    out: dict = {
        "fresh_ratio": round(fresh / packets, 5) if packets > 0 else None,
        "braking_events": int(counters["braking_events"]) if "braking_events" in counters else None,
        "stalls": None,
        "max_commanded_accel_mps2": None,
        "pullback_delay_s": None,
    }
    if trace is None or len(trace) == 0:
        return out
    d = trace[:, D_XYZ]
    acc = commanded_accel(d, ts)
    out["stalls"] = stalls(d)
    out["max_commanded_accel_mps2"] = round(float(acc.max()), 3) if len(acc) else 0.0
    out["commanded_accel_p99_mps2"] = round(float(np.percentile(acc, 99)), 3) if len(acc) else 0.0
    out["pullback_delay_s"] = pullback_delay(trace, scenario)
    return out


def read_trace(path: Path) -> np.ndarray | None:
    """robot-trace.csv as an array, or None if there is none (a real robot, a failed start)."""
    if not path.exists():
        return None
    try:
        with warnings.catch_warnings():  # a header and no row (the robot never cycled) is no trace,
            warnings.simplefilter("error", UserWarning)  # not a numpy warning on hrc up's stderr
            return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError, UserWarning):
        return None


def add_to_summary(summary: dict, run_dir: Path, counters: dict, sim_report: dict, *, ts: float) -> None:
    """Put the figures next to the summary's own keys (pullback delay under ``motion``); ``ts`` is the
    run's cycle (the cell spec's)."""
    scenario = sim_report.get("scenario", [])
    fig = motion_figures(read_trace(run_dir / "robot-trace.csv"), counters, scenario, ts)
    delay = fig.pop("pullback_delay_s")
    summary.update(fig)
    kuka = sim_report.get("kuka", {})
    if "accel_over_limit" in kuka:
        summary["accel_over_limit"] = int(kuka["accel_over_limit"])
    motion = summary.setdefault("motion", {})
    if any(PULL_PHASE in str(p.get("name", "")) for p in sim_report.get("scenario", [])):
        motion["pullback_delay_s"] = delay


WINDOW_CYCLES = 500  # cycles after a fault looked at for its braking
REST_RUN_CYCLES = 10  # zero steps in a row that mean the robot is at rest


def braking_after(trace: np.ndarray | None, t_unix: float, ts: float, a_max: float) -> dict:
    """How the robot braked after a fault at ``t_unix`` (from the trace of what it was told to do).

    ``braking_began_cycles``: cycles from the fault to the first step shorter than the one before;
    ``at_rest_cycles``: to the first zero step; ``at_rest_budget_cycles``: v / a_max + 3 cycles for
    the speed at the fault; ``max_accel_mps2``: the largest commanded acceleration until rest.
    """
    if trace is None or len(trace) == 0:
        return {}
    t = trace[:, T_UNIX]
    i0 = int(np.searchsorted(t, t_unix))
    seg = trace[max(0, i0 - 1):i0 + WINDOW_CYCLES, D_XYZ]
    if len(seg) < 2:
        return {}
    n = np.linalg.norm(seg, axis=1)
    speed = float(n[0]) / MM_PER_M / ts
    out: dict = {"speed_at_fault_mps": round(speed, 4),
                 "at_rest_budget_cycles": int(np.ceil(speed / a_max / ts)) + 3}
    zero = n <= MOVING_MM
    # at rest: the first zero step of a run of REST_RUN_CYCLES zero steps (an isolated zero step is a
    # reply the robot got late, not rest); braking began: the first shorter step that is not one
    rest_at = next((i for i in range(1, len(n)) if zero[i:i + REST_RUN_CYCLES].all()
                    and len(n) - i >= min(REST_RUN_CYCLES, len(n) - 1)), None)
    began = next((i for i in range(1, len(n)) if n[i] < n[i - 1] - MOVING_MM
                  and (not zero[i] or i == rest_at)), None)
    out["braking_began_cycles"] = began
    out["at_rest_cycles"] = rest_at
    rest = [rest_at - 1] if rest_at is not None else []
    end = (int(rest[0]) + 2) if rest else len(seg)
    acc = commanded_accel(seg[:end], ts)
    out["max_accel_mps2"] = round(float(acc.max()), 3) if len(acc) else 0.0
    return out
