"""The supervisor's rule: what it lets through, and what it never lets through."""

from __future__ import annotations

import math

import msgspec
from hypothesis import given, settings
from hypothesis import strategies as st

from common.cell import CellSpec
from common.messages import STATUS_OUT_OF_RANGE, ZERO6, ForceSample, MotionCommand, RobotState, Wrench, Zone
from core.payload import PayloadParams
from core.walls import WallAxis, WallParams
from services.safety_walls.config import SafetyConfig
from services.safety_walls.supervisor import SafetySupervisor, supervisor_params
from services.sensor_gw.rdt import Status

MS = 1_000_000
TS = 0.004
BOX = WallAxis(lo=-0.2, hi=0.2, margin=0.05, h=0.01)
ROT = WallAxis(lo=-0.3, hi=0.3, margin=0.1, h=0.02)
WALLS = WallParams(position=(BOX, BOX, BOX), orientation=(ROT, ROT, ROT), centre_abc=(0.0, 0.0, 0.0))
CONFIG = SafetyConfig(cell=CellSpec(walls=WALLS, payload=PayloadParams(mass=0.0, com=(0.0, 0.0, 0.0))))
A = CONFIG.cell.limits.a_max * TS * TS  # m: largest change of a step


def state(ipoc: int = 100, pose: tuple = ZERO6, last_step: tuple = ZERO6) -> RobotState:
    return RobotState(seq=1, stamp_ns=1, ipoc=ipoc, pose=pose, last_step=last_step)


def wrench(fx: float = 20.0, valid: bool = True) -> Wrench:
    return Wrench(seq=1, stamp_ns=1, force=(fx, 0.0, 0.0), torque=(0.0, 0.0, 0.0), valid=valid)


def cmd(delta: tuple, ipoc: int = 100) -> MotionCommand:
    return MotionCommand(seq=1, stamp_ns=1, ipoc=ipoc, delta=delta, velocity=tuple(d / TS for d in delta))


def fresh(sup: SafetySupervisor, c: MotionCommand, s: RobotState | None = None, w: Wrench | None = None):
    return sup.evaluate(c, s or state(c.ipoc), 1 * MS, w or wrench(), 1 * MS)


def test_small_step_inside_passes_unchanged() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    d = (1e-5, 0.0, 0.0, 0.0, 0.0, 0.0)  # 2.5 mm/s, well under every cap
    v = fresh(sup, cmd(d))
    assert v.approved and v.delta == d and not v.scaled
    assert v.zones == (Zone.INSIDE,) * 6


def test_speed_cap_scales_translation_to_250_mm_s() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    moving = state(pose=ZERO6, last_step=(0.25 * TS, 0, 0, 0, 0, 0))  # already at the cap
    v = fresh(sup, cmd((0.004, 0.0, 0.0, 0.0, 0.0, 0.0)), s=moving)  # 1 m/s asked
    assert v.approved and v.scaled
    assert math.isclose(v.delta[0], 0.25 * TS, rel_tol=1e-9)  # 1 mm per 4 ms cycle


def test_acceleration_cap_ramps_from_rest() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    v = fresh(sup, cmd((0.0008, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert math.isclose(v.delta[0], CONFIG.cell.limits.a_max * TS * TS, rel_tol=1e-9)


def test_the_ramp_starts_from_what_robot_gw_commanded_not_from_the_last_approval() -> None:
    """A restarted controller, a late pipeline: the state says what the robot was last told to do."""
    sup = SafetySupervisor(supervisor_params(CONFIG))
    fast = (0.0008, 0.0, 0.0, 0.0, 0.0, 0.0)
    sup.last_delta = fast
    v = fresh(sup, cmd(fast, ipoc=400), s=state(ipoc=400))  # robot_gw braked to rest meanwhile
    assert math.isclose(v.delta[0], A, rel_tol=1e-9)
    v = fresh(sup, cmd(fast, ipoc=404), s=state(ipoc=404, last_step=v.delta))
    assert math.isclose(v.delta[0], 2 * A, rel_tol=1e-9)


@settings(deadline=None)
@given(prev=st.floats(0.0, 0.001), req=st.floats(-0.001, 0.001))
def test_speeding_up_and_slowing_down_are_both_ramped(prev: float, req: float) -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    v = fresh(sup, cmd((req, 0.0, 0.0, 0.0, 0.0, 0.0), ipoc=100),
              s=state(ipoc=100, last_step=(prev, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert abs(v.delta[0] - prev) <= A * (1 + 1e-9)  # never a step change over a_max ts^2
    lo, hi = sorted((prev, req))
    assert lo - 1e-15 <= v.delta[0] <= hi + 1e-15  # between what was and what is asked
    if abs(req - prev) <= A:
        assert v.delta[0] == req
    assert len(v.plan) == CONFIG.cell.limits.horizon_cycles - 1 and all(p == v.delta for p in v.plan)


def test_approaching_the_outer_wall_at_full_speed_brakes_to_rest_at_the_wall() -> None:
    """Pushing at 250 mm/s toward +x: a ramp down, no zero step, rest at the outer wall. A weak eq. 12
    (large h) leaves the stop to the horizon's braking check."""
    weak = WallAxis(lo=-0.2, hi=0.2, margin=0.05, h=1.0)
    walls = WallParams(position=(weak, BOX, BOX), orientation=(ROT, ROT, ROT))
    sup = SafetySupervisor(supervisor_params(
        msgspec.structs.replace(CONFIG, cell=msgspec.structs.replace(CONFIG.cell, walls=walls))))
    pose = [0.15, 0, 0, 0, 0, 0]
    total = [0.0] * 6
    last = (0.25 * TS, 0.0, 0.0, 0.0, 0.0, 0.0)
    steps = []
    outer = BOX.hi + BOX.margin
    for k in range(400):
        ipoc = 100 + 4 * k
        s = RobotState(seq=k + 1, stamp_ns=1, ipoc=ipoc, pose=tuple(pose), last_step=last,
                       commanded=tuple(total))
        v = fresh(sup, cmd((0.002, 0, 0, 0, 0, 0), ipoc=ipoc), s=s)
        assert v.approved
        assert abs(v.delta[0] - last[0]) <= A * (1 + 1e-9)
        for i in range(6):
            total[i] += v.delta[i]
            pose[i] += v.delta[i]
        assert pose[0] <= outer
        last = v.delta
        steps.append(v.delta[0])
    assert steps[-1] < 1e-9  # at rest
    assert outer - 6 * A <= pose[0] <= outer  # at the wall (within the horizon's margin)
    assert min(steps[:50]) > 0.0
    assert sup.zones[0] == Zone.BETWEEN


@given(x=st.floats(-1e3, 1e3), bad=st.sampled_from([math.nan, math.inf, -math.inf]), i=st.integers(0, 5))
def test_non_finite_command_is_held_and_latches(x: float, bad: float, i: int) -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    d = [x * 1e-6] * 6
    d[i] = bad
    v = fresh(sup, cmd(tuple(d)))
    assert not v.approved and v.delta == ZERO6 and sup.latched
    # and it stays held until an explicit reset
    assert not fresh(sup, cmd(ZERO6)).approved
    sup.reset()
    assert fresh(sup, cmd(ZERO6)).approved


def test_stale_inputs_hold() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    d = (1e-5, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert not sup.evaluate(cmd(d), state(), 50 * MS, wrench(), 1 * MS).approved
    assert not sup.evaluate(cmd(d), state(), 1 * MS, wrench(), 50 * MS).approved
    assert not sup.evaluate(cmd(d), None, 0, wrench(), 1 * MS).approved
    assert not sup.evaluate(cmd(d), state(), 1 * MS, None, 0).approved
    assert not sup.latched  # stale inputs hold, they do not latch


def test_command_for_an_old_state_is_held() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    assert not fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0), ipoc=100), s=state(ipoc=200)).approved


def test_invalid_wrench_holds_and_a_long_run_latches() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    bad = wrench(valid=False)
    assert not fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)), w=bad).approved
    for _ in range(CONFIG.invalid_wrench_latch):
        sup.observe_wrench(bad, None)
    assert sup.latched


def test_one_overloaded_record_among_earlier_ones_latches_when_it_arrives() -> None:
    """The attack: a 1 ms, 1030 N overload between two cycles, never the newest sample of a cycle."""
    sup = SafetySupervisor(supervisor_params(CONFIG))
    spike = ForceSample(11, 11, (1030.0, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0, 11 * MS)
    calm = [ForceSample(k, k, (20.0 + 0.01 * k, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0, k * MS)
            for k in range(10)]
    msg = msgspec.structs.replace(wrench(), earlier=(*calm, spike), ft_sequence=12, recv_ns=12 * MS)
    assert fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)), w=msg).approved  # the newest alone looks fine ...
    sup.observe_wrench(msg, ZERO6)  # ... every record, as the message arrives
    assert sup.latched and "raw force 1030 N" in sup.latch_reason
    assert sup.samples_checked == 12
    assert not fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)), w=msg).approved


def test_a_saturated_record_latches_at_once_and_other_invalid_ones_only_in_a_long_run() -> None:
    """A reading beyond the sensor's range comes as an invalid record (zero force, the RDT out-of-range
    bits set): the true force is at least the range, so it is an overload, not a missing sample."""
    saturated = ForceSample(11, 11, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False,
                            int(Status.FT_OUT_OF_RANGE | Status.ERROR), 11 * MS)
    busy = ForceSample(11, 11, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False, int(Status.BUSY | Status.ERROR),
                       11 * MS)
    calm = [ForceSample(k, k, (20.0 + 0.01 * k, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0, k * MS)
            for k in range(10)]
    for bad, latches in ((saturated, True), (busy, False)):
        sup = SafetySupervisor(supervisor_params(CONFIG))
        msg = msgspec.structs.replace(wrench(), earlier=(*calm, bad), ft_sequence=12, recv_ns=12 * MS)
        sup.observe_wrench(msg, None)  # before any robot state too: nothing may start moving after it
        assert sup.latched is latches, bad
        if latches:
            assert "beyond the sensor's range" in sup.latch_reason
    assert STATUS_OUT_OF_RANGE == int(Status.FT_OUT_OF_RANGE | Status.GAGE_OUT_OF_RANGE)  # the codec's bits


def test_frozen_sensor_data_holds_until_it_moves_again() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    frozen = [ForceSample(k, k, (20.0, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0, k * MS) for k in range(60)]
    sup.observe_wrench(msgspec.structs.replace(wrench(), earlier=tuple(frozen)), ZERO6)
    v = fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)))
    assert not v.approved and v.reasons[0].startswith("sensor data frozen") and not sup.latched
    live = [ForceSample(60 + k, 60 + k, (20.0 + 0.01 * k, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0, (60 + k) * MS)
            for k in range(20)]
    sup.observe_wrench(msgspec.structs.replace(wrench(), earlier=tuple(live)), ZERO6)
    assert fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0))).approved


def test_external_force_over_limit_latches() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    assert not fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)), w=wrench(fx=400.0)).approved
    assert sup.latched


def test_payload_weight_is_not_an_external_force() -> None:
    # 40 kg hanging on the sensor reads -392 N along z (it pulls down); compensated, only the push is left.
    payload = PayloadParams(mass=40.0, com=(0.0, 0.0, 0.0))
    loaded = msgspec.structs.replace(CONFIG.cell, payload=payload)
    sup = SafetySupervisor(supervisor_params(msgspec.structs.replace(CONFIG, cell=loaded)))
    w = Wrench(seq=1, stamp_ns=1, force=(20.0, 0.0, -40.0 * 9.80665), torque=(0.0, 0.0, 0.0), valid=True)
    assert fresh(sup, cmd((1e-5, 0, 0, 0, 0, 0)), w=w).approved
    assert not sup.latched


steps = st.lists(st.tuples(*[st.floats(-0.01, 0.01)] * 6), min_size=1, max_size=300)


@settings(max_examples=60, deadline=None)
@given(steps=steps)
def test_executed_steps_never_pass_the_outer_wall_nor_the_caps_nor_the_ramp(steps: list) -> None:
    """Any command stream, executed exactly (relative mode), stays within the outer walls."""
    sup = SafetySupervisor(supervisor_params(CONFIG))
    pose = [0.0] * 6
    total = [0.0] * 6
    last = ZERO6
    ipoc = 0
    for d in steps:
        ipoc += 4
        s = RobotState(seq=1, stamp_ns=1, ipoc=ipoc, pose=tuple(pose), last_step=last, commanded=tuple(total))
        v = sup.evaluate(cmd(d, ipoc), s, 1 * MS, wrench(), 1 * MS)
        tn = math.sqrt(sum(x * x for x in v.delta[:3]))
        rn = math.sqrt(sum(x * x for x in v.delta[3:]))
        assert tn <= CONFIG.cell.limits.speed * TS + 1e-12
        assert rn <= CONFIG.cell.limits.rot_speed * TS + 1e-12
        assert math.dist(v.delta[:3], last[:3]) <= A * (1 + 1e-9) + 1e-15
        for i in range(6):
            pose[i] += v.delta[i]
            total[i] += v.delta[i]
        for i in range(3):
            assert BOX.lo - BOX.margin - 1e-12 <= pose[i] <= BOX.hi + BOX.margin + 1e-12
        last = v.delta


def test_refuses_to_arm_beyond_the_outer_wall() -> None:
    sup = SafetySupervisor(supervisor_params(CONFIG))
    outside = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)  # x beyond hi + margin = 0.25
    v = sup.evaluate(cmd((-1e-5, 0, 0, 0, 0, 0)), state(pose=outside), 1 * MS, wrench(), 1 * MS)
    assert not v.approved and v.zones[0] == Zone.BEYOND
    assert "beyond" in v.reasons[0]
