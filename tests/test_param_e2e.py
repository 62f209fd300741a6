"""`hrc param set` against a running cell (`hrc up --scenario drag`): real processes, Zenoh, ACL, UDP.

While the operator drags the part, the operator sets translation.b_d 160 (started by an --at drill
in the background, so that the run loop is not held up): accepted, recorded, no step above a_max.
Then, the cell still up: the monitor identity asks 170 (the ACL drops it: no answer, exit 3), the
operator asks 5000 (refused, exit 2, the field's reason), and a get still reads 160.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from common.cell import load_cell
from recording import iter_messages
from tests.procs import run, start

pytestmark = pytest.mark.slow

RKORR_UNIT = 1e-4  # robot_gw writes RKorr with 4 decimals (mm): a change can be off by this x sqrt(3)
WAIT_S = 120.0  # a ceiling for the background request, not a floor


def test_a_damping_change_during_a_drag_is_accepted_recorded_and_bumpless(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cmd = " ".join([sys.executable, "-m", "hrc.tools.param", "set", "--run", str(out), "controller",
                    "translation.b_d", "160"])
    rc_file = f"{out}/set.rc"
    # the drag pushes from 0.5 s to 8 s; the set at 2 s: the robot is moving by then, and the
    # request (a new process) lands before 8 s even on a loaded machine. --duration keeps the cell
    # up (at rest) for the requests after it; the test stops it once they are done
    up = start("hrc", "up", "--scenario", "drag", "--duration", "150", "--out", str(out), "--summary",
               str(out / "summary.json"), "--quiet", "--no-plot",
               f"--at=2.0=({cmd} > {out}/set.log 2>&1; echo $? > {rc_file}.tmp; mv {rc_file}.tmp {rc_file})"
               " &")
    try:
        deadline = time.monotonic() + WAIT_S
        while not (out / "set.rc").exists() and up.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert (out / "set.rc").exists(), "the background hrc param set never finished"
        assert (out / "set.rc").read_text().strip() == "0", (out / "set.log").read_text()
        monitor = run("hrc.tools.param", "set", "--run", str(out), "--identity", "monitor", "controller",
                      "translation.b_d", "170", timeout=150)
        bad = run("hrc.tools.param", "set", "--run", str(out), "controller", "translation.b_d", "5000",
                  timeout=150)
        got = run("hrc.tools.param", "get", "--run", str(out), "controller", "translation.b_d", timeout=150)
        listed = run("hrc", "param", "list", "--run", str(out), "controller", timeout=150)
        up.send_signal(signal.SIGTERM)  # done: the cell stops as at the end of a run, summary written
    finally:
        _, stderr = up.communicate(timeout=300)
    assert monitor.returncode == 3, monitor.stderr
    assert bad.returncode == 2 and "b_min <= b_d <= b_max" in bad.stderr, bad.stderr
    assert got.returncode == 0 and got.stdout.strip() == "160", got.stdout + got.stderr  # up; 170 not set
    assert listed.returncode == 0 and "translation.b_d = 160" in listed.stdout, listed.stdout + listed.stderr
    s = json.loads((out / "summary.json").read_text())
    why = json.dumps({k: v for k, v in s.items() if k != "events"}, indent=1)[:5000] + stderr[-2000:]
    assert up.returncode in (0, 128 + signal.SIGTERM), why
    # accepted once, listed in the summary, recorded in the MCAP file
    changes = s["parameter_changes"]
    assert [(c["name"], c["old"], c["new"]) for c in changes] == [("translation.b_d", 120.0, 160.0)], why
    topics = [ch.topic for rec in s["recordings"] for ch, _, _ in iter_messages(rec)]
    assert any(t.endswith("controller/param/change") for t in topics), topics
    # during the drag: the robot was moving when the change was made
    spec = load_cell(out / "cell.yaml")
    ts = spec.cycle.cycle_s
    trace = np.loadtxt(out / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    t_change = changes[0]["stamp_ns"] / 1e9
    late = json.loads((out / "sim-report.json").read_text())["kuka"]["late_ipocs"]
    ipoc = trace[:, 1].astype(np.int64)
    near = trace[(np.abs(trace[:, 0] - t_change) < 0.05) & ~np.isin(ipoc, late)]  # not the robot's own zeros
    assert len(near) and np.all(np.linalg.norm(near[:, 2:5], axis=1) > 0.0), "not moving at the change"
    # no commanded step change above a_max (changes into or out of a late cycle are the robot's own)
    slot = (ipoc - ipoc[0]) // spec.cycle.ipoc_per_cycle
    corr = np.zeros((int(slot[-1]) + 1, 3))
    corr[slot] = trace[:, 2:5]
    own = np.ones(len(corr), dtype=bool)
    own[slot] = np.isin(ipoc, late)
    keep = ~(own[1:] | own[:-1])
    accel = np.linalg.norm(np.diff(corr, axis=0), axis=1)[keep] / 1000.0 / ts**2
    assert accel.max() <= spec.limits.a_max + RKORR_UNIT * math.sqrt(3) / 1000.0 / ts**2, why
    # one change in the controller's log too (the monitor's and the refused request changed nothing)
    assert (out / "logs" / "controller.log").read_text().count('"param_changed"') == 1
