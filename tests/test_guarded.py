"""The guarded model (core/guard.py, GuardedModel): bounded, finite, never reversing, and an
oscillation response that is bounded and relaxes; plus the Euler-guard Gamma spike it exposed."""

import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.messages import Intention
from core.admittance import GuardedModel, make_model, proposed_law
from core.guard import OscillationWatch
from core.params import (
    AxisParams,
    GuardParams,
    ModelParams,
    paper_preset,
    unstable_preset,
)
from sim import profiles
from tests import laws

TS = 0.004
ZERO = [0.0] * 6


def _params(preset: str, disc: str) -> ModelParams:
    return laws.preset_params(preset, "guarded", disc)


def test_euler_guard_rests_instead_of_a_gamma_spike() -> None:
    """After the Euler overshoot guard stops an axis, the next step is rest, not 'acceleration from
    rest' with |a_b| = v/ts (which sent Gamma, eq. 9, to exp(50) x 1000 kg = 5e24 kg)."""
    # Table 1, but a stopping mass so small that b ts / m_0 = 4.8: Euler would reverse at release
    axis = AxisParams(m_0=0.1)
    params = msgspec.structs.replace(paper_preset("proposed", "euler"), axes=(axis,) * 6)
    model = make_model(params)
    for _ in range(1500):
        pushed = model.step([40.0] * 6)
    assert pushed.v[0] > 0.2
    stopped = model.step(ZERO)
    for _ in range(5):  # the sample after release may still read as acceleration (section 2.1)
        if stopped.intention[0] == Intention.STOPPING:
            break
        stopped = model.step(ZERO)
    assert stopped.intention == (Intention.STOPPING,) * 6
    assert stopped.v == (0.0,) * 6 and stopped.a == (0.0,) * 6  # the guard: stop, do not reverse
    after = model.step(ZERO)
    assert after.intention == (Intention.QUIESCENCE,) * 6
    assert after.m == (axis.m_d,) * 6


wrench_seq = laws.wrench_sequences(150.0, 25)
holds = laws.hold_counts(120, 25)


@settings(max_examples=30, deadline=None)
@given(laws.PRESETS, laws.DISCRETISATIONS, wrench_seq, holds)
def test_bounded_mass_finite_outputs_and_the_law_it_scales(preset: str, disc: str, wrenches, ns) -> None:
    params = _params(preset, disc)
    gp = params.guard
    model = make_model(params)
    assert isinstance(model, GuardedModel)
    for prev, out in laws.drive(model, wrenches, ns):
        for j, p in enumerate(params.axes):
            b, m, s = out.b[j], out.m[j], model.severity[j]
            assert p.m_min <= m <= p.m_max  # the bounded virtual mass: never below the load's
            assert 1.0 <= s <= gp.s_max  # the bounded response
            # damping is the proposed law's eq. 6 times the severity, nothing else
            assert b == pytest.approx(s * proposed_law(out.intention[j], prev.a[j], p)[0], rel=1e-12)
            for x in (out.v[j], out.delta[j], out.x[j], out.a[j], out.tank[j], b, m):
                assert math.isfinite(x)
            assert out.tank[j] >= 0.0


@settings(max_examples=25, deadline=None)
@given(laws.PRESETS, laws.DISCRETISATIONS, wrench_seq, holds, st.integers(min_value=1, max_value=1500))
def test_no_self_reversal_when_stopping(preset: str, disc: str, wrenches, ns, n_free: int) -> None:
    laws.assert_coasts_to_rest(make_model(_params(preset, disc)), wrenches, ns, n_free)


@settings(max_examples=15, deadline=None)
@given(
    st.floats(min_value=2.0, max_value=6.0),  # Hz: a coupled oscillation of the hand guiding band
    st.floats(min_value=25.0, max_value=60.0),  # N: its amplitude around a 40 N push
    st.floats(min_value=1.0, max_value=3.0),  # s: how long it lasts
    laws.DISCRETISATIONS,
)
def test_oscillation_response_is_bounded_and_relaxes(hz: float, amp: float, lasts: float, disc: str) -> None:
    params = paper_preset("guarded", disc)
    gp = params.guard
    model = make_model(params)
    for _ in range(1500):  # 6 s of a steady 40 N drag first: near its steady speed
        model.step([40.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert model.severity == (1.0,) * 6
    n_osc = round(lasts / TS)
    peak = 1.0
    for k in range(n_osc):
        f = 40.0 + amp * math.sin(2.0 * math.pi * hz * k * TS)
        model.step([f, 0.0, 0.0, 0.0, 0.0, 0.0])
        s = model.severity[0]
        assert 1.0 <= s <= gp.s_max
        peak = max(peak, s)
    assert peak > 1.5  # it was seen and answered
    assert model.severity[1:] == (1.0,) * 5  # the other axes saw nothing
    # a steady push afterwards: held for `hold`, then relaxing monotonically toward 1
    relax_steps = round((gp.hold + 6.0 * gp.relax_tau) / TS) + 1
    last = model.severity[0]
    for _ in range(relax_steps):
        model.step([40.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        s = model.severity[0]
        assert s <= last + 1e-12
        last = s
    assert last < 1.0 + 0.01 * (gp.s_max - 1.0)


def test_voluntary_guiding_is_not_oscillation() -> None:
    """The paper's Fig. 8 profile (push, drag, release, reverse) at a 30 N hand-guiding push never
    raises the severity: no reversals, and |a| stays below a_guard (0.18 of 0.25 m/s^2)."""
    params = paper_preset("guarded")
    model = make_model(params)
    _, f = profiles.sample(profiles.fig8(peak=30.0, reverse=30.0), params.cycle_s)
    for fk in f:
        model.step([float(fk), 0.0, 0.0, 0.0, 0.0, 0.0])
        assert model.severity == (1.0,) * 6


def test_watch_ignores_swings_below_the_threshold_and_counts_reversals() -> None:
    gp = GuardParams()
    watch = OscillationWatch(gp, TS, swing=0.004)
    for k in range(2000):  # 3 mm/s peak-to-peak at 5 Hz: below the 4 mm/s swing
        watch.update(0.1 + 0.0015 * math.sin(2.0 * math.pi * 5.0 * k * TS))
    assert watch.evidence == 0.0 and watch.severity == 1.0
    for k in range(200):  # 10 mm/s peak-to-peak at 5 Hz: reversals, detected within a period
        watch.update(0.1 + 0.005 * math.sin(2.0 * math.pi * 5.0 * k * TS))
    assert watch.detected and watch.severity > 1.0
    watch.reset()
    assert (watch.evidence, watch.severity, watch.detected) == (0.0, 1.0, False)


def test_stopping_never_heavier_than_rest() -> None:
    """Unstable preset: m_0 = 100 kg > m_d = 25 kg; the guarded law stops with at most m_d."""
    params = unstable_preset("guarded", "zoh")
    gexp = params.guard.mass_exponent
    model = make_model(params)
    for _ in range(500):
        model.step([40.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    seen = 0
    m_prev = model.state.m[0]
    for _ in range(500):
        out = model.step(ZERO)
        if out.intention[0] == Intention.STOPPING:  # toward at most m_d, never rising past it
            seen += 1
            rest = max(params.axes[0].m_d, params.axes[0].m_min)
            assert out.m[0] <= max(m_prev, rest) * model.severity[0] ** gexp + 1e-9
        m_prev = out.m[0] / model.severity[0] ** gexp
    assert seen > 100


def test_acceleration_beyond_hand_guiding_raises_the_severity() -> None:
    """A commanded |a| above a_guard counts as the loop driving the robot, not the hand."""
    params = paper_preset("guarded", "zoh")
    a_guard = params.axes[0].a_guard
    model = make_model(params)
    out = model.step([10.0 + 1.2 * a_guard * params.axes[0].m_d] + [0.0] * 5)  # from rest: quiescence
    out = model.step([10.0 + 1.2 * a_guard * params.axes[0].m_d] + [0.0] * 5)
    assert abs(out.a[0]) > a_guard
    model.step([0.0] * 6)
    assert model.severity[0] > 1.0 and model.severity[1:] == (1.0,) * 5


def test_m_max_below_rest_is_refused_for_the_guarded_model_only() -> None:
    heavy = AxisParams(m_d=500.0)  # above the default m_max of 450 kg
    with pytest.raises(ValueError, match="m_max >= m_d and m_0 on axis 0"):
        ModelParams(model="guarded", axes=(heavy,) * 6)
    assert ModelParams(model="proposed", axes=(heavy,) * 6).axes[0].m_d == 500.0


def test_m_min_floors_a_too_light_rest_mass_for_the_guarded_model_only() -> None:
    """A too light m_d (the unstable coefficients: 25 kg) is rendered as m_min; the paper's laws
    keep what they are given."""
    light = AxisParams(m_d=25.0, b_d=50.0, b_min=50.0, m_min=30.0)
    guarded = make_model(ModelParams(model="guarded", axes=(light,) * 6))
    fixed = make_model(ModelParams(model="fixed", axes=(light,) * 6))
    assert guarded.state.m == (30.0,) * 6 and fixed.state.m == (25.0,) * 6
    push = [12.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # 2 N past the deadband: under a_guard
    for _ in range(50):
        g, f = guarded.step(push), fixed.step(push)
    assert g.m[0] == pytest.approx(30.0) and f.m[0] == 25.0
    assert g.v[0] < f.v[0]  # heavier: it starts slower
    with pytest.raises(ValueError, match="m_min <= m_max on axis 0"):
        ModelParams(model="guarded", axes=(AxisParams(m_min=500.0),) * 6)
