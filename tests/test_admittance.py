"""The admittance models: each equation against hand-computed numbers, and the laws' promises."""

import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.messages import Intention
from core.admittance import (
    MODELS,
    AdmittanceModel,
    FixedModel,
    GuardedModel,
    ProposedModel,
    ReferenceModel,
    intention_of,
    make_model,
    proposed_law,
    reference_law,
)
from core.params import AxisParams, ModelParams, TankParams, cell_preset, paper_preset
from tests import laws

P = AxisParams()  # Table 1 in SI: m_d 150, b_d 120, b'_min 50, b'_max 180, l1 40, l2 10, |a|max 1.75
TS = 0.004
ZERO = [0.0] * 6


def x_only(f: float) -> list[float]:
    return [f, 0.0, 0.0, 0.0, 0.0, 0.0]


def no_tank(params: ModelParams) -> ModelParams:
    return msgspec.structs.replace(params, tank=TankParams(enabled=False, initial=0.0, max=0.0))


# --- section 2.1: operating intention -------------------------------------------------------------


@pytest.mark.parametrize(
    ("v_b", "a_b", "f", "expected"),
    [
        (0.0, 0.0, 0.0, Intention.QUIESCENCE),
        (0.0, 0.0, 5.0, Intention.QUIESCENCE),  # rule 2 comes before the force test
        (5e-5, -5e-5, 0.0, Intention.QUIESCENCE),  # within v_zero = a_zero = 1e-4
        (0.0, 0.1, 5.0, Intention.ACCELERATION),  # leaving rest: a_b v_b = 0 >= 0
        (0.1, 0.2, 5.0, Intention.ACCELERATION),
        (-0.1, -0.2, -5.0, Intention.ACCELERATION),
        (0.1, 0.2, 0.0, Intention.ACCELERATION),  # the sample after release is still acceleration
        (0.1, -0.2, -5.0, Intention.DECELERATION),
        (0.1, 0.0, 5.0, Intention.DECELERATION),  # constant dragging: a_b == 0, v_b != 0, f != 0
        (0.1, -0.2, 0.0, Intention.STOPPING),
        (0.1, 0.0, 0.0, Intention.STOPPING),
        (5e-5, -0.2, 0.0, Intention.STOPPING),  # slow but still decelerating hard: not rest
    ],
)
def test_intention_rules(v_b: float, a_b: float, f: float, expected: Intention) -> None:
    assert intention_of(v_b, a_b, f, P) == expected


def test_intention_thresholds_are_per_axis() -> None:
    loose = AxisParams(v_zero=0.2, a_zero=0.3, f_zero=6.0)
    assert intention_of(0.1, 0.25, 5.0, loose) == Intention.QUIESCENCE
    assert intention_of(0.5, 0.25, 5.0, loose) == Intention.STOPPING  # |f| <= f_zero counts as 0
    assert intention_of(0.5, 0.25, 7.0, loose) == Intention.DECELERATION


# --- eq. 6-10: the proposed laws --------------------------------------------------------------------


def test_proposed_quiescence() -> None:
    assert proposed_law(Intention.QUIESCENCE, 0.3, P) == (120.0, 150.0)


def test_proposed_acceleration() -> None:
    # eq. 6: b = max(120 - 40 * 0.5, 50) = 100; eq. 8-9: m = 100 * 150 / 120 + 1000 e^(8 (0.5 - 1.75))
    #      = 125 + 1000 e^-10 = 125.04539992976248
    b, m = proposed_law(Intention.ACCELERATION, -0.5, P)
    assert b == pytest.approx(100.0)
    assert m == pytest.approx(125.04539992976248, rel=1e-12)


def test_proposed_acceleration_floor() -> None:
    # |a| = 3 > 1.75: b = max(120 - 120, 50) = 50; m = 50 * 1.25 + 1000 e^(8 * 1.25) = 62.5 + 22026465.79
    b, m = proposed_law(Intention.ACCELERATION, 3.0, P)
    assert b == 50.0
    assert m == pytest.approx(62.5 + 1000 * 22026.465794806718, rel=1e-12)


def test_proposed_deceleration() -> None:
    # eq. 6: b = min(120 + 10 * 2, 180) = 140; eq. 10: Lambda = 1 - 0.7 (1 - e^(-0.2 * 20))
    #      = 0.31282094722211395; eq. 8: m = 140 * 150 * Lambda / 120 = 54.74366576386994
    b, m = proposed_law(Intention.DECELERATION, 2.0, P)
    assert b == pytest.approx(140.0)
    assert m == pytest.approx(54.74366576386994, rel=1e-12)


def test_proposed_deceleration_cap() -> None:
    # b = min(120 + 100, 180) = 180; Lambda = 1 - 0.7 (1 - e^-12) = 0.3000043009486474; m = 225 Lambda
    b, m = proposed_law(Intention.DECELERATION, -10.0, P)
    assert b == 180.0
    assert m == pytest.approx(67.50096771344566, rel=1e-12)


def test_proposed_stopping_is_not_capped() -> None:
    assert proposed_law(Intention.STOPPING, 3.0, P) == (pytest.approx(150.0), 100.0)
    assert proposed_law(Intention.STOPPING, 10.0, P) == (pytest.approx(220.0), 100.0)  # > b'_max


def test_gamma_cannot_overflow() -> None:
    b, m = proposed_law(Intention.ACCELERATION, 1e6, P)
    assert math.isfinite(m) and b == 50.0


# --- reference model --------------------------------------------------------------------------------


def test_reference_law() -> None:
    # v a > 0: target 50: b = 0.99 * 120 + 0.01 * 50 = 119.3, m = 119.3 * 150 / 120 = 149.125
    assert reference_law(120.0, 0.1, 0.2, P) == pytest.approx((119.3, 149.125))
    # otherwise target 180: b = 118.8 + 1.8 = 120.6, m = 150.75
    assert reference_law(120.0, 0.1, -0.2, P) == pytest.approx((120.6, 150.75))
    assert reference_law(120.0, 0.0, 0.2, P) == pytest.approx((120.6, 150.75))


# --- eq. 2-5: integration ----------------------------------------------------------------------------


def test_zoh_first_step_by_hand() -> None:
    model = make_model(no_tank(paper_preset("fixed", "zoh")))
    out = model.step(x_only(30.0))  # 20 N after the 10 N deadband
    # e = exp(-120 * 0.004 / 150) = 0.9968051145430329; v = (20 / 120)(1 - e) = 5.324809094945185e-4
    # delta = (20/120) 0.004 - (20/120)(150/120)(1 - e) = 1.065529798518496e-6
    assert out.f[0] == 20.0
    assert out.v[0] == pytest.approx(5.324809094945185e-4, rel=1e-12)
    assert out.delta[0] == pytest.approx(1.065529798518496e-6, rel=1e-9)
    assert out.x[0] == out.delta[0]
    assert out.a[0] == pytest.approx(5.324809094945185e-4 / TS, rel=1e-12)
    assert out.intention[0] == Intention.QUIESCENCE
    assert out.v[1:] == (0.0,) * 5 and out.delta[1:] == (0.0,) * 5  # axes are independent


def test_euler_first_step_by_hand() -> None:
    model = make_model(paper_preset("fixed", "euler"))
    out = model.step(x_only(-30.0))
    # eq. 5: a = -20 / 150; eq. 4: v = a 0.004 = -5.333e-4; x = a 0.004^2 = -2.1333e-6
    assert out.a[0] == pytest.approx(-0.13333333333333333, rel=1e-12)
    assert out.v[0] == pytest.approx(-5.333333333333334e-4, rel=1e-12)
    assert out.delta[0] == pytest.approx(-2.1333333333333334e-6, rel=1e-12)


def test_proposed_two_steps_by_hand() -> None:
    model = make_model(no_tank(paper_preset("proposed", "zoh")))
    model.step(x_only(30.0))  # quiescence: as the fixed model, v1 = 5.324809094945185e-4
    out = model.step(x_only(30.0))
    # a_b = v1 / 0.004 = 0.13312022737362963 -> acceleration; b = 120 - 40 a_b = 114.67519090505482;
    # m = b 150 / 120 + 1000 exp(8 (a_b - 1.75)) = 143.34640067014743; ZOH from v1 with f = 20 gives
    # v2 = 1.0879764027701966e-3, delta = 3.2415071429798105e-6
    assert out.intention[0] == Intention.ACCELERATION
    assert out.b[0] == pytest.approx(114.67519090505482, rel=1e-12)
    assert out.m[0] == pytest.approx(143.34640067014743, rel=1e-12)
    assert out.v[0] == pytest.approx(1.0879764027701966e-3, rel=1e-10)
    assert out.delta[0] == pytest.approx(3.2415071429798105e-6, rel=1e-8)


@settings(max_examples=50, deadline=None)
@given(
    f=st.floats(min_value=-200.0, max_value=200.0, allow_nan=False),
    m=st.floats(min_value=1.0, max_value=500.0),
    b=st.floats(min_value=5.0, max_value=500.0),
    n=st.integers(min_value=1, max_value=600),
)
def test_zoh_matches_the_analytic_step_response(f: float, m: float, b: float, n: int) -> None:
    axis = AxisParams(m_d=m, b_d=b, b_min=b, b_max=b, deadband=0.0)
    params = ModelParams(model="fixed", axes=(axis,) * 6, tank=TankParams(enabled=False))
    model = make_model(params)
    for _ in range(n):
        out = model.step([f] * 6)
    t, tau = n * TS, m / b
    v = (f / b) * (1.0 - math.exp(-t / tau))  # eq. 3: first order, gain 1/b, time constant m/b
    x = (f / b) * (t - tau * (1.0 - math.exp(-t / tau)))
    scale = abs(f) / b + 1e-12
    assert out.v[0] == pytest.approx(v, rel=1e-9, abs=1e-12 * scale)
    assert out.x[0] == pytest.approx(x, rel=1e-8, abs=1e-12 * scale)


def test_euler_overshoot_is_clamped_at_zero() -> None:
    # b Ts / m = 100 * 0.004 / 0.1 = 4: plain Euler would give v(k) = -3 v(k-1) after release
    axis = AxisParams(m_d=0.1, b_d=100.0, b_min=100.0, b_max=100.0, deadband=0.0)
    model = make_model(ModelParams(model="fixed", discretisation="euler", axes=(axis,) * 6))
    for _ in range(3):
        before = model.step([1.0] * 6)
    assert all(v > 0 for v in before.v)
    out = model.step(ZERO)
    assert out.v == (0.0,) * 6
    assert out.delta == (0.0,) * 6


def test_non_finite_wrench_holds() -> None:
    model = make_model(cell_preset())
    out = model.step([math.nan, math.inf, -math.inf, 0.0, 0.0, 0.0])
    assert out.v == (0.0,) * 6 and out.f == (0.0,) * 6
    assert model.nonfinite == 3
    with pytest.raises(ValueError, match="6 components"):
        model.step([1.0, 2.0])


def test_reset_and_state() -> None:
    model = make_model(cell_preset("reference"))
    for _ in range(100):
        model.step([40.0, -30.0, 25.0, 8.0, -8.0, 6.0])
    assert all(abs(v) > 0 for v in model.state.v)
    model.reset()
    s = model.state
    assert s.v == s.a == s.x == (0.0,) * 6
    assert s.intention == (Intention.QUIESCENCE,) * 6
    assert s.b == tuple(ax.b_d for ax in model.params.axes)
    assert s.m == tuple(ax.m_d for ax in model.params.axes)


def test_make_model_and_names() -> None:
    assert MODELS == ("fixed", "reference", "proposed", "guarded")
    for name, cls in zip(MODELS, (FixedModel, ReferenceModel, ProposedModel, GuardedModel), strict=True):
        model = make_model(cell_preset(name))
        assert isinstance(model, cls) and isinstance(model, AdmittanceModel)
        assert model.name == name


def test_release_stops_and_rests() -> None:
    """Push, release: every model comes to rest (quiescence, v exactly 0), the proposed one first."""
    times = {}
    for name in MODELS:
        model = make_model(cell_preset(name))
        for _ in range(750):
            model.step(x_only(40.0))
        for k in range(5000):
            out = model.step(ZERO)
            if out.intention[0] == Intention.QUIESCENCE:
                times[name] = k
                break
        assert out.v[0] == 0.0 and out.delta[0] == 0.0
    assert times["proposed"] < times["fixed"]


# --- properties of the laws over random force sequences ---------------------------------------------

wrench_seq = laws.wrench_sequences(120.0, 20)
holds = laws.hold_counts(150, 20)


@settings(max_examples=60, deadline=None)
@given(laws.PRESETS, laws.DISCRETISATIONS, wrench_seq, holds)
def test_proposed_laws_stay_in_their_bands(preset: str, disc: str, wrenches, ns) -> None:
    params = laws.preset_params(preset, "proposed", disc)
    model = make_model(params)
    for prev, out in laws.drive(model, wrenches, ns):
        for j, p in enumerate(params.axes):
            b, m, it = out.b[j], out.m[j], out.intention[j]
            abs_a = abs(prev.a[j])
            guarded = params.tank.enabled
            if it == Intention.QUIESCENCE:
                assert (b, m) == (p.b_d, p.m_d) or (guarded and b == p.b_d and m <= p.m_d)
            elif it == Intention.ACCELERATION:
                assert p.b_min <= b <= p.b_d
                if not guarded:
                    assert m >= b * p.m_d / p.b_d
            elif it == Intention.DECELERATION:
                assert p.b_d <= b <= p.b_max
                assert m <= b * p.m_d / p.b_d + 1e-9  # Lambda <= 1
                if not guarded:
                    assert m >= (1.0 - p.alpha) * b * p.m_d / p.b_d - 1e-9  # Lambda >= 1 - alpha
            else:
                assert b == pytest.approx(p.b_d + p.l2 * abs_a)
                assert m == p.m_0 or (guarded and m <= p.m_0)
            assert math.isfinite(out.v[j]) and m > 0 and b > 0


@settings(max_examples=40, deadline=None)
@given(laws.PRESETS, laws.DISCRETISATIONS, wrench_seq, holds)
def test_reference_damping_stays_between_its_targets(preset: str, disc: str, wrenches, ns) -> None:
    params = laws.preset_params(preset, "reference", disc)
    model = make_model(params)
    for _prev, out in laws.drive(model, wrenches, ns):
        for j, p in enumerate(params.axes):
            lo, hi = min(p.ref_b_low, p.b_d), max(p.ref_b_high, p.b_d)
            assert lo - 1e-9 <= out.b[j] <= hi + 1e-9


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(MODELS), laws.PRESETS, laws.DISCRETISATIONS, wrench_seq, holds,
       st.integers(min_value=1, max_value=3000))
def test_no_force_never_reverses_velocity(model_name, preset, disc, wrenches, ns, n_free) -> None:
    laws.assert_coasts_to_rest(make_model(laws.preset_params(preset, model_name, disc)), wrenches, ns, n_free)
