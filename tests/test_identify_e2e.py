"""`hrc up --scenario identify` end to end: the five services, the stand-ins, real Zenoh and UDP.

The stand-in robot carries a load the cell spec does not know (43.5 kg at (0.01, -0.02, 0.15) m
against the spec's 40 kg at (0, 0, 0.12)); the controller runs core.identify through the supervisor.
The motion is judged from the robot stand-in's own per-cycle trace, here, not from the summary.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from common.cell import load_cell
from core.walls import orientation_coordinates
from recording import iter_messages
from tests.procs import run

pytestmark = pytest.mark.slow

TRUE_MASS = 43.5
TRUE_COM = (0.01, -0.02, 0.15)
RKORR_UNIT = 1e-4  # robot_gw writes RKorr with 4 decimals (mm, deg): a change can be off by this x sqrt(3)


def hrc_up(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "run"
    res = run("hrc", "up", "--scenario", "identify", "--out", str(out), "--summary",
              str(out / "summary.json"), "--quiet", "--no-plot", *args, timeout=400)
    assert (out / "summary.json").exists(), res.stdout + res.stderr
    s = json.loads((out / "summary.json").read_text())
    s["_rc"] = res.returncode
    s["_out"] = res.stdout + res.stderr
    return s


def commanded_changes(run_dir: Path, ts: float, ipoc_per_cycle: int) -> tuple[np.ndarray, np.ndarray]:
    """Per cycle of robot-trace.csv (RKorr, mm and deg): the change of the correction over ts^2,
    translation (m/s^2) and A B C (rad/s^2), leaving out the changes into and out of a cycle the
    robot decided itself (a late reply or a cycle the stand-in skipped: zero correction)."""
    trace = np.loadtxt(run_dir / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    late_ipocs = json.loads((run_dir / "sim-report.json").read_text())["kuka"]["late_ipocs"]
    ipoc = trace[:, 1].astype(np.int64)
    slot = (ipoc - ipoc[0]) // ipoc_per_cycle
    corr = np.zeros((int(slot[-1]) + 1, 6))
    corr[slot] = trace[:, 2:8]
    own = np.ones(len(corr), dtype=bool)  # the robot's own zero
    own[slot] = np.isin(ipoc, late_ipocs)
    keep = ~(own[1:] | own[:-1])
    change = np.diff(corr, axis=0)[keep]
    return (np.linalg.norm(change[:, :3], axis=1) / 1000.0 / ts**2,
            np.radians(np.linalg.norm(change[:, 3:], axis=1)) / ts**2)


def test_identify_finds_the_load_the_spec_does_not_know(tmp_path: Path) -> None:
    target = tmp_path / "identified-cell.yaml"
    s = hrc_up(tmp_path, "--sim-payload", "43.5,0.01,-0.02,0.15", "--write-payload", str(target))
    why = json.dumps({k: v for k, v in s.items() if k not in ("events",)}, indent=1)[:6000]
    assert s["_rc"] == 0, why
    p = s["payload_identified"]
    assert p is not None, why
    assert abs(p["mass_kg"] - TRUE_MASS) <= 0.005 * TRUE_MASS, why
    assert math.dist(p["com_m"], TRUE_COM) <= 0.003, why
    assert set(p) == {"mass_kg", "com_m", "force_offset_n", "torque_offset_nm", "condition", "force_rms_n"}
    assert p["condition"] <= 30.0 and s["identification"]["poses"] == 9, why
    # the spec said 40 kg: the run's own spec is untouched, the asked-for file holds what was found
    run_dir = Path(s["run_dir"])
    spec = load_cell(run_dir / "cell.yaml")
    assert spec.payload is not None and spec.payload.mass == 40.0
    written = load_cell(target).payload
    assert written is not None and written.mass == pytest.approx(p["mass_kg"])
    # what the robot was told, cycle by cycle: no step change above the limits (beyond RKorr's rounding)
    ts = spec.cycle.cycle_s
    a_t, a_r = commanded_changes(run_dir, ts, spec.cycle.ipoc_per_cycle)
    assert len(a_r) > 1000, why
    assert a_t.max() <= spec.limits.a_max + RKORR_UNIT * math.sqrt(3) / 1000.0 / ts**2, why
    assert a_r.max() <= spec.limits.rot_a_max + math.radians(RKORR_UNIT * math.sqrt(3)) / ts**2, why
    assert a_r.max() > 0.0  # it did rotate
    # never past the outer wall: the commanded pose (RSol) on every cycle
    trace = np.loadtxt(run_dir / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    walls = spec.walls
    assert walls is not None
    for row in trace[::5]:
        rv = orientation_coordinates(tuple(np.radians(row[11:14])), walls.centre_abc)
        for x, ax in zip((*(row[8:11] / 1000.0), *rv), (*walls.position, *walls.orientation), strict=True):
            assert ax.lo - ax.margin <= x <= ax.hi + ax.margin, (row, why)
    assert s["identification"]["motion"]["past_outer_wall"] is False, why
    # the report is in the recording, as its own channel
    topics = {ch.topic for rec in s["recordings"] for ch, _, _ in iter_messages(rec)}
    assert any(t.endswith("controller/identify") for t in topics), topics


def test_identify_refuses_a_badly_conditioned_set_and_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "identified-cell.yaml"
    s = hrc_up(tmp_path, "--sim-payload", "43.5,0.01,-0.02,0.15", "--write-payload", str(target),
               "--identify-settings", '{"tilt": 0.005}')
    why = json.dumps({k: v for k, v in s.items() if k not in ("events",)}, indent=1)[:6000]
    assert s["_rc"] != 0, why
    assert s["payload_identified"] is None, why
    assert "condition number" in s["identification"]["reason"], why
    assert "condition number" in " ".join(s["problems"]), why
    assert not target.exists()
    trace = np.loadtxt(Path(s["run_dir"]) / "robot-trace.csv", delimiter=",", skiprows=1, ndmin=2)
    assert not np.any(trace[:, 2:8]), "refused before moving: no correction at all"
