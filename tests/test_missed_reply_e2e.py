"""A missed reply costs the robot's own zero step and nothing more (issue 16, attack 4 and 5).

The attack: robot_gw frozen (SIGSTOP) for about 8 ms, six times during a drag. The robot (the
stand-in, HOLDON=0) applies a zero correction for each cycle whose reply came late, and counts it in
<Delay D>. Before, robot_gw then went on at the full step (a second jolt, up to 38 m/s^2, 12 step
changes over a_max for 6 freezes), counted the discarded steps in its commanded sum, and answered
every packet queued while it was frozen. Judged by what the robot executed (its trace): every
step change over a_max is a change into a cycle the robot missed, never out of one; robot_gw
learnt of each miss from the robot (the IPOC gap, <Delay D>); the queued packets were dropped,
not answered.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.limits import A_MAX_MPS2
from hrc.cell.motion_metrics import commanded_accel
from sim.cell import read_trace
from tests.test_cell_e2e import ACCEL_TOLERANCE, hrc_up

pytestmark = pytest.mark.slow

TS = 0.004
IPOC_STEP = 4
FREEZE = "kill -STOP $HRC_PID_ROBOT_GW; sleep 0.008; kill -CONT $HRC_PID_ROBOT_GW"
FREEZES_AT = (2.0, 2.6, 3.2, 3.8, 4.4, 5.0)  # mid-drag (the push holds from 1.0 s to 8.0 s)
MOVING_MM = 1e-6


def test_six_freezes_of_robot_gw_mid_drag_cost_one_step_change_each_at_most(tmp_path: Path) -> None:
    s = hrc_up(tmp_path, "--scenario", "drag", *(f"--at={t}={FREEZE}" for t in FREEZES_AT))
    why = json.dumps({k: s.get(k) for k in ("problems", "drills", "late_replies", "counters", "_out")},
                     indent=1)[-6000:]
    assert s["_rc"] in (0, 1), why  # 1: the late replies are listed as problems, as they should be
    assert len(s["drills"]) == len(FREEZES_AT) and all(d["rc"] == 0 for d in s["drills"]), why
    trace = read_trace(tmp_path / "run" / "robot-trace.csv")
    d = trace[:, 2:5]  # what the robot executed each cycle, mm
    ipoc = trace[:, 1]
    zero = np.linalg.norm(d, axis=1) <= MOVING_MM
    over = np.nonzero(commanded_accel(d, TS) > A_MAX_MPS2 + ACCEL_TOLERANCE)[0]  # change from row i to i+1
    into_missed = [i for i in over if zero[i + 1] or ipoc[i + 1] - ipoc[i] > IPOC_STEP]
    assert list(over) == into_missed, (f"step changes over a_max out of a missed cycle (robot_gw's own "
                                       f"jolt) at rows {sorted(set(over) - set(into_missed))}\n{why}")
    gw = s["counters"]["robot_gw"]
    missed = int(s["late_replies"] or 0)
    assert missed >= len(FREEZES_AT), why  # the freezes did make the robot miss replies
    assert len(over) <= missed + gw.get("ipoc_missed_cycles", 0), why
    # robot_gw learnt of each missed cycle from the robot: an IPOC gap (the packets it dropped while
    # frozen) or a rise of <Delay D> beyond the gap (its last reply came too late)
    assert gw["ipoc_gaps"] + gw["replies_dropped_by_robot"] >= len(FREEZES_AT), why
    assert gw["stale_dropped"] >= 1, why  # packets queued while frozen: dropped, not answered ...
    kuka = json.loads((tmp_path / "run" / "sim-report.json").read_text())["kuka"]
    # ... so the robot got at most one reply per freeze for an IPOC it had passed: the newest packet's,
    # when robot_gw woke after that packet's deadline too (answered: it might still be in time)
    assert kuka["stale_replies"] <= len(FREEZES_AT), kuka
    moving = ~zero
    assert moving[len(moving) // 3: len(moving) // 2].mean() > 0.9, why  # it was a drag in motion
