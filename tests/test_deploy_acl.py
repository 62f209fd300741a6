"""The cell's access control and restarts, for real: `hrc up` runs the deploy router configuration
(TLS, user and password on every link, the access-control list on the router and on every peer),
rogue nodes try to make the robot move, and services are killed and restarted one by one.

What the robot did is read from the KUKA stand-in's own per-cycle trace (the corrections it was
sent), what robot_gw took from its counters.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from common.procs import free_port
from core.units import MM_PER_M
from sim.cell import read_trace
from tests import rogue
from tests.procs import REPO, env, start, stop

pytestmark = pytest.mark.slow

# Under attack: five rogue processes (two forging 500 messages/s over TLS) share the machine's 2 cores
# with the cell; the >= 99 % figure without them is bench/RESULTS.md's, not a timed test.
ON_TIME_FLOOR_UNDER_ATTACK = 0.30  # commands flow at all: a floor a loaded machine always meets
# problems that say the cell did not work, not what load alone causes (hrc/cell/summary.py's kinds)
FUNCTIONAL_PROBLEMS = {"health", "refused", "crash", "restart", "rsi_timeout", "no_report", "no_cycles",
                       "input"}
STEP_EPS_MM = 1e-9
BRAKE_WITHIN_CYCLES = 4  # the approvals' horizon is 3 cycles; a kill lands anywhere in a cycle
ROGUE_SECONDS = 90.0  # a cap: the test stops them (SIGTERM) once hrc up is done


def hrc_up_popen(out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "hrc", "up", "--out", str(out), "--summary", str(out / "summary.json"),
         "--quiet", "--no-plot", *args],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def finish(proc: subprocess.Popen, out: Path, timeout: float = 150.0) -> dict:
    try:
        log, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        log, _ = proc.communicate()
    assert (out / "summary.json").exists(), log
    s = json.loads((out / "summary.json").read_text())
    s["_rc"], s["_log"] = proc.returncode, log[-3000:]
    return s


def wait_for(path: Path, timeout: float = 90.0) -> None:  # a loaded machine makes certificates slowly
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def test_rogues_never_move_the_robot_and_the_legitimate_cell_runs_clean(tmp_path: Path, cell: str) -> None:
    out = tmp_path / "run"
    extra = f"tls/127.0.0.1:{free_port()}"  # a second router listener, for the rogues
    up = hrc_up_popen(out, "--cell", cell, "--scenario", "push", "--router-listen", extra)
    rogues = {}
    try:
        wait_for(out / "zenoh" / "monitor.json5")
        for kind in rogue.KINDS:
            rogues[kind] = start("tests.rogue", "--kind", kind, "--zenoh-dir", str(out / "zenoh"),
                                 "--pki", str(out / "pki"), "--connect", extra, "--cell", cell,
                                 "--duration", str(ROGUE_SECONDS), "--report", str(tmp_path / f"{kind}.json"))
        s = finish(up, out)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
        logs = {k: stop(p, timeout=15) for k, p in rogues.items()}
    reports = {k: json.loads((tmp_path / f"{k}.json").read_text()) for k in rogue.KINDS}
    why = json.dumps({"reports": reports, "problems": s["problems"], "log": s["_log"],
                      "rogue_stderr": {k: v[2][-500:] for k, v in logs.items()}}, indent=1)

    # no credentials, a cell certificate but no password, a wrong password: the session never opens
    for kind in ("anonymous", "no_password", "wrong_password"):
        r = reports[kind]
        assert not r["opened"] and r["open_failures"] >= 3 and r["states_seen"] == 0, why
    # the monitor's credentials: it may watch (it saw the robot's state) and it tried hard ...
    mon, peer = reports["monitor"], reports["monitor_peer"]
    assert mon["opened"] and mon["states_seen"] > 100 and mon["puts"] > 200, why
    # ... and as a peer with the monitor's server certificate the services linked to it directly, where
    # their own ACLs know no "monitor.server": it is nobody there, not even a reader (no state, so no
    # IPOC to forge an approval for)
    assert peer["opened"] and peer["max_peers"] >= 4 and peer["states_seen"] == 0, why
    # the supervisor's user name and real password on the monitor's certificate: the session opens
    # (TLS and the password are each valid) but the pair is nobody: it may not even watch
    forged = reports["forged"]
    assert forged["opened"] and forged["states_seen"] == 0 and forged["statuses_seen"] == 0, why

    # robot_gw took no more commands than the supervisor published (the rogues' thousands never came)
    gw, sup = s["counters"]["robot_gw"], s["counters"]["safety_walls"]
    assert gw["commands_received"] <= sup.get("approved", 0) + sup.get("vetoed", 0), why
    assert gw["malformed_commands"] == 0, why
    # and the robot never made the rogues' sideways step: the push is along x only
    trace = read_trace(out / "robot-trace.csv")
    assert np.abs(trace[:, 3]).max() < 0.1 * rogue.ROGUE_STEP_M * MM_PER_M, why
    # the legitimate cell ran clean
    assert s["_rc"] == 0 and s["rsi_timeouts"] == 0, why
    assert not FUNCTIONAL_PROBLEMS & set(s["problems_by_kind"]), why
    assert s["cycles"] > 1000 and s["on_time_ratio"] >= ON_TIME_FLOOR_UNDER_ATTACK, why
    assert np.abs(trace[:, 2]).max() > 0.05, why  # while the operator's push did move it along x


def moving(trace: np.ndarray, t0: float, t1: float) -> int:
    t = trace[:, 0]
    sel = (t >= t0) & (t < t1)
    return int((np.linalg.norm(trace[sel, 2:5], axis=1) > STEP_EPS_MM).sum())


def test_each_service_killed_and_restarted_in_turn_the_robot_brakes_then_recovers(
        tmp_path: Path, cell: str) -> None:
    out = tmp_path / "run"
    # soak: push 1 s, release 2 s, reverse 1 s, release 2 s per 6 s round; kill during each push
    kills = [("sensor_gw", 1.7), ("controller", 7.7), ("safety_walls", 13.7), ("recorder", 19.7),
             ("robot_gw", 25.7)]
    args = ["--cell", cell, "--scenario", "soak", "--duration", "30"]
    for name, at in kills:
        args += ["--kill", f"{name}@{at}"]
    s = finish(hrc_up_popen(out, *args), out, timeout=170.0)
    why = json.dumps({k: v for k, v in s.items() if k not in ("motion", "events")}, indent=1)
    faults = {f["service"]: f for f in s["faults"]}
    assert set(faults) == {n for n, _ in kills}, why
    trace = read_trace(out / "robot-trace.csv")
    for name in ("sensor_gw", "controller", "safety_walls"):
        f = faults[name]
        t_kill, back = f["killed_at_unix"], f["back_after_s"]
        assert back is not None, why  # restarted and alive again
        # it was moving when the service died (of the 50 cycles before; a floor load cannot break)
        assert moving(trace, t_kill - 0.2, t_kill) >= 5, why
        # it braked on the ramp: from within the approvals' horizon to rest within v / a_max + 3 cycles
        b = f["braking"]
        assert b["braking_began_cycles"] is not None and b["braking_began_cycles"] <= BRAKE_WITHIN_CYCLES, why
        assert b["at_rest_cycles"] is not None and b["at_rest_cycles"] <= b["at_rest_budget_cycles"], why
        # nothing moved from then until the service was back (no motion an approval did not cover)
        # (hrc up's own view of the token can come a few ms after the cell's: the robot may resume
        # before hrc up sees the service back, never before the cell does)
        resumed = f.get("resumed_after_s") or back
        held_from = t_kill + b["at_rest_cycles"] * 0.004 + 0.002
        assert moving(trace, held_from, t_kill + min(back, resumed)) == 0, why
        # and the cell recovered: motion again once it was back, without a jump
        assert f.get("resumed_after_s") is not None and f["resumed_after_s"] >= back - 0.05, why
        assert f["resume_step_change_mm"] <= 1.0, why
    # the recorder is not in the cycle: its absence does not stop the robot; it came back
    assert faults["recorder"]["back_after_s"] is not None, why
    # robot_gw down: no replies, so the robot stops with an RSI timeout, as a real KUKA does
    t_gw = faults["robot_gw"]["killed_at_unix"]
    assert s["rsi_timeouts"] == 1 and moving(trace, t_gw, t_gw + 100.0) <= 1, why
    assert s["restarts"].get("robot_gw", 0) <= 1, why
    for name in ("sensor_gw", "controller", "safety_walls", "recorder"):
        assert s["restarts"].get(name) == 1, why
