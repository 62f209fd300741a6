"""The whole cell as separate processes over real Zenoh and real UDP: `hrc up` and fault drills.

Each test runs `hrc up` as a user would and reads its JSON summary and the robot stand-in's own
per-cycle trace (what the robot was told to do, cycle by cycle).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.limits import A_MAX_MPS2
from recording import iter_messages
from sim.cell import read_trace
from tests.procs import run

pytestmark = pytest.mark.slow

# These tests check what the cell does (it runs the scenario, holds on a fault, resumes without a
# jump), not how punctually: the on-time ratio, late replies and latency are the summary's and the
# benchmarks' figures (goal >= 99.9 % on time: bench/RESULTS.md). Where a test needs commands to flow
# at all, it asks for a floor a loaded 2-core machine always meets (a pipeline that is broken, not
# slow, gives 0 %).
ON_TIME_FLOOR = 0.3
# Problems that say the cell did not work (hrc/cell/summary.py), as opposed to what a loaded machine's
# scheduling alone can cause: timing, the sensor's silences, a recorder's writer falling behind
FUNCTIONAL_PROBLEMS = {"health", "refused", "crash", "restart", "rsi_timeout", "no_report", "no_cycles",
                       "input"}
CYCLE_LIMIT_MM = 1.0  # one cycle's limit: 250 mm/s x 4 ms
BRAKE_WITHIN_CYCLES = 4
ACCEL_TOLERANCE = 0.05  # m/s^2: the rounding of corrections to 4 decimals of a mm
RAMP_STEP_MM = A_MAX_MPS2 * 0.004**2 * 1000.0  # the cell's a_max * ts^2: 0.032 mm


def robots_own(run: Path, trace: np.ndarray) -> np.ndarray:
    """Rows of cycles whose reply the robot got late: a zero step it made itself (HOLDON=0), named in
    the stand-in's report; neither the gateway's braking nor rest."""
    late = json.loads((run / "sim-report.json").read_text())["kuka"]["late_ipocs"]
    return np.isin(trace[:, 1].astype(np.int64), np.asarray(late, dtype=np.int64))


def hrc_up(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "run"
    res = run("hrc", "up", "--out", str(out), "--summary", str(out / "summary.json"), "--quiet", *args,
              timeout=180)
    assert (out / "summary.json").exists(), res.stdout + res.stderr
    summary = json.loads((out / "summary.json").read_text())
    summary["_rc"] = res.returncode
    summary["_out"] = res.stdout + res.stderr
    return summary


def test_default_scenario_runs_with_no_timeout_and_reports_its_figures(tmp_path: Path) -> None:
    s = hrc_up(tmp_path)
    why = json.dumps({k: v for k, v in s.items() if k != "events"}, indent=1)
    assert s["_rc"] == 0, why
    assert s["rsi_timeouts"] == 0, why
    assert s["late_replies"] is not None and s["cycles"] > 3500 and s["replied_packets"] == s["cycles"], why
    assert s["on_time_ratio"] >= ON_TIME_FLOOR, why
    for key in ("reply_latency_ms", "e2e_latency_ms"):
        assert set(s[key]) == {"p50", "p99", "max"} and 0 < s[key]["p50"] <= s[key]["p99"] <= s[key]["max"]
    assert not FUNCTIONAL_PROBLEMS & set(s["problems_by_kind"]), why
    # the sensor stand-in streams on after the robot's run until the last health answer: its own stop
    # is no silence of the run's (every default run used to list one)
    run_dir = Path(s["run_dir"])
    robot_done = (run_dir / "sim-report.json").stat().st_mtime
    events = [json.loads(line) for line in (run_dir / "logs" / "sensor_gw.log").read_text().splitlines()
              if line.startswith("{")]
    stop_silences = [e for e in events if e.get("event") == "silence"
                     and robot_done <= e["t"] < s["health_at_unix"]]
    assert not stop_silences, why
    assert "sim cell: robot run over, report written" in (run_dir / "logs" / "sim.log").read_text()
    if s["problems"]:
        print("NOTE: problems of a loaded machine:", s["problems"])
    # the scenario's wall approach: into the zone between the walls, never past the outer wall
    assert any(e["axis"] == "x" and e["zone"] == "between" for e in s["wall_events"]), why
    assert 0.30 < s["motion"]["x_range_m"][1] < 0.40, why
    assert s["motion"]["peak_speed_mps"] <= 0.25 * 1.05, why
    stops = [st for st in s["motion"]["stops"] if st["phase"] == "release"]
    assert stops and stops[0]["stop_time_s"] is not None, why
    # a recording that holds every kind of message, and its plot
    rec = Path(s["recording"])
    topics = {"/".join(ch.topic.split("/")[-2:]) for ch, _, _ in iter_messages(rec)}
    for t in ("ft/wrench", "robot/state", "controller/command", "safety/approved", "safety/status"):
        assert t in topics, topics
    assert Path(s["plot"]).stat().st_size > 10_000


def moving_after(trace: np.ndarray, t0: float, t1: float) -> int:
    """Cycles in [t0, t1) whose correction moved the robot."""
    t = trace[:, 0]
    sel = (t >= t0) & (t < t1)
    return int((np.linalg.norm(trace[sel, 2:5], axis=1) > 1e-9).sum())


@pytest.mark.parametrize("victim", ["controller", "safety_walls", "sensor_gw"])
def test_kill_9_during_motion_brakes_to_rest_on_the_ramp_and_resumes_without_a_jump(
        tmp_path: Path, victim: str) -> None:
    s = hrc_up(tmp_path, "--scenario", "drag", "--kill", f"{victim}@3")
    why = json.dumps({k: v for k, v in s.items() if k not in ("events", "motion")}, indent=1)
    assert s["rsi_timeouts"] == 0, why
    (f,) = s["faults"]
    assert f["service"] == victim and s["restarts"].get(victim) == 1, why
    trace = read_trace(Path(s["run_dir"]) / "robot-trace.csv")
    # it was moving when killed (the drag pushes from 0.5 s to 8 s)
    # of the 50 cycles before the kill, enough to say it was moving (a floor load cannot break)
    assert moving_after(trace, f["killed_at_unix"] - 0.2, f["killed_at_unix"]) >= 5, why
    # braking, not a zero step: it begins within the approvals' horizon (3 cycles; the kill lands
    # anywhere in a cycle), the robot is at rest within v / a_max + 3 cycles, never a step change over
    # a_max * ts^2 (a reply the robot got late, or a cycle the stand-in skipped when its host stalled
    # it, is a zero step the robot made itself: allowed for, counted)
    b = f["braking"]
    own_zero_steps = s["late_replies"] + s["robot_skipped_cycles"]
    assert b["braking_began_cycles"] is not None and b["braking_began_cycles"] <= BRAKE_WITHIN_CYCLES, why
    assert b["at_rest_cycles"] is not None and b["at_rest_cycles"] <= b["at_rest_budget_cycles"], why
    if own_zero_steps == 0:
        assert b["max_accel_mps2"] <= A_MAX_MPS2 + ACCEL_TOLERANCE, why
        assert s["accel_over_limit"] == 0, why
    assert s["accel_over_limit"] <= 2 * own_zero_steps, why
    assert s["motion"]["x_range_m"][1] < 0.40, why  # never past the outer wall
    assert f["back_after_s"] is not None and f["resumed_after_s"] >= f["back_after_s"] - 0.05, why
    # from rest, on the ramp (0.032 mm per cycle), without a jump
    assert f["resume_first_step_mm"] <= RAMP_STEP_MM + 1e-4, why
    if own_zero_steps == 0:
        assert f["resume_step_change_mm"] <= RAMP_STEP_MM + 1e-4, why


def test_kill_9_of_the_recorder_goes_unnoticed_and_its_file_is_salvaged(tmp_path: Path) -> None:
    s = hrc_up(tmp_path, "--scenario", "drag", "--kill", "recorder@3")
    why = json.dumps({k: v for k, v in s.items() if k not in ("events", "motion")}, indent=1)
    assert s["rsi_timeouts"] == 0 and s["on_time_ratio"] >= ON_TIME_FLOOR, why
    (f,) = s["faults"]
    # it kept moving well past the 3 cycles in which a kill in the cycle's path holds it (a later
    # hold, e.g. a sensor stall on a loaded machine, is not the recorder's doing)
    assert f["moving_cycles_after_kill"] > 50, why
    (salv,) = s["salvaged"]
    assert salv["messages"] > 1000, why
    n = sum(1 for _ in iter_messages(Path(salv["salvaged"])))
    assert n == salv["messages"]


def test_kill_9_of_robot_gw_stops_the_robot_with_an_rsi_timeout(tmp_path: Path) -> None:
    s = hrc_up(tmp_path, "--scenario", "drag", "--kill", "robot_gw@3")
    why = json.dumps({k: v for k, v in s.items() if k not in ("events", "motion")}, indent=1)
    assert s["_rc"] != 0 and s["rsi_timeouts"] == 1, why
    assert any("RSITimeout" in p for p in s["problems"]), why
    trace = read_trace(Path(s["run_dir"]) / "robot-trace.csv")
    t_kill = s["faults"][0]["killed_at_unix"]
    assert moving_after(trace, t_kill, t_kill + 100.0) <= 1, why  # no reply, no motion
    assert trace[-1, 0] - t_kill < 0.8, why  # stopped 100 cycles (0.4 s) after the kill, not later
