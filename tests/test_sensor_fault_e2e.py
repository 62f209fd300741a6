"""The sensor's own faults, drilled on the stand-in: a link alive with dead data, one-sample overloads,
silence (issue 16, attacks 2 and 3).

- stuck: the stand-in's values freeze at 2.3 s for 2.5 s, over the default scenario's release at
  2.5 s. Before, the robot kept accelerating on the frozen push to 148 mm/s and stopped only at the
  +x wall, 182 mm further; now the supervisor holds on "sensor data frozen" and the controller
  counts no force: the robot brakes on the ramp and rests.
- spike: one sample of 1030 N between two cycles (never the newest of a cycle): the supervisor, which
  checks every record a message carries, latches; the robot brakes on the ramp and stays still.
- silent: nothing from the sensor for 0.3 s mid-drag: the robot brakes, and moves again after.
Judged by the robot stand-in's trace and the services' own counters.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.limits import A_MAX_MPS2
from hrc.cell.motion_metrics import commanded_accel
from sim.cell import read_trace
from tests.test_cell_e2e import ACCEL_TOLERANCE, hrc_up, robots_own

pytestmark = pytest.mark.slow

TS = 0.004
MOVING_MM = 1e-6
STUCK_AT, STUCK_FOR = 2.3, 2.5
REST_WITHIN_S = 0.35  # 50 ms to tell a frozen sensor from a live one, then v / a_max on the ramp


def speeds(trace: np.ndarray) -> np.ndarray:
    return np.linalg.norm(trace[:, 2:5], axis=1)


def ramp_held(trace: np.ndarray, own: np.ndarray, window: np.ndarray) -> float:
    """The largest commanded acceleration in ``window`` (m/s^2), changes into or out of the robot's
    own zero steps left out (what the gateway commanded, not what a late reply made the robot do)."""
    acc = commanded_accel(trace[window, 2:5], TS)
    o = own[window]
    keep = ~(o[1:] | o[:-1])
    return float(acc[keep].max()) if keep.any() else 0.0


def test_a_frozen_sensor_makes_the_robot_brake_and_rest(tmp_path: Path) -> None:
    s = hrc_up(tmp_path, "--sensor-fault", f"stuck@{STUCK_AT}:{STUCK_FOR}")
    why = json.dumps({k: s.get(k) for k in ("problems", "sensor_faults", "counters")}, indent=1)[-6000:]
    (fault,) = s["sensor_faults"]
    assert fault["kind"] == "stuck", why
    trace = read_trace(tmp_path / "run" / "robot-trace.csv")
    t, v = trace[:, 0], speeds(trace)
    t0 = fault["at_unix"]
    own = robots_own(tmp_path / "run", trace)
    assert v[(t > t0 - 0.1) & (t < t0) & ~own].min() > 0.1, why  # pushed and moving when it froze
    frozen = (t > t0 + REST_WITHIN_S) & (t < t0 + STUCK_FOR)
    assert frozen.sum() > 400 and v[frozen].max() <= MOVING_MM, why  # at rest for the rest of it
    window = (t > t0) & (t < t0 + REST_WITHIN_S)
    assert ramp_held(trace, own, window) <= A_MAX_MPS2 + ACCEL_TOLERANCE, why  # a ramp
    x = trace[:, 8]
    assert x[frozen].max() - x[t <= t0][-1] < 20.0, why  # no run-away along the frozen push (mm)
    sup, ctl = s["counters"]["safety_walls"], s["counters"]["controller"]
    assert sup["sensor_frozen_events"] == 1 and sup.get("veto: sensor data frozen", 0) > 400, why
    assert ctl["frozen_sensor_cycles"] > 400, why
    assert fault["braking"]["at_rest_cycles"] is not None, why


def test_one_sample_overload_latches_and_a_silence_brakes_then_resumes(tmp_path: Path) -> None:
    s = hrc_up(tmp_path, "--scenario", "drag", "--sensor-fault", "silent@2.0:0.3",
               "--sensor-fault", "spike@5.0")
    why = json.dumps({k: s.get(k) for k in ("problems", "sensor_faults", "latches", "counters")},
                     indent=1)[-6000:]
    silent, spike = s["sensor_faults"]
    trace = read_trace(tmp_path / "run" / "robot-trace.csv")
    t, v = trace[:, 0], speeds(trace)
    # silence: braked within the 0.3 s, moving again before the spike
    t1 = silent["at_unix"]
    own = robots_own(tmp_path / "run", trace)
    assert v[(t > t1 - 0.1) & (t < t1) & ~own].min() > 0.1, why
    assert v[(t > t1 + 0.2) & (t < t1 + 0.3)].max() <= MOVING_MM, why
    assert v[(t > t1 + 1.0) & (t < spike["at_unix"]) & ~own].min() > 0.05, why
    # the spike: one record, not the newest of its cycle, seen by the supervisor: latched
    sup = s["counters"]["safety_walls"]
    assert sup["latched"] == 1 and sup["samples_checked"] > 1000, why
    t2 = spike["at_unix"]
    after = (t > t2 + REST_WITHIN_S) & (t < t2 + 2.0)
    assert after.sum() > 300 and v[after].max() <= MOVING_MM, why  # still, and it stays still
    window = (t > t2) & (t < t2 + REST_WITHIN_S)
    assert ramp_held(trace, own, window) <= A_MAX_MPS2 + ACCEL_TOLERANCE, why
    assert s["latches"] >= 1, why
