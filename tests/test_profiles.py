"""Scripted force profiles: the Fig. 8 shape, phases, sampling, right-continuity, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim import profiles


def test_fig8_shape_and_phases() -> None:
    p = profiles.fig8(peak=40.0, ramp=1.0, hold=4.0, pause=6.0, reverse=30.0, reverse_ramp=0.2,
                      reverse_duration=2.0, lead=0.5, tail=3.0)
    ph = profiles.phases(p)
    assert ph["acceleration"] == (0.5, 1.5)
    assert ph["constant"] == (1.5, 5.5)
    assert ph["stopping"] == (5.5, 11.5)
    assert ph["reversal"] == (11.5, 13.5)
    assert profiles.duration(p) == pytest.approx(16.5)
    f = lambda t: profiles.force(p, t)  # noqa: E731
    assert f(0.25) == 0.0
    assert f(1.0) == pytest.approx(20.0)  # half way up the ramp
    assert f(3.0) == 40.0
    assert f(5.5 - 1e-9) == 40.0 and f(5.5) == 0.0  # sudden removal, right-continuous
    assert f(11.6) == pytest.approx(-15.0)
    assert f(12.0) == -30.0
    assert f(13.5) == 0.0 and f(100.0) == 0.0


def test_sample_matches_pointwise_and_grid() -> None:
    p = profiles.fig8()
    t, f = profiles.sample(p, 0.004)
    assert t[0] == pytest.approx(0.004)
    assert t[-1] == pytest.approx(profiles.duration(p))
    assert np.all(np.diff(t) > 0)
    assert np.allclose(f, [profiles.force(p, float(x)) for x in t])


def test_wrench_puts_force_on_axis() -> None:
    p = profiles.sequence(profiles.push(25.0, ramp=0.0, hold=1.0), axis=2, lead=0.0)
    w = profiles.wrench(p, 0.5)
    assert w == [0.0, 0.0, 25.0, 0.0, 0.0, 0.0]


def test_sequence_builders_name_phases() -> None:
    p = profiles.sequence(profiles.push(30.0, ramp=0.5, hold=1.0), profiles.release(hold=1.0),
                          profiles.reverse(20.0, ramp=0.0, hold=0.5), profiles.release(hold=1.0, name="end"))
    ph = profiles.phases(p)
    assert list(ph) == ["quiescence", "acceleration", "stopping", "reversal", "end"]
    assert profiles.force(p, ph["reversal"][0] + 0.1) == -20.0
    # a name used twice spans from the first to the last use
    p2 = profiles.sequence(profiles.release(hold=1.0), profiles.push(10.0), profiles.release(hold=1.0))
    assert profiles.phases(p2)["stopping"] == (0.5, profiles.duration(p2))


@given(peak=st.floats(1.0, 200.0), ramp=st.floats(0.01, 3.0), hold=st.floats(0.0, 5.0),
       t=st.floats(-1.0, 30.0))
def test_force_is_bounded_by_the_targets(peak: float, ramp: float, hold: float, t: float) -> None:
    p = profiles.fig8(peak=peak, ramp=ramp, hold=hold, reverse=peak / 2)
    f = profiles.force(p, t)
    assert -peak / 2 - 1e-9 <= f <= peak + 1e-9
    assert math.isfinite(f)


@given(ramp=st.floats(0.05, 3.0), frac=st.floats(0.0, 1.0))
def test_ramp_is_linear(ramp: float, frac: float) -> None:
    p = profiles.sequence(profiles.push(50.0, ramp=ramp, hold=1.0), lead=0.0)
    assert profiles.force(p, frac * ramp) == pytest.approx(50.0 * frac, abs=1e-9)


def test_bad_profiles_are_refused() -> None:
    with pytest.raises(ValueError, match="ramp"):
        profiles.Profile(steps=(profiles.Step(name="x", force=1.0, ramp=-1.0),))
    with pytest.raises(ValueError, match="finite"):
        profiles.Profile(steps=(profiles.Step(name="x", force=math.nan),))
    with pytest.raises(ValueError, match="reverse_ramp"):
        profiles.fig8(reverse_ramp=3.0, reverse_duration=2.0)
    with pytest.raises(ValueError, match="ts"):
        profiles.sample(profiles.fig8(), 0.0)


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(0, 2), st.floats(0, 3)), min_size=1, max_size=6),
       st.floats(-1.0, 30.0))
def test_the_scalar_force_is_the_vector_one(steps: list[tuple[float, float, float]], t: float) -> None:
    """force_at (plain floats, what the sensor stand-in calls at 1 kHz) equals force (numpy)."""
    prof = profiles.sequence(*[profiles.push(f, ramp=r, hold=h) for f, r, h in steps])
    assert profiles.force_at(prof, t) == pytest.approx(float(profiles.force(prof, t)), abs=1e-9)
