"""The supervisor's live limits and walls (services/safety_walls/params.py): names, bounds, the walls'
own checks, the pose inside the new walls, and the rest rule that refuses whatever is not known rest."""

from __future__ import annotations

import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.cell import CellSpec, Limits
from common.messages import ZERO6, RobotState, Vec6
from core.payload import PayloadParams
from core.vectors import AXES, Zone
from core.walls import WallAxis, WallParams, orientation_coordinates, zones
from services.safety_walls import params
from services.safety_walls.config import SafetyConfig
from services.safety_walls.supervisor import SupervisorParams, supervisor_params

TS = 0.004
MS = 1_000_000
CENTRE = (1.0, 0.0, 1.0)
WALLS = WallParams(
    position=tuple(WallAxis(lo=c - 0.3, hi=c + 0.3, margin=0.05, h=0.005) for c in CENTRE),  # type: ignore[arg-type]  # three by construction
    orientation=(WallAxis(lo=-0.2, hi=0.2, margin=0.1, h=0.02),) * 3,
    centre_abc=(0.0, 0.0, math.pi))
POSE: Vec6 = (1.0, 0.0, 1.0, 0.0, 0.0, math.pi)


def sp() -> SupervisorParams:
    """The supervisor's parameters for the walls above, everything else the defaults."""
    cell = CellSpec(walls=WALLS, payload=PayloadParams(mass=0.0, com=(0.0, 0.0, 0.0)))
    return supervisor_params(SafetyConfig(cell=cell))


def test_names_list_the_speed_limits_and_every_wall_field() -> None:
    n = params.names(sp())
    assert n["limits.speed"] == 0.25 and n["limits.rot_speed"] == 0.5
    assert n["walls.x.hi"] == pytest.approx(1.3) and n["walls.rz.margin"] == 0.1
    assert len(n) == 2 + 6 * 4
    assert not {"limits.a_max", "limits.rot_a_max", "limits.horizon_cycles"} & set(n)  # robot_gw's too


def test_a_valid_change_changes_that_value_only() -> None:
    old = sp()
    new = params.with_value(old, "walls.y.hi", "0.25")
    assert new.walls.position[1].hi == 0.25 and new.walls.position[0] == old.walls.position[0]
    assert params.with_value(old, "limits.speed", 0.1).speed == 0.1
    assert msgspec.structs.replace(new, walls=old.walls) == old


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("walls.x.hi", "0.5", "$.walls.position[0]"),  # below lo: WallAxis's own check
    ("walls.x.margin", "-0.01", "$.walls.position[0].margin"),
    ("walls.rx.hi", "1.6", "$.walls"),  # the outer wall past 90 deg
    ("limits.speed", "2", "$.limits.speed"),
    ("limits.rot_speed", "0", "$.limits.rot_speed"),
    ("limits.a_max", "1", "not a parameter"),  # robot_gw brakes along it: not live
    ("walls.q.hi", "1", "not a parameter"),
    ("walls.x.hi", "fast", "expected a number"),
    ("walls.x.hi", "nan", "finite"),
    ("walls.x.hi", "inf", "finite"),
    ("walls.x.hi", None, "expected a number"),
    ("walls.x.hi", [1], "expected a number"),
])
def test_a_refused_value_names_the_field_and_the_reason(name: str, value: object, reason: str) -> None:
    with pytest.raises(params.ParamError) as exc:
        params.with_value(sp(), name, value)
    assert reason in str(exc.value)


NAMES = sorted(params.names(sp()))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(NAMES), st.floats(allow_nan=True, allow_infinity=True, width=64))
def test_every_accepted_value_is_a_valid_cell_spec(name: str, value: float) -> None:
    """Whatever is asked, a change either is refused or gives walls and limits the cell spec's own
    loader accepts, with that one value changed."""
    old = sp()
    try:
        new = params.with_value(old, name, value)
    except params.ParamError:
        return
    assert params.names(new)[name] == value
    assert {k: v for k, v in params.names(new).items() if k != name} == \
        {k: v for k, v in params.names(old).items() if k != name}
    msgspec.convert(msgspec.to_builtins(new.walls), WallParams)  # the checks run again: no error
    msgspec.convert({"speed": new.speed, "rot_speed": new.rot_speed}, Limits)


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 5), st.floats(-0.6, 0.6), st.sampled_from(("lo", "hi", "margin")), st.floats(-0.5, 0.5))
def test_a_wall_change_never_leaves_the_robot_beyond_or_deeper_outside(
        axis: int, offset: float, field: str, wall: float) -> None:
    """Accepted exactly when, on the changed axis, the new walls leave the robot not beyond the outer
    wall and not further outside the inner walls than the old ones did (inside stays inside)."""
    pose = list(POSE)
    pose[axis] += offset if axis < 3 else offset / 4  # rotations: small
    old = sp()
    base = 0.0 if field == "margin" else (CENTRE[axis] if axis < 3 else 0.0)
    try:
        new = params.with_value(old, f"walls.{AXES[axis]}.{field}", base + abs(wall) if field == "margin"
                                else base + wall)
    except params.ParamError:
        return
    ok = params.outside(new.walls, tuple(pose), axis, old.walls) == ""  # type: ignore[arg-type]  # six by construction

    def where(walls: WallParams) -> tuple[Zone, float]:
        rot = orientation_coordinates((pose[3], pose[4], pose[5]), walls.centre_abc)
        x = (*pose[0:3], *rot)[axis]
        ax = (*walls.position, *walls.orientation)[axis]
        return zones((pose[0], pose[1], pose[2]), rot, walls)[axis], max(0.0, x - ax.hi, ax.lo - x)

    z_new, d_new = where(new.walls)
    z_old, d_old = where(old.walls)
    assert ok == (z_new is not Zone.BEYOND and d_new <= d_old)
    if z_old is Zone.INSIDE and ok:
        assert z_new is Zone.INSIDE  # a robot inside stays inside


def test_outside_names_the_axis_and_judges_only_the_changed_one() -> None:
    new = params.with_value(sp(), "walls.z.lo", "0.9")
    new = params.with_value(new, "walls.z.hi", "0.95")
    assert "z at 1.0000 is beyond" in params.outside(new.walls, POSE, params.wall_axis("walls.z.hi"))
    assert "z at" in params.outside(new.walls, POSE)  # all six
    between = params.with_value(new, "walls.z.hi", "0.97")  # z = 1.0: 30 mm out, 20 mm inside the outer
    wider = params.with_value(between, "walls.z.lo", "0.8")  # still 30 mm out: no deeper, allowed
    assert params.outside(wider.walls, POSE, 2, between.walls) == ""
    assert params.outside(between.walls, POSE, 2, wider.walls) == ""  # the same depth either way
    deeper = params.with_value(between, "walls.z.hi", "0.96")
    assert "z at 1.0000 is between" in params.outside(deeper.walls, POSE, 2, between.walls)
    assert params.outside(between.walls, POSE, 2, deeper.walls) == ""  # back out: shallower, allowed
    assert params.outside(new.walls, POSE, params.wall_axis("walls.x.hi")) == ""  # x is inside
    assert params.wall_axis("walls.rz.lo") == 5 and params.wall_axis("limits.speed") is None
    assert params.outside(WALLS, (math.nan, *POSE[1:])) != ""


# -- the rest rule ---------------------------------------------------------------------------------

def state(pose: Vec6 = POSE, step: Vec6 = ZERO6, commanded: Vec6 = ZERO6) -> RobotState:
    return RobotState(seq=1, stamp_ns=1, ipoc=4, pose=pose, last_step=step, commanded=commanded)


def watched(samples: list[tuple[RobotState | None, int]], beat_ms: int = 20) -> tuple[params.RestWatch, int]:
    """A rest watch fed one (state, age in ms) per heartbeat; (watch, the last beat's time)."""
    w = params.RestWatch(TS, 0.012)
    now = 0
    for s, age_ms in samples:
        now += beat_ms * MS
        w.observe(s, age_ms * MS, now)
    return w, now


STILL = [(state(), 2)] * 30  # 0.6 s of fresh still states at 50 Hz


def test_still_fresh_states_for_the_window_are_rest() -> None:
    w, now = watched(STILL)
    assert w.why_not(state(), 2 * MS, now, ZERO6) == ""


@pytest.mark.parametrize(("newest", "age_ms", "approved", "reason"), [
    (None, 0, ZERO6, "no robot state"),
    (state(), 13, ZERO6, "not known to be at rest"),  # stale: older than state_timeout
    (state(), -1, ZERO6, "not known to be at rest"),
    (state(step=(0.0001, 0, 0, 0, 0, 0)), 2, ZERO6, "moving"),  # 25 mm/s commanded now
    (state(step=(0, 0, 0, 0, 0, math.nan)), 2, ZERO6, "moving"),
    (state(), 2, (0.0001, 0, 0, 0, 0, 0), "last approved step"),
    (state(pose=(1.01, 0.0, 1.0, 0.0, 0.0, math.pi)), 2, ZERO6, "moved"),  # 10 mm from the window's
])
def test_what_is_not_rest_now(newest: RobotState | None, age_ms: int, approved: Vec6, reason: str) -> None:
    w, now = watched(STILL)
    assert reason in w.why_not(newest, age_ms * MS, now, approved)


def test_a_short_history_is_not_rest() -> None:
    w, now = watched(STILL[:10])  # 0.2 s watched
    assert "watched for" in w.why_not(state(), 2 * MS, now, ZERO6)
    w, now = watched([(None, 0)] * 40 + STILL[:10])  # no state, then 0.2 s: the history restarts
    assert "watched for" in w.why_not(state(), 2 * MS, now, ZERO6)


def test_a_stalled_heartbeat_is_not_rest() -> None:
    w = params.RestWatch(TS, 0.012)
    now = 0
    for k in range(40):
        now += (300 if k == 30 else 20) * MS  # one 0.3 s stall among 20 ms beats
        w.observe(state(), 2 * MS, now)
    assert "stalled heartbeat" in w.why_not(state(), 2 * MS, now, ZERO6)
    w, now = watched(STILL)
    assert "stalled heartbeat" in w.why_not(state(), 2 * MS, now + 200 * MS, ZERO6)  # none since


def test_a_heartbeat_too_slow_to_watch_the_window_is_not_rest() -> None:
    w, now = watched([(state(), 2)] * 6, beat_ms=200)  # 5 Hz: 3 looks in 0.5 s
    assert "heartbeat_hz too low" in w.why_not(state(), 2 * MS, now, ZERO6)


@settings(max_examples=300, deadline=None)
@given(st.integers(5, 29), st.sampled_from(("moving", "stale", "drift", "nan")),
       st.floats(1.05, 100.0))
def test_one_bad_sample_within_the_window_is_not_rest(at: int, kind: str, factor: float) -> None:
    """Any one heartbeat within the last 0.5 s that saw motion (a commanded step faster than the rest
    speed, by any factor), a stale state, a pose away from the others or a non-finite pose: refused."""
    samples = list(STILL)
    v = params.REST_SPEED_MPS * factor
    if kind == "moving":
        samples[at] = (state(step=(v * TS, 0, 0, 0, 0, 0)), 2)
    elif kind == "stale":
        samples[at] = (state(), 13)
    elif kind == "drift":
        samples[at] = (state(pose=(1.0, v * params.REST_WINDOW_S, 1.0, 0.0, 0.0, math.pi)), 2)
    else:
        samples[at] = (state(pose=(1.0, 0.0, math.inf, 0.0, 0.0, math.pi)), 2)
    w, now = watched(samples)
    assert w.why_not(state(), 2 * MS, now, ZERO6) != ""


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e-6, 1e-6), min_size=30, max_size=30), st.booleans())
def test_a_still_robot_is_rest_whatever_its_angles_wrap(jitter: list[float], flip: bool) -> None:
    """RIst noise of a micrometre and C reading +180 deg or -180 deg is still rest (no false refusal)."""
    samples = []
    for i, j in enumerate(jitter):
        c = -math.pi if (flip and i % 2) else math.pi
        samples.append((state(pose=(1.0 + j, 0.0, 1.0, 0.0, 0.0, c)), 2))
    w, now = watched(samples)
    assert w.why_not(state(), 2 * MS, now, ZERO6) == ""


def test_the_record_names_the_supervisor_and_no_blend() -> None:
    rec = params.change("walls.x.hi", 1.3, 1.25, 5, "operator")
    assert (rec.service, rec.blend_s, rec.by) == ("safety_walls", 0.0, "operator")
