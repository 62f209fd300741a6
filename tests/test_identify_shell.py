"""hrc up's side of the identification (hrc/cell/identify.py) and the stand-in's --payload, without a cell."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest
import yaml

from common.cell import CellSpec, load_cell
from common.config import ConfigError
from core.identify_report import IdentifyReport
from hrc.cell import identify, plan
from hrc.cell.up import write_configs
from sim.cell import parse_payload

TS = 0.004


def trace_of(rot_steps_deg: list[float], ipocs: list[int] | None = None) -> np.ndarray:
    """A robot-trace.csv array: C corrections per cycle (deg), RSol accumulated from 180 deg."""
    n = len(rot_steps_deg)
    tr = np.zeros((n, 14))
    tr[:, 0] = np.arange(n) * TS
    tr[:, 1] = ipocs if ipocs is not None else 1_000_000 + 4 * np.arange(n)
    tr[:, 7] = rot_steps_deg
    tr[:, 8:11] = (1200.0, 0.0, 1200.0)
    tr[:, 13] = 180.0 + np.cumsum(rot_steps_deg)
    return tr


def test_a_ramp_within_rot_a_max_is_not_over_and_a_jump_is() -> None:
    spec = CellSpec()
    lim_deg = math.degrees(spec.limits.rot_a_max * TS * TS)
    ramp = [lim_deg * k for k in range(10)] + [lim_deg * 9] * 10
    m = identify.motion_during(trace_of(ramp), spec)
    assert m["cycles_over_a_max"] == 0
    assert m["max_commanded_rot_accel_radps2"] == pytest.approx(spec.limits.rot_a_max, rel=1e-6)
    jump = [*ramp, 0.0, 0.0]  # a stop in one cycle, commanded
    assert identify.motion_during(trace_of(jump), spec)["cycles_over_a_max"] == 1


def test_the_robots_own_zero_on_a_late_or_skipped_cycle_is_not_a_command() -> None:
    spec = CellSpec()
    lim_deg = math.degrees(spec.limits.rot_a_max * TS * TS)
    steps = [lim_deg * min(k, 10) for k in range(30)]
    steps[20] = 0.0  # late: the robot applied zero
    tr = trace_of(steps)
    late = [int(tr[20, 1])]
    m = identify.motion_during(tr, spec, late)
    assert m["cycles_over_a_max"] == 0 and m["changes_at_late_cycles_over_a_max"] == 2
    assert identify.motion_during(tr, spec)["cycles_over_a_max"] == 2  # not told it was late: counted
    skipped = np.delete(trace_of([lim_deg * min(k, 10) for k in range(30)]), 15, axis=0)  # IPOC gap
    m = identify.motion_during(skipped, spec)
    assert m["cycles_over_a_max"] == 0 and m["late_cycles"] == 1


def test_walls_reach_from_the_commanded_pose() -> None:
    spec = msgspec.convert(plan.sim_config_data(Path("/tmp"), "proposed")["cell"], CellSpec)
    m = identify.motion_during(trace_of([0.01] * 100), spec)  # 1 deg about x in all
    assert m["max_orientation_rad"] == pytest.approx(math.radians(1.0), abs=1e-4)
    assert 0.0 < m["wall_reach"] < 1.0 and m["past_outer_wall"] is False
    far = identify.motion_during(trace_of([0.5] * 50), spec)  # 25 deg: past the 0.4 rad outer wall
    assert far["past_outer_wall"] is True


def report(mass: float = 43.5) -> IdentifyReport:
    return IdentifyReport(ok=True, mass_kg=mass, com_m=(0.01, -0.02, 0.15), force_offset_n=(0.0, 0.0, 0.0),
                          torque_offset_nm=(0.0, 0.0, 0.0), condition=11.9, force_rms_n=0.01, poses=9)


def test_write_payload_replaces_only_the_payload_block(tmp_path: Path) -> None:
    write_configs(tmp_path, plan.sim_config_data(tmp_path, "proposed"))
    cell = tmp_path / "cell.yaml"
    before = yaml.safe_load(cell.read_text())
    identify.write_payload(cell, report(), (0.0, 0.0, -9.80665))
    after = load_cell(cell)
    assert after.payload is not None and after.payload.mass == 43.5
    assert after.payload.com == (0.01, -0.02, 0.15)
    assert yaml.safe_load(cell.read_text())["walls"] == before["walls"]
    fresh = tmp_path / "new.yaml"
    identify.write_payload(fresh, report(), (0.0, 0.0, -9.80665))
    assert set(yaml.safe_load(fresh.read_text())) == {"payload"}
    with pytest.raises(ConfigError):  # not a valid payload: nothing written
        identify.write_payload(cell, report(mass=-1.0), (0.0, 0.0, -9.80665))
    assert load_cell(cell).payload.mass == 43.5  # type: ignore[union-attr]


def test_summary_block_of_a_refusal_has_no_payload() -> None:
    r = IdentifyReport(ok=False, reason="condition number 60 above 30")
    s = identify.summary_block(r, None, CellSpec())
    assert s["payload_identified"] is None and s["identification"]["reason"].startswith("condition")
    assert identify.summary_block(None, None, CellSpec())["payload_identified"] is None
    ok = identify.summary_block(report(), None, CellSpec())["payload_identified"]
    assert set(ok) == {"mass_kg", "com_m", "force_offset_n", "torque_offset_nm", "condition", "force_rms_n"}


@pytest.mark.parametrize("bad", ["43.5", "43.5,0,0", "a,b,c,d", "0,0,0,0", "43.5,0,0,nan", "43.5,0,0,3"])
def test_sim_payload_refuses_what_is_not_a_load(bad: str) -> None:
    with pytest.raises(ValueError):
        parse_payload(bad)


def test_sim_payload_parses_a_load() -> None:
    load = parse_payload("43.5,0.01,-0.02,0.15")
    assert load.mass == 43.5 and load.com == (0.01, -0.02, 0.15)
