"""Smoothness figures from a robot trace: stalls, commanded acceleration, the pull-back delay."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from hrc.cell.motion_metrics import motion_figures, read_trace

TS = 0.004


def trace(steps_mm: list[float]) -> np.ndarray:
    """A trace with these x corrections (mm per cycle), one row per 4 ms cycle."""
    n = len(steps_mm)
    out = np.zeros((n, 14))
    out[:, 0] = 1000.0 + TS * np.arange(n)
    out[:, 2] = steps_mm
    out[:, 8] = 1200.0 + np.cumsum(steps_mm)
    return out


def test_a_zero_step_inside_a_motion_is_a_stall_and_a_jolt() -> None:
    fig = motion_figures(trace([0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.0]), {}, [], TS)
    assert fig["stalls"] == 1  # the final stop is not a stall
    assert abs(fig["max_commanded_accel_mps2"] - 0.5e-3 / TS**2) < 1e-3  # 31 m/s^2


def test_a_reversal_through_a_zero_step_on_the_ramp_is_not_a_stall() -> None:
    fig = motion_figures(trace([0.032, 0.016, 0.0, -0.016, -0.032, 0.0, -0.032]), {}, [], TS)
    assert fig["stalls"] == 1  # only the zero between two steps the same way (-x, -x)


def test_fresh_ratio_counts_this_and_the_previous_ipocs_approvals() -> None:
    fig = motion_figures(None, {"packets": 1000, "applied_same_ipoc": 990, "applied_previous_ipoc": 9,
                                "braking_events": 2}, [], TS)
    assert fig["fresh_ratio"] == 0.999 and fig["braking_events"] == 2 and fig["stalls"] is None


def test_pullback_delay_is_from_the_pull_to_1_mm_off_the_furthest_point() -> None:
    steps = [0.1] * 100 + [0.0] * 50 + [-0.01] * 200  # the pull starts at row 100 (0.4 s)
    scenario = [{"name": "push", "start_s": 0.0, "end_s": 0.4},
                {"name": "pull back", "start_s": 0.4, "end_s": 2.0}]
    fig = motion_figures(trace(steps), {}, scenario, TS)
    # furthest point at row 99; 1 mm back after 100 pull steps of 0.01 mm, at row 249
    assert abs(fig["pullback_delay_s"] - 149 * TS) < 1e-6


def test_braking_after_a_fault_ignores_a_late_replys_zero_step() -> None:
    from hrc.cell.motion_metrics import braking_after

    a = 2.0 * TS * TS * 1000.0  # mm: one ramp step
    steps = [0.4] * 50 + [0.0] + [0.4] * 2 + [0.4 - a * k for k in range(1, 13)] + [0.0] * 30
    tr = trace(steps)
    b = braking_after(tr, float(tr[50, 0]), TS, 2.0)  # the fault at row 50, whose zero is a late reply
    assert b["braking_began_cycles"] == 4 and b["at_rest_cycles"] == 16
    assert b["at_rest_budget_cycles"] == 16  # 0.1 m/s / 2 m/s^2 / 4 ms = 12.5 -> 13, + 3


def test_a_trace_with_a_header_and_no_row_is_no_trace_and_no_warning(tmp_path: Path) -> None:
    """The robot never cycled (a failed start): no trace, said by the summary, not by a numpy warning."""
    path = tmp_path / "robot-trace.csv"
    path.write_text("t,ipoc,x,y,z,a,b,c\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_trace(path) is None
