"""Virtual walls (eq. 11-12): hand-computed branches and the safety invariants as properties."""

import math
from pathlib import Path

import pytest
import yaml
from hypothesis import assume, given
from hypothesis import strategies as st

from common.config import ConfigError, from_mapping
from common.messages import Zone
from core.frames import apply_increment, exp9, log9, mul9
from core.units import RAD_PER_DEG
from core.walls import (
    WallAxis,
    WallParams,
    orientation_coordinates,
    wall_step,
    wall_steps,
    zone_of,
    zones,
)

AX = WallAxis(lo=-0.1, hi=0.1, margin=0.05, h=0.01)
OUTER = AX.hi + AX.margin  # 0.15 give or take rounding (0.1 + 0.05 is 0.15000000000000002)


# ---- hand-computed branches -------------------------------------------------------------------


def test_inside_passes_unchanged() -> None:
    assert wall_step(0.05, 0.002, AX) == (0.002, Zone.INSIDE)
    assert wall_step(0.1, 0.003, AX) == (0.003, Zone.INSIDE)  # on the inner wall is still inside


def test_between_toward_wall_is_attenuated_eq12() -> None:
    step, zone = wall_step(0.12, 0.001, AX)  # 20 mm past the inner wall, h = 10 mm: factor e^-2
    assert zone is Zone.BETWEEN
    assert step == pytest.approx(0.001 * 0.1353352832366127, rel=1e-12)
    step, zone = wall_step(-0.13, -0.001, AX)  # low side, 30 mm past: e^-3
    assert zone is Zone.BETWEEN
    assert step == pytest.approx(-0.001 * 0.049787068367863944, rel=1e-12)


def test_between_away_from_wall_passes() -> None:
    assert wall_step(0.12, -0.001, AX) == (-0.001, Zone.BETWEEN)
    assert wall_step(-0.13, 0.0005, AX) == (0.0005, Zone.BETWEEN)
    # eq. 12 read literally would attenuate this inward step (it overshoots the inner wall by
    # 40 mm from 10 mm past it); it moves away from the wall, so it passes
    assert wall_step(0.11, -0.05, AX) == (-0.05, Zone.BETWEEN)


def test_beyond_blocks_toward_and_passes_away() -> None:
    assert wall_step(0.16, 0.001, AX) == (0.0, Zone.BEYOND)
    assert wall_step(0.16, -0.001, AX) == (-0.001, Zone.BEYOND)
    assert wall_step(OUTER, 0.001, AX) == (0.0, Zone.BEYOND)  # on the outer wall counts as beyond
    assert wall_step(-0.2, -1.0, AX) == (0.0, Zone.BEYOND)
    assert wall_step(-0.2, 0.01, AX) == (0.01, Zone.BEYOND)


def test_off_centre_axis() -> None:
    ax = WallAxis(lo=1.0, hi=1.4, margin=0.1, h=0.05)  # centre 1.2
    assert wall_step(1.45, 0.002, ax)[0] == pytest.approx(0.002 / math.e, rel=1e-12)
    assert wall_step(0.95, -0.002, ax)[0] == pytest.approx(-0.002 / math.e, rel=1e-12)
    assert wall_step(1.25, 0.002, ax) == (0.002, Zone.INSIDE)


def test_a_step_never_crosses_the_outer_wall() -> None:
    step, zone = wall_step(0.09, 0.1, AX)  # from inside, 100 mm in one cycle
    assert zone is Zone.INSIDE
    assert 0.09 + step <= OUTER and step == pytest.approx(0.06, abs=1e-15)
    step, _ = wall_step(0.149, 1.0, AX)  # attenuated to e^-4.9 = 7.4 mm, still 6.4 mm too far
    assert 0.149 + step <= OUTER and step == pytest.approx(0.001, abs=1e-15)
    step, _ = wall_step(0.12, -1.0, AX)  # away from the high wall, but past the low outer wall
    assert 0.12 + step >= -OUTER and step == pytest.approx(-0.27, abs=1e-15)


def test_clip_is_exact_in_floating_point() -> None:
    # x + (upper - x) rounds to one ulp above upper for this pair: the clip must step back
    x, upper = -2.6782387193698542, 2.1617386735232973
    ax = WallAxis(lo=upper - 0.75, hi=upper - 0.25, margin=0.25, h=0.1)
    assert ax.hi + ax.margin == upper and x + (upper - x) > upper
    step, zone = wall_step(x, 100.0, ax)
    assert zone is Zone.BEYOND and x + step <= upper and x + step == pytest.approx(upper, abs=1e-15)


@pytest.mark.parametrize(
    ("x", "s", "zone"),
    [(math.nan, 0.001, Zone.BEYOND), (math.inf, -0.001, Zone.BEYOND), (0.0, math.nan, Zone.INSIDE),
     (0.12, math.inf, Zone.BETWEEN), (0.12, -math.inf, Zone.BETWEEN)],
)  # fmt: skip
def test_non_finite_input_holds_still(x: float, s: float, zone: Zone) -> None:
    assert wall_step(x, s, AX) == (0.0, zone)


# ---- properties --------------------------------------------------------------------------------

finite = st.floats(-10.0, 10.0, allow_nan=False)


@st.composite
def axes(draw: st.DrawFn) -> WallAxis:
    lo = draw(st.floats(-2.0, 2.0))
    width = draw(st.floats(1e-3, 2.0))
    margin = draw(st.floats(1e-4, 1.0))
    h = draw(st.floats(margin / 50.0, 1.0))
    return WallAxis(lo=lo, hi=lo + width, margin=margin, h=h)


@given(axes(), st.floats(0.0, 1.0), st.lists(st.floats(-1.0, 1.0), max_size=60))
def test_never_past_the_outer_wall_from_within(ax: WallAxis, where: float, steps: list) -> None:
    lower, upper = ax.lo - ax.margin, ax.hi + ax.margin
    x = min(upper, max(lower, lower + where * (upper - lower)))  # rounding may land one ulp outside
    for s in steps:
        x += wall_step(x, s, ax)[0]
        assert lower <= x <= upper


@given(axes(), st.floats(0.0, 5.0), st.booleans(), st.lists(st.floats(-1.0, 1.0), max_size=60))
def test_never_further_out_once_beyond(ax: WallAxis, past: float, high: bool, steps: list) -> None:
    x = ax.hi + ax.margin + past if high else ax.lo - ax.margin - past
    for s in steps:
        lower, upper = min(ax.lo - ax.margin, x), max(ax.hi + ax.margin, x)
        x += wall_step(x, s, ax)[0]
        assert lower <= x <= upper


@given(axes(), finite, st.floats(0.0, 1.0))
def test_steps_away_from_the_wall_pass_unchanged(ax: WallAxis, x: float, size: float) -> None:
    centre = 0.5 * (ax.lo + ax.hi)
    step = -size if x >= centre else size
    assume(min(ax.lo - ax.margin, x) <= x + step <= max(ax.hi + ax.margin, x))
    assert wall_step(x, step, ax)[0] == step


@given(axes(), st.floats(0.0, 1.0), st.floats(-1.0, 1.0))
def test_inside_steps_pass_exactly(ax: WallAxis, where: float, step: float) -> None:
    x = ax.lo + where * (ax.hi - ax.lo)
    assume(ax.lo - ax.margin <= x + step <= ax.hi + ax.margin)
    assert wall_step(x, step, ax) == (step, Zone.INSIDE)


@given(axes(), st.floats(0.0, 1.0, exclude_max=True, exclude_min=True), st.booleans(), st.floats(1e-9, 1e-3))
def test_attenuation_factor_between_walls(ax: WallAxis, where: float, high: bool, size: float) -> None:
    depth = where * ax.margin
    x, step = (ax.hi + depth, size) if high else (ax.lo - depth, -size)
    assume(zone_of(x, ax) is Zone.BETWEEN)
    passed, _ = wall_step(x, step, ax)
    factor = passed / step
    assert 0.0 < factor <= 1.0
    depth = x - ax.hi if high else ax.lo - x
    lands = x + step * math.exp(-depth / ax.h)
    if (lands < ax.hi + ax.margin) if high else (lands > ax.lo - ax.margin):  # not clipped
        assert factor == pytest.approx(math.exp(-depth / ax.h), rel=1e-9)


@given(axes(), st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.booleans(), st.floats(1e-6, 1.0))
def test_closer_to_the_outer_wall_passes_less(
    ax: WallAxis, a: float, b: float, high: bool, size: float
) -> None:
    near, far = sorted((a, b))  # distances from the centre, on one side
    centre = 0.5 * (ax.lo + ax.hi)
    sign = 1.0 if high else -1.0
    f_near = wall_step(centre + sign * near, sign * size, ax)[0] / (sign * size)
    f_far = wall_step(centre + sign * far, sign * size, ax)[0] / (sign * size)
    assert 0.0 <= f_far <= f_near <= 1.0


# ---- six axes, orientation ---------------------------------------------------------------------

ROT = WallAxis(lo=-10 * RAD_PER_DEG, hi=10 * RAD_PER_DEG, margin=5 * RAD_PER_DEG, h=1 * RAD_PER_DEG)
PARAMS = WallParams(position=(AX, AX, AX), orientation=(ROT, ROT, ROT), centre_abc=(0.4, -0.2, 3.0))


def test_wall_steps_position_matches_wall_step() -> None:
    pos, delta = (0.05, 0.12, 0.16), (0.001, 0.001, 0.001, 0.0, 0.0, 0.0)
    out, zs = wall_steps(pos, (0.0, 0.0, 0.0), delta, PARAMS)
    assert out[:3] == tuple(wall_step(p, d, AX)[0] for p, d in zip(pos, delta, strict=False))
    assert zs == (Zone.INSIDE, Zone.BETWEEN, Zone.BEYOND, Zone.INSIDE, Zone.INSIDE, Zone.INSIDE)
    assert out[3:] == (0.0, 0.0, 0.0)


def test_orientation_inside_passes_exactly() -> None:
    delta = (0.0, 0.0, 0.0, 0.001, -0.002, 0.0005)
    out, zs = wall_steps((0.0, 0.0, 0.0), (0.05, -0.1, 0.02), delta, PARAMS)
    assert out == delta and all(z is Zone.INSIDE for z in zs)


def test_orientation_between_is_attenuated_about_that_axis() -> None:
    phi = (ROT.hi + 2 * RAD_PER_DEG, 0.0, 0.0)  # 2 deg past the inner wall about x: factor e^-2
    out, zs = wall_steps((0.0, 0.0, 0.0), phi, (0.0, 0.0, 0.0, 1e-3, 0.0, 0.0), PARAMS)
    assert zs[3] is Zone.BETWEEN
    assert out[3] == pytest.approx(1e-3 * math.exp(-2.0), rel=1e-9)
    assert abs(out[4]) < 1e-15 and abs(out[5]) < 1e-15
    out, _ = wall_steps((0.0, 0.0, 0.0), phi, (0.0, 0.0, 0.0, -1e-3, 0.0, 0.0), PARAMS)
    assert out[3] == -1e-3  # away from the wall


def test_orientation_beyond_blocks_outward_only() -> None:
    phi = (0.0, -(ROT.hi + ROT.margin + 0.01), 0.0)
    out, zs = wall_steps((0.0, 0.0, 0.0), phi, (0.0, 0.0, 0.0, 0.0, -1e-3, 0.0), PARAMS)
    assert zs[4] is Zone.BEYOND and max(abs(v) for v in out[3:]) < 1e-15
    out, _ = wall_steps((0.0, 0.0, 0.0), phi, (0.0, 0.0, 0.0, 0.0, 1e-3, 0.0), PARAMS)
    assert out[4] == 1e-3


def test_wall_steps_non_finite_holds_still() -> None:
    out, zs = wall_steps((0.0, math.nan, 0.0), (0.0, 0.0, 0.0), (1e-3, 1e-3, 1e-3, 1e-3, 0.0, 0.0), PARAMS)
    assert out == (1e-3, 0.0, 1e-3, 1e-3, 0.0, 0.0) and zs[1] is Zone.BEYOND
    out, _ = wall_steps((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1e-3, math.nan, 0.0), PARAMS)
    assert out[3:] == (0.0, 0.0, 0.0)


def test_orientation_coordinates() -> None:
    c = PARAMS.centre_abc
    assert max(abs(v) for v in orientation_coordinates(c, c)) < 1e-15
    d = (0.03, -0.05, 0.08)
    assert orientation_coordinates(apply_increment(c, d), c) == pytest.approx(d, abs=1e-12)


small_rot = st.tuples(*[st.floats(-0.05, 0.05)] * 3)


@given(st.tuples(*[st.floats(-1.0, 1.0)] * 3), st.lists(small_rot, max_size=40))
def test_orientation_never_past_the_outer_wall(where: tuple, steps: list) -> None:
    outer = ROT.hi + ROT.margin
    phi = tuple(w * outer for w in where)
    r = exp9(*phi)
    for d in steps:
        out, _ = wall_steps((0.0, 0.0, 0.0), phi, (0.0, 0.0, 0.0, *d), PARAMS)
        r = mul9(exp9(*out[3:]), r)  # the robot applies the approved increment in the base frame
        phi = log9(r)
        assert all(abs(v) <= outer + 1e-12 for v in phi)


def test_zones_of_defaults_far_from_origin_are_beyond() -> None:
    zs = zones((1.2, 0.0, 1.0), (0.0, 0.0, 0.0), WallParams())
    assert zs[0] is Zone.BEYOND and zs[2] is Zone.BEYOND and zs[1] is Zone.INSIDE


# ---- configuration ----------------------------------------------------------------------------


def test_the_documented_example_loads() -> None:
    doc = (Path(__file__).resolve().parent.parent / "docs" / "WALLS-AND-PAYLOAD.md").read_text()
    text = doc.split("```yaml\n", 1)[1].split("```", 1)[0]
    p = from_mapping(yaml.safe_load(text), WallParams, "docs example")
    assert p.position[0].lo == 0.9 and p.orientation[2].hi == 0.52


def test_defaults_are_valid_and_round_trip_through_config() -> None:
    import msgspec

    p = WallParams()
    assert from_mapping(msgspec.to_builtins(p), WallParams) == p


def _axis(**kw: float) -> dict:
    return {"lo": -0.1, "hi": 0.1, "margin": 0.05, "h": 0.01} | kw


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        ({"position": [_axis(), _axis(lo=0.2), _axis()]}, ("$.position[1]", "lo (0.2) must be below hi")),
        ({"position": [_axis(h=0.0), _axis(), _axis()]}, ("$.position[0].h", "> 0")),
        ({"position": [_axis(), _axis(margin=-1.0), _axis()]}, ("$.position[1].margin",)),
        ({"position": [_axis(), _axis()]}, ("$.position", "length")),
        ({"position": [_axis(), _axis(), _axis(width=1.0)]}, ("width",)),
        ({"orientation": [_axis(hi=1.53), _axis(), _axis()]}, ("orientation[0]", "90 deg")),
        ({"centre_abc": [0.0, 0.0]}, ("$.centre_abc",)),
    ],
)
def test_bad_walls_are_refused_with_path(data: dict, fragments: tuple) -> None:
    with pytest.raises(ConfigError) as err:
        from_mapping(data, WallParams, "walls.yaml")
    for f in fragments:
        assert f in str(err.value)


def test_direct_construction_is_checked() -> None:
    with pytest.raises(ValueError, match="below hi"):
        WallAxis(lo=1.0, hi=1.0, margin=0.1, h=0.1)
    with pytest.raises(ValueError, match="finite"):
        WallAxis(lo=math.nan, hi=1.0, margin=0.1, h=0.1)
    with pytest.raises(ValueError, match="h"):
        WallAxis(lo=0.0, hi=1.0, margin=0.1, h=0.0)
