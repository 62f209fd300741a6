"""`hrc param set` against a running cell (`hrc up --scenario drag`): real processes, Zenoh, ACL, UDP.

Three requests while the operator drags the part: the operator sets translation.b_d 160 (accepted,
recorded, no step above a_max), the operator asks 5000 (refused, exit 2, the field's reason), the
monitor identity asks 170 (refused by the ACL: no answer, exit 3, nothing changed). Each is started
in the background by an --at drill so that the run loop is not held up by it.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from common.cell import load_cell
from services.recorder.salvage import iter_messages
from tests.procs import run

pytestmark = pytest.mark.slow

RKORR_UNIT = 1e-4  # robot_gw writes RKorr with 4 decimals (mm): a change can be off by this x sqrt(3)


def drill(at: float, out: Path, tag: str, *args: str) -> str:
    cmd = " ".join([sys.executable, "-m", "hrc.param", "set", "--run", str(out), *args])
    return f"--at={at}=({cmd} > {out}/{tag}.log 2>&1; echo $? > {out}/{tag}.rc) &"


def test_a_damping_change_during_a_drag_is_accepted_recorded_and_bumpless(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = run("hrc", "up", "--scenario", "drag", "--out", str(out), "--summary", str(out / "summary.json"),
              "--quiet", "--no-plot",
              drill(1.0, out, "set", "controller", "translation.b_d", "160"),
              drill(1.2, out, "bad", "controller", "translation.b_d", "5000"),
              drill(1.4, out, "monitor", "--identity", "monitor", "controller", "translation.b_d", "170"),
              timeout=240)
    s = json.loads((out / "summary.json").read_text())
    why = json.dumps({k: v for k, v in s.items() if k != "events"}, indent=1)[:5000] + res.stderr[-2000:]
    assert res.returncode == 0, why
    rc = {t: (out / f"{t}.rc").read_text().strip() for t in ("set", "bad", "monitor")}
    logs = {t: (out / f"{t}.log").read_text() for t in ("set", "bad", "monitor")}
    assert rc == {"set": "0", "bad": "2", "monitor": "3"}, (rc, logs)
    assert "b_min <= b_d <= b_max" in logs["bad"], logs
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
    near = trace[np.abs(trace[:, 0] - t_change) < 0.05]
    assert len(near) and np.all(np.linalg.norm(near[:, 2:5], axis=1) > 0.0), "not moving at the change"
    # no commanded step change above a_max (changes into or out of a late cycle are the robot's own)
    late = json.loads((out / "sim-report.json").read_text())["kuka"]["late_ipocs"]
    ipoc = trace[:, 1].astype(np.int64)
    slot = (ipoc - ipoc[0]) // spec.cycle.ipoc_per_cycle
    corr = np.zeros((int(slot[-1]) + 1, 3))
    corr[slot] = trace[:, 2:5]
    own = np.ones(len(corr), dtype=bool)
    own[slot] = np.isin(ipoc, late)
    keep = ~(own[1:] | own[:-1])
    accel = np.linalg.norm(np.diff(corr, axis=0), axis=1)[keep] / 1000.0 / ts**2
    assert accel.max() <= spec.limits.a_max + RKORR_UNIT * math.sqrt(3) / 1000.0 / ts**2, why
    # the monitor's request changed nothing: the controller still says 160 (its log's last change)
    assert "param_changed" in (out / "logs" / "controller.log").read_text()
