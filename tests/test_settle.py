"""Drift after a release (sim/settle.py) on hand-made traces, and the tilt scenario's profile."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import profiles, settle

TS = 0.004
TOOL_DOWN = (0.0, 0.0, math.pi)


def one_release(hold: float = 1.0, watch: float = 4.0) -> profiles.Profile:
    """A push about x for ``hold`` s, then ``watch`` s with nobody touching."""
    return profiles.sequence(profiles.push(10.0, ramp=0.0, hold=hold, name="push"),
                             profiles.release(hold=watch, name="release"), lead=0.0, axis=3)


def trace_of(profile: profiles.Profile, angle_of_t, pos_of_t=lambda t: (1.2, 0.0, 1.2)) -> np.ndarray:
    """settle.TRACE_COLUMNS rows: the part turned by angle_of_t(t) rad about base x from tool down."""
    t = TS * np.arange(round(profiles.duration(profile) / TS))
    push = np.abs(np.asarray(profiles.force(profile, t)))
    rows = [(tk, *pos_of_t(tk), pk, 0.0, 0.0, TOOL_DOWN[2] + angle_of_t(tk))  # about base x: C alone
            for tk, pk in zip(t.tolist(), push.tolist(), strict=True)]
    return np.asarray(rows)


def coast(v0: float, tau: float, t_rel: float) -> float:
    """Angle of an exponential coast from rate v0 with time constant tau, t_rel after the release."""
    return v0 * tau * (1.0 - math.exp(-max(t_rel, 0.0) / tau))


def test_a_coast_to_rest_is_coast_not_drift() -> None:
    prof = one_release()
    v0 = math.radians(1.0)  # 1 deg/s at the release, then an exponential stop (tau 0.5 s)
    tr = trace_of(prof, lambda t: v0 * min(t, 1.0) + coast(v0, 0.5, t - 1.0))
    m = settle.release_drift(tr, prof, TS)
    (r,) = m["releases"]
    assert r["phase"] == "release" and r["rest_after_s"] is not None
    # rate below 0.1 deg/s after ln(10) tau = 1.15 s (and staying there for REST_HOLD_S)
    assert 1.0 < r["rest_after_s"] < 1.3
    assert r["coast_deg"] == pytest.approx(0.5 * (1 - 0.1), abs=0.03)
    assert r["drift_deg"] < 0.06 and r["drift_mm"] == 0.0
    assert m["release_drift_deg"] == r["drift_deg"] and m["releases_not_at_rest"] == 0
    assert settle.drift_problems(m) == []
    assert settle.drift_rows(m)[0][1].startswith("max 0.00 mm")


def test_creeping_away_after_rest_is_drift_and_a_problem() -> None:
    prof = one_release(watch=5.0)
    creep = math.radians(1.0)  # at rest for 1.5 s after the release, then 1 deg/s for 3.5 s

    def angle(t: float) -> float:
        return math.radians(5.0) + (creep * (t - 2.5) if t > 2.5 else 0.0)

    m = settle.release_drift(trace_of(prof, angle), prof, TS)
    (r,) = m["releases"]
    assert r["rest_after_s"] == pytest.approx(0.0, abs=TS) and r["coast_deg"] == pytest.approx(0.0, abs=1e-9)
    assert r["drift_deg"] == pytest.approx(3.5, abs=0.01)
    (line,) = settle.drift_problems(m)
    assert "drifted" in line and "3.50 deg" in line


def test_drift_in_position_is_measured_in_mm() -> None:
    prof = one_release(watch=3.5)
    m = settle.release_drift(trace_of(prof, lambda t: 0.0,
                                      lambda t: (1.2 + (0.002 * (t - 2.5) if t > 2.5 else 0.0), 0.0, 1.2)),
                             prof, TS)
    (r,) = m["releases"]
    assert r["rest_after_s"] is not None and r["drift_mm"] == pytest.approx(4.0, abs=0.05)
    assert settle.drift_problems(m) == []  # 4 mm is inside the 5 mm limit


def test_a_fast_release_that_coasts_through_its_phase_is_reported_not_judged() -> None:
    prof = one_release(watch=2.0)
    v0 = math.radians(10.0)
    m = settle.release_drift(trace_of(prof, lambda t: v0 * min(t, 1.0) + coast(v0, 1.25, t - 1.0)), prof, TS)
    (r,) = m["releases"]
    assert r["rest_after_s"] is None and r["drift_deg"] is None and r["moved_deg"] > 5.0
    assert m["release_drift_deg"] is None and m["releases_not_at_rest"] == 1
    assert settle.drift_problems(m) == []
    assert "not measured" in settle.drift_rows(m)[0][1]


def test_a_hold_across_the_release_does_not_make_a_coast_look_like_drift() -> None:
    """A sensor stall holds the robot for 0.3 s around the release; then the coast resumes."""
    prof = one_release(watch=4.0)
    v0 = math.radians(5.0)

    def angle(t: float) -> float:
        if t < 0.9:
            return v0 * t
        if t < 1.2:
            return v0 * 0.9  # held
        return v0 * 0.9 + coast(v0, 0.5, t - 1.2)

    m = settle.release_drift(trace_of(prof, angle), prof, TS)
    (r,) = m["releases"]
    assert r["rate_at_release_deg_s"] == pytest.approx(5.0, rel=0.01)  # from before the hold
    assert settle.drift_problems(m) == []


def test_a_part_let_go_still_that_keeps_turning_is_a_problem() -> None:
    prof = one_release(watch=4.0)
    m = settle.release_drift(trace_of(prof, lambda t: math.radians(0.5) * max(t - 1.0, 0.0)), prof, TS)
    (line,) = settle.drift_problems(m)
    assert "did not come to rest" in line and "nearly still" in line


def test_a_part_that_goes_farther_than_its_coast_is_a_problem() -> None:
    prof = one_release(watch=2.0)
    v0 = math.radians(3.0)  # let go at 3 deg/s, keeps accelerating: 2.5 s x 3 deg/s + 1 deg = 8.5 deg
    m = settle.release_drift(trace_of(prof, lambda t: v0 * t + (math.radians(3.0) * (t - 1.0) ** 2
                                                                if t > 1.0 else 0.0)), prof, TS)
    (r,) = m["releases"]
    assert r["moved_deg"] > 8.5
    (line,) = settle.drift_problems(m)
    assert "more than coasting" in line


def test_no_release_no_figures() -> None:
    prof = profiles.sequence(profiles.push(10.0, ramp=0.0, hold=2.0), lead=0.0, axis=5)
    m = settle.release_drift(trace_of(prof, lambda t: 0.0), prof, TS)
    assert m == {"releases": [], "release_drift_mm": None, "release_drift_deg": None,
                 "releases_not_at_rest": 0}
    assert settle.drift_rows(m) == [] and settle.drift_problems(m) == []
    assert settle.release_drift(np.zeros((0, len(settle.TRACE_COLUMNS))), prof, TS)["releases"] == []


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.02, 0.02), min_size=8, max_size=8), st.floats(-math.pi, math.pi))
def test_figures_are_distances_and_obey_the_triangle_inequality(knots: list[float], yaw: float) -> None:
    """Whatever the motion: non-negative figures, drift <= coast + moved, and the same figures for
    the whole trace turned about the vertical (they are relative)."""
    prof = one_release(hold=0.5, watch=3.5)
    tk = np.linspace(0.0, 4.0, len(knots))
    ang = np.cumsum(knots)

    def angle(t: float) -> float:
        return float(np.interp(t, tk, ang))

    tr = trace_of(prof, angle)
    m = settle.release_drift(tr, prof, TS)
    (r,) = m["releases"]
    assert r["moved_deg"] >= 0.0
    if r["rest_after_s"] is not None:
        assert 0.0 <= r["drift_deg"] <= r["coast_deg"] + r["moved_deg"] + 2e-4  # figures rounded to 1e-4
    turned = tr.copy()
    turned[:, 5] = yaw  # A: the same motion about base x, seen with the tool turned about base z
    # (Rz(yaw) R: every relative rotation is conjugated by Rz, its angle unchanged)
    m2 = settle.release_drift(turned, prof, TS)
    for key in ("moved_deg", "drift_deg", "coast_deg", "rest_after_s"):
        a, b = m["releases"][0][key], m2["releases"][0][key]
        assert (a is None and b is None) or a == pytest.approx(b, abs=1e-3), key


# --- the tilt scenario's profile ------------------------------------------------------------------

def test_tilt_and_twist_torques_about_x_and_z_only_and_lets_go_three_times() -> None:
    prof = profiles.tilt_and_twist()
    t = np.arange(0.0, profiles.duration(prof), 0.01)
    w = np.array([profiles.wrench(prof, x) for x in t])
    assert np.all(w[:, [0, 1, 2, 4]] == 0.0)
    assert np.abs(w[:, 3]).max() == profiles.TILT_TORQUE_NM
    assert np.abs(w[:, 5]).max() == profiles.TILT_TORQUE_NM
    ph = profiles.phases(prof)
    releases = [n for n in ph if n.startswith("release")]
    assert len(releases) == 3
    for name in releases:
        a, b = ph[name]
        assert b - a >= settle.JUDGE_AFTER_S
        assert np.linalg.norm(profiles.wrench(prof, a - 1e-6)) > 0.0  # let go suddenly
        assert np.linalg.norm(profiles.wrench(prof, a)) == 0.0
    both = profiles.wrench(prof, ph["tilt and twist back"][1] - 0.1)
    assert both[3] < 0 and both[5] < 0  # about both axes at once


def test_multi_profile_refuses_parts_that_do_not_share_a_timeline() -> None:
    a = profiles.sequence(profiles.push(1.0, hold=1.0), axis=3)
    b = profiles.sequence(profiles.push(1.0, hold=2.0), axis=5)
    with pytest.raises(ValueError, match="names and lengths"):
        profiles.MultiProfile(parts=(a, b))
    with pytest.raises(ValueError, match="own axis"):
        profiles.MultiProfile(parts=(a, a))
    with pytest.raises(ValueError, match="at least one"):
        profiles.MultiProfile(parts=())
    c = profiles.sequence(profiles.push(-2.0, hold=1.0), axis=5)
    m = profiles.MultiProfile(parts=(a, c))
    assert profiles.duration(m) == profiles.duration(a) and profiles.phases(m) == profiles.phases(a)
    assert profiles.wrench(m, 1.2) == [0.0, 0.0, 0.0, 1.0, 0.0, -2.0]


def test_each_soak_round_is_judged_on_its_own_not_across_the_next_push() -> None:
    # two rounds of push / release; the part moves 40 mm along x during each push and rests between:
    # the drift after the first release must not include the second push (issue 19: 51.6 mm "drift")
    one = [*profiles.push(25.0, ramp=0.0, hold=1.0, name="push"), *profiles.release(hold=2.0, name="release")]
    prof = profiles.sequence(one, one, lead=0.0)
    assert [(n, a, b) for n, a, b in profiles.intervals(prof)] == [
        (profiles.QUIESCENCE, 0.0, 0.0), ("push", 0.0, 1.0), ("release", 1.0, 3.0), ("push", 3.0, 4.0),
        ("release", 4.0, 6.0)]
    assert profiles.phases(prof)["release"] == (1.0, 6.0)  # the by-name view spans both rounds

    def x_of(t: float) -> float:
        pushed = min(t, 1.0) + max(0.0, min(t, 4.0) - 3.0)  # seconds of pushing so far
        return 1.2 + 0.04 * pushed

    r = settle.release_drift(trace_of(prof, lambda t: 0.0, lambda t: (x_of(t), 0.0, 1.2)), prof, TS)
    assert [x["at_s"] for x in r["releases"]] == [1.0, 4.0]
    assert r["release_drift_mm"] == pytest.approx(0.0, abs=1e-6)
    assert settle.drift_problems(r) == []
