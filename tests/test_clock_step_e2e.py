"""A supervisor restarted with its clock stepped back is followed at once (issue 16, attack 6).

The attack: the safety host's wall clock steps back an hour, then the supervisor restarts. Its
approvals used to carry an epoch taken from that clock, smaller than the last one robot_gw had
accepted, so robot_gw refused everything it sent as a duplicate and the robot never moved again.
Here only safety_walls runs under libfaketime (its own "host" clock, read from a file each
process start): the drill writes "-1h" into that file and kills the supervisor; `hrc up` restarts
it (0.5 s back-off) with the stepped clock. Judged by the robot's trace: it brakes, and moves
again within 1 s of the new supervisor's start; robot_gw followed a second supervisor run.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.test_cell_e2e import hrc_up, robots_own

pytestmark = pytest.mark.slow

LIBFAKETIME = Path("/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1")
KILL_AT_S = 3.0  # mid-drag
RESUME_WITHIN_S = 1.0  # after the restarted supervisor's first log line
STEP_BACK_S = 3600.0
NEEDS_FAKETIME = pytest.mark.skipif(
    not LIBFAKETIME.exists() or shutil.which("faketime") is None,
    reason="needs Debian's faketime (libfaketime) to step one process's clock; .ci/run installs it")


@NEEDS_FAKETIME
def test_supervisor_restarted_after_its_clock_stepped_back_resumes_motion(tmp_path: Path) -> None:
    clock = tmp_path / "safety-host-clock"
    clock.write_text("+0\n")
    wrap = (f"safety_walls=env LD_PRELOAD={LIBFAKETIME} FAKETIME_TIMESTAMP_FILE={clock} "
            "FAKETIME_DONT_FAKE_MONOTONIC=1")
    drill = f"echo -1h > {clock} && kill -9 $HRC_PID_SAFETY_WALLS"
    s = hrc_up(tmp_path, "--scenario", "drag", "--wrap", wrap, f"--at={KILL_AT_S}={drill}")
    run = tmp_path / "run"
    why = json.dumps({k: s.get(k) for k in ("problems", "drills", "events", "_out")}, indent=1)[-5000:]
    assert s["drills"] and s["drills"][0]["rc"] == 0, why

    # the attack happened: the restarted supervisor's log lines are stamped an hour back
    lines = [json.loads(x) for x in (run / "logs" / "safety_walls.log").read_text().splitlines()
             if x.startswith("{")]
    starts = [ln["t"] for ln in lines if ln.get("event") == "started"]
    assert len(starts) == 2 and starts[0] - starts[1] > 0.9 * STEP_BACK_S, (starts, why)

    trace = np.loadtxt(run / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    t = trace[:, 0]
    own = robots_own(run, trace)
    moving = np.linalg.norm(trace[:, 2:5], axis=1) > 1e-6
    kill = s["drills"][0]["done_unix"]
    before = moving[(t > kill - 0.5) & (t < kill)]
    assert before.mean() > 0.9, why  # it was dragging when the supervisor died
    at_rest = np.nonzero((t > kill) & ~moving & ~own)[0]
    assert len(at_rest), why  # it braked to rest meanwhile
    again = np.nonzero((t > t[at_rest[0]]) & moving)[0]
    assert len(again), f"the robot never moved again after the restart\n{why}"
    restarted = starts[1] + STEP_BACK_S  # the new run's start on the real clock (faketime's offset)
    assert kill < restarted < t[again[0]] < restarted + RESUME_WITHIN_S, (kill, restarted, t[again[0]], why)
    gw = s["counters"]["robot_gw"]
    assert gw["supervisor_epochs"] == 2, why  # robot_gw followed the new run (no duplicate lock-out)


@NEEDS_FAKETIME
def test_robot_gw_whose_clock_steps_back_still_brakes_on_the_ramp_when_the_supervisor_dies(
        tmp_path: Path) -> None:
    """robot_gw's wait for an approval is bounded on the monotonic clock: with the budget counted on
    the wall clock, a step back made it wait for the next approval without bound, and with the
    supervisor dead that was forever (no reply: RSITimeout, a stop without the ramp)."""
    clock = tmp_path / "robot-host-clock"
    clock.write_text("+0\n")
    wrap = (f"robot_gw=env LD_PRELOAD={LIBFAKETIME} FAKETIME_TIMESTAMP_FILE={clock} "
            "FAKETIME_CACHE_DURATION=1 FAKETIME_DONT_FAKE_MONOTONIC=1")
    s = hrc_up(tmp_path, "--scenario", "drag", "--wrap", wrap, f"--at=2.0=echo -1h > {clock}",
               "--at=4.0=kill -9 $HRC_PID_SAFETY_WALLS")
    why = json.dumps({k: s.get(k) for k in ("problems", "drills", "rsi_timeouts", "_out")}, indent=1)[-5000:]
    assert [d["rc"] for d in s["drills"]] == [0, 0], why
    assert s["rsi_timeouts"] == 0, why  # robot_gw kept answering: no RSITimeout
    trace = np.loadtxt(tmp_path / "run" / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    t, d = trace[:, 0], trace[:, 2:5]
    own = robots_own(tmp_path / "run", trace)  # the robot's own zero steps (late replies) left out
    kill = s["drills"][1]["done_unix"]
    after = (t > kill) & (t < kill + 1.0) & ~own
    speed = np.linalg.norm(d[after], axis=1)
    # dragging when the supervisor died (the median: a hold of robot_gw's, slowed by libfaketime on
    # every clock call, may dip the speed; what is tested is the braking after the kill)
    assert np.median(np.linalg.norm(d[(t > kill - 0.3) & (t < kill) & ~own], axis=1)) > 0.1, why
    # at rest within a second of the supervisor's death (hrc up restarts it, and the new one may
    # approve the operator's push again inside that second: rest is reached, not kept) ...
    assert (speed < 1e-6).any(), why
    assert np.abs(np.diff(speed)).max() < 0.04, why  # ... on the ramp (0.032 mm per cycle per cycle)
