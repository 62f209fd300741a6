"""The gate: which correction reaches the robot. Safety invariants as properties, reasons as examples."""

from __future__ import annotations

import itertools
import math
import re

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.config import ConfigError, from_mapping
from common.messages import ApprovedCommand
from core.limits import A_MAX_MPS2, ROT_A_MAX_RADPS2
from core.units import DEG_PER_RAD, MM_PER_M
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.gate import (
    APPLIED,
    AT_REST,
    BRAKING,
    BRAKING_EVENTS,
    CONTINUED,
    CYCLE_OUTCOMES,
    DUPLICATE,
    EPOCH_CONFLICT,
    EPOCH_MISMATCH,
    FUTURE,
    HOLD,
    LATCHED,
    NO_COMMAND,
    NO_SUPERVISOR,
    NON_FINITE,
    OVER_LIMIT,
    RAMP_LIMITED,
    RAMP_MISMATCH,
    STALE,
    EpochWatch,
    Gate,
    SupervisorView,
    to_rsi,
)

STEP = 4  # IPOC units per cycle
MAX_AGE = 4
LIM_MM = 1.5
LIM_DEG = 0.25
STALE_S = 0.1
TS = 0.004
A = A_MAX_MPS2 * TS * TS  # m: largest change of a step
AR = ROT_A_MAX_RADPS2 * TS * TS
OK = SupervisorView(present=True, heartbeat_age_s=0.01, epoch=7)


def gate() -> Gate:
    return Gate(ipoc_per_cycle=STEP, max_age_cycles=MAX_AGE, max_step_mm=LIM_MM, max_step_deg=LIM_DEG,
                heartbeat_stale_s=STALE_S, ts=TS)


def cmd(seq: int, ipoc: int, delta=(A / 2, 0, 0, 0, 0, 0), epoch: int = 7, plan=(), **kw) -> ApprovedCommand:
    return ApprovedCommand(seq=seq, stamp_ns=1, ipoc=ipoc, delta=tuple(delta), epoch=epoch,
                           plan=tuple(tuple(p) for p in plan), **kw)


def test_axis_mapping_x_y_z_mm_and_a_about_z_b_about_y_c_about_x() -> None:
    assert to_rsi((0.001, 0.002, 0.003, 0.01, 0.02, 0.03)) == pytest.approx(
        (1.0, 2.0, 3.0, 0.03 * DEG_PER_RAD, 0.02 * DEG_PER_RAD, 0.01 * DEG_PER_RAD))
    assert MM_PER_M == 1000.0 and DEG_PER_RAD == pytest.approx(57.29577951308232)


def test_fresh_command_is_applied_then_the_robot_brakes_to_rest() -> None:
    g = gate()
    c = cmd(1, 100)
    assert g.decide(100, c, OK) == (APPLIED, pytest.approx((A / 2 * 1000, 0, 0, 0, 0, 0)))
    assert g.decide(104, c, OK) == (BRAKING, HOLD)  # horizon over, the step was under A: rest at once
    assert g.decide(108, c, OK) == (AT_REST, HOLD)
    assert g.counters[APPLIED] == 1 and g.counters[NO_COMMAND] == 2 and g.counters[BRAKING_EVENTS] == 1


def test_a_late_approval_is_covered_by_the_previous_ones_horizon() -> None:
    g = gate()
    d = (A, 0, 0, 0, 0, 0)
    assert g.decide(100, cmd(1, 100, d, plan=[d, d]), OK)[0] == APPLIED
    assert g.decide(104, None, OK) == (CONTINUED, pytest.approx((A * 1000, 0, 0, 0, 0, 0)))
    d2 = (2 * A, 0, 0, 0, 0, 0)
    assert g.decide(108, cmd(2, 108, d2, plan=[d2]), OK)[0] == APPLIED
    assert g.decide(112, cmd(3, 108, d2, plan=[d2]), OK)[0] == CONTINUED  # the late one, index 1


def test_a_step_jump_is_ramped_and_counted() -> None:
    g = gate()
    big = (0.001, 0, 0, 0, 0, 0)  # 1 mm from rest: far over A
    out, corr = g.decide(100, cmd(1, 100, big, plan=[big] * 3), OK)
    assert out == APPLIED and corr[0] == pytest.approx(A * 1000)
    assert g.counters[RAMP_LIMITED] == 1
    assert g.decide(104, None, OK)[1][0] == pytest.approx(2 * A * 1000)


def test_supervisor_gone_mid_motion_brakes_along_the_ramp() -> None:
    g = gate()
    for k in range(40):  # ramp up to 30 A per cycle
        d = (min(30, k + 1) * A, 0, 0, 0, 0, 0)
        g.decide(100 + 4 * k, cmd(k + 1, 100 + 4 * k, d), OK)
    gone = SupervisorView(present=False, heartbeat_age_s=0.01, epoch=7)
    steps = []
    for k in range(40, 80):
        assert g.decide(100 + 4 * k, None, gone)[0] in (BRAKING, AT_REST)
        steps.append(g.prev[0])
    assert steps[0] == pytest.approx(29 * A)
    assert all(b <= a for a, b in itertools.pairwise(steps))
    assert steps[29] == 0.0 and max(abs(a - b) for a, b in itertools.pairwise(steps)) <= A + 1e-15
    assert g.counters[BRAKING_EVENTS] == 1


def test_an_invalid_packet_mid_motion_is_a_braking_step_and_drops_the_approval() -> None:
    g = gate()
    d = (20 * A, 0, 0, 0, 0, 0)
    for k in range(25):  # ramp up to 20 A per cycle on approvals with a long horizon
        g.decide(100 + 4 * k, cmd(k + 1, 100 + 4 * k, d, plan=[d, d]), OK)
    assert g.prev[0] == pytest.approx(20 * A)
    out, corr = g.brake()  # robot_gw's answer to an invalid <Rob> with a readable IPOC
    assert out == BRAKING and corr[0] == pytest.approx(19 * A * 1000)  # a ramp step, never a zero step
    assert g.current is None  # the approval's horizon no longer counts: doubt brakes
    assert g.decide(g.prev_ipoc + STEP, None, OK)[0] == BRAKING  # and the next cycle brakes on
    g2 = gate()
    assert g2.brake() == (AT_REST, HOLD)  # at rest, an invalid packet is a zero step


@pytest.mark.parametrize(("command", "sup", "reason"), [
    (cmd(1, 100 - (MAX_AGE + 1) * STEP, plan=[(0,) * 6] * 6), OK, STALE),
    (cmd(1, 100 - 1 * STEP), OK, STALE),  # no horizon: its own IPOC only
    (cmd(1, 104), OK, FUTURE),
    (cmd(1, 100, (0.0016, 0, 0, 0, 0, 0)), OK, OVER_LIMIT),  # 1.6 mm > 1.5 mm
    (cmd(1, 100, (0.001, 0.001, 0.001, 0, 0, 0)), OK, OVER_LIMIT),  # norm 1.73 mm, each axis within
    (cmd(1, 100, (0, 0, 0, 0, 0, math.radians(0.3))), OK, OVER_LIMIT),
    (cmd(1, 100, plan=[(0.002, 0, 0, 0, 0, 0)]), OK, OVER_LIMIT),  # a plan step over the limit
    (cmd(1, 100, plan=[(0, 0, 0, 0, 0, 0)] * 20), OK, OVER_LIMIT),  # a horizon far too long
    (cmd(1, 100, (math.nan, 0, 0, 0, 0, 0)), OK, NON_FINITE),
    (cmd(1, 100, (0, 0, 0, 0, math.inf, 0)), OK, NON_FINITE),
    (cmd(1, 100, plan=[(0, math.nan, 0, 0, 0, 0)]), OK, NON_FINITE),
    (cmd(1, 100, (1e308, 0, 0, 0, 0, 0)), OK, OVER_LIMIT),
    (cmd(1, 100, a_max=A_MAX_MPS2 * 2), OK, RAMP_MISMATCH),
    (cmd(1, 100), SupervisorView(present=False, heartbeat_age_s=0.01, epoch=7), NO_SUPERVISOR),
    (cmd(1, 100), SupervisorView(present=True, heartbeat_age_s=None, epoch=7), NO_SUPERVISOR),
    (cmd(1, 100), SupervisorView(present=True, heartbeat_age_s=STALE_S * 1.01, epoch=7), NO_SUPERVISOR),
    (cmd(1, 100), SupervisorView(present=True, heartbeat_age_s=math.nan, epoch=7), NO_SUPERVISOR),
    (cmd(1, 100), SupervisorView(present=True, heartbeat_age_s=0.01, latched=True, epoch=7), LATCHED),
    (cmd(1, 100, epoch=6), OK, EPOCH_MISMATCH),
])
def test_every_reason_is_refused_and_counted(command, sup, reason) -> None:
    g = gate()
    assert g.decide(100, command, sup) == (AT_REST, HOLD)
    assert g.counters[reason] == 1 and g.last_applied is None


def test_recent_command_within_its_horizon_is_applied_and_replay_or_duplicate_is_not() -> None:
    g = gate()
    assert g.decide(108, cmd(5, 100, plan=[(A / 2, 0, 0, 0, 0, 0)] * 2), OK)[0] == CONTINUED  # 2 cycles old
    assert g.decide(112, cmd(5, 112), OK)[0] == BRAKING  # same (epoch, seq), new object: refused
    assert g.counters[DUPLICATE] == 1
    assert g.decide(116, cmd(3, 116), OK) == (AT_REST, HOLD)  # an older seq replayed
    assert g.counters[DUPLICATE] == 2
    assert g.decide(120, cmd(6, 120), OK)[0] == APPLIED


def test_supervisor_restart_new_epoch_with_seq_from_one_is_accepted_old_epoch_is_not() -> None:
    g = gate()
    assert g.decide(100, cmd(900, 100, epoch=7), OK)[0] == APPLIED
    new = SupervisorView(present=True, heartbeat_age_s=0.0, epoch=8)
    assert g.decide(104, cmd(1, 104, epoch=8), new)[0] == APPLIED
    old = SupervisorView(present=True, heartbeat_age_s=0.0, epoch=7)
    assert g.decide(108, cmd(901, 108, epoch=7), old)[0] == BRAKING  # a replaced run: refused for good
    assert g.counters[EPOCH_CONFLICT] == 1


def test_a_restarted_supervisor_is_followed_whatever_its_epoch_number() -> None:
    """The epoch is a run's identity, not a time: a smaller one (a clock stepped back) is a new run."""
    g = gate()
    assert g.decide(100, cmd(900, 100, epoch=10**18), SupervisorView(True, 0.0, epoch=10**18))[0] == APPLIED
    back = SupervisorView(present=True, heartbeat_age_s=0.0, epoch=5)
    assert g.decide(104, cmd(1, 104, epoch=5), back)[0] == APPLIED
    assert g.decide(108, cmd(1, 108, epoch=5), back)[0] == BRAKING  # seq 1 again: a duplicate
    assert g.counters[DUPLICATE] == 1 and g.counters["supervisor_epochs"] == 2


def test_epoch_watch_holds_while_a_replaced_run_still_beats() -> None:
    w = EpochWatch()
    w.observe(7, 0.0)
    w.observe(8, 1.0)  # a restart: 8 replaces 7
    assert not w.conflict(1.0)
    w.observe(7, 1.5)  # the old run is alive after all
    assert w.conflict(1.6) and w.conflict(2.4) and not w.conflict(2.6)
    assert w.current == 8 and w.conflicts == 1


def test_require_ok_holds_while_the_supervisor_says_not_ok() -> None:
    g = Gate(require_ok=True)
    sup = SupervisorView(present=True, heartbeat_age_s=0.0, ok=False)
    assert g.decide(100, cmd(1, 100, epoch=0), sup) == (AT_REST, HOLD)
    assert g.counters[NO_SUPERVISOR] == 1


def test_the_state_reports_what_was_commanded() -> None:
    g = gate()
    d = (A, 0, 0, 0, 0, 0)
    g.decide(100, cmd(1, 100, d, wall_gain=(0.5, 1, 1, 1, 1, 1)), OK)
    assert g.prev == pytest.approx(d) and g.prev_ipoc == 100 and g.prev_gain[0] == 0.5
    assert g.prev_source == 100
    assert not g.prev_braking and g.commanded[0] == pytest.approx(A)
    g.decide(104, None, OK)
    assert g.prev_braking and g.commanded[0] == pytest.approx(A) and g.prev_source == 0


# --- properties over arbitrary sequences --------------------------------------------------------------
values = st.one_of(st.floats(-0.003, 0.003), st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, math.nan, math.inf, 1e-3, -1.4e-3, 0.1]))
deltas = st.tuples(values, values, values, values, values, values)
events = st.lists(st.tuples(
    st.integers(1, 3),  # cycles since the last packet (gaps: lost packets)
    st.one_of(st.none(), st.tuples(st.sampled_from([6, 7, 8]), st.integers(0, 12), st.integers(-8, 2),
                                   deltas, st.integers(0, 6),
                                   st.sampled_from([A_MAX_MPS2, A_MAX_MPS2, 0.0, math.nan]))),
    # a new command: epoch, seq, ipoc offset (cycles), delta, plan length (copies of delta), a_max
    st.booleans(),  # resend the previous command object instead (a duplicate delivery)
    st.booleans(), st.sampled_from([None, 0.0, 0.05, 0.1, 0.2, math.nan]), st.booleans(),
    st.sampled_from([6, 7, 8]),  # supervisor: present, heartbeat age, latched, epoch
), max_size=80)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])  # load
@given(evs=events)
def test_no_input_sequence_makes_a_step_change_over_a_max_or_an_unapproved_step(evs) -> None:
    """Arrivals, losses, delays, NaN, duplicates, epochs: every commanded step is finite, within the
    hard limit, within a_max * ts^2 of the previous one, and either a ramp toward a step an accepted
    approval covers for this IPOC (under a fresh, unlatched supervisor of its epoch) or a braking step."""
    g = gate()
    ipoc = 1000
    prev_cmd = None
    last = (0.0,) * 6
    for gap, new, resend, present, age, latched, sup_epoch in evs:
        ipoc += gap * STEP
        c = prev_cmd if resend else None
        if new is not None and not resend:
            epoch, seq, off, delta, n_plan, a_max = new
            c = cmd(seq, ipoc + off * STEP, delta, epoch, plan=[delta] * n_plan, a_max=a_max)
        sup = SupervisorView(present=present, heartbeat_age_s=age, latched=latched, epoch=sup_epoch)
        outcome, corr = g.decide(ipoc, c, sup)
        step = g.prev
        assert len(corr) == 6 and all(math.isfinite(v) for v in corr)
        assert math.hypot(*corr[:3]) <= LIM_MM + 1e-9 and math.hypot(*corr[3:]) <= LIM_DEG + 1e-9
        assert math.dist(step[:3], last[:3]) <= A * (1 + 1e-9)
        assert math.dist(step[3:], last[3:]) <= AR * (1 + 1e-9)
        if outcome in (APPLIED, CONTINUED):
            cur = g.current
            assert present and age is not None and age <= STALE_S and not latched and cur.epoch == sup_epoch
            j = (ipoc - cur.ipoc) // STEP
            assert 0 <= j <= len(cur.plan) and j <= MAX_AGE
            assert (outcome == APPLIED) == (j == 0)
            target = cur.delta if j == 0 else cur.plan[j - 1]
            for i in range(6):  # between the previous step and the approved one, component-wise
                lo, hi = sorted((last[i], target[i]))
                assert lo - 1e-15 <= step[i] <= hi + 1e-15
        else:
            assert outcome in (BRAKING, AT_REST)
            for i in range(6):  # a braking step is the previous one, shortened, never reversed
                assert abs(step[i]) <= abs(last[i]) + 1e-18 and step[i] * last[i] >= 0.0
        last = step
        if c is not None:
            prev_cmd = c
    assert sum(g.counters[o] for o in CYCLE_OUTCOMES) == len(evs)


# --- configuration ------------------------------------------------------------------------------------
def test_default_config_is_valid_and_safe() -> None:
    cfg = from_mapping({}, RobotGwConfig)
    assert cfg.rsi_bind.startswith("127.0.0.1:")  # nothing on a network reaches it by default
    assert cfg.max_step_mm >= 250.0 * cfg.cycle_s  # 250 mm/s hand-guiding fits, with a margin
    assert cfg.max_step_mm <= 2 * 250.0 * cfg.cycle_s


@pytest.mark.parametrize(("data", "where"), [
    ({"wait_budget": 0.95}, "$.wait_budget"),
    ({"max_step_mm": -1}, "$.max_step_mm"),
    ({"max_step_mm": float("nan")}, "max_step_mm"),
    ({"sen_type": "Im Free"}, "$.sen_type"),
    ({"extras": [{"tag": "1bad"}]}, "$.extras[0].tag"),
    ({"rsi_bind": "nohostport"}, "$.rsi_bind"),
    ({"typo_field": 1}, "typo_field"),
])
def test_bad_config_is_refused_with_the_field(data, where) -> None:
    with pytest.raises(ConfigError, match=re.escape(where)):
        from_mapping(data, RobotGwConfig, "robot_gw.yaml")


def test_config_struct_is_frozen() -> None:
    cfg = from_mapping({}, RobotGwConfig)
    with pytest.raises(AttributeError):
        cfg.max_step_mm = 100.0  # type: ignore[misc]
    assert isinstance(cfg, msgspec.Struct)


# --- what the robot executed: its own report (<Delay D>, IPOC gaps) --------------------------------
V = 0.0005  # m per cycle the approvals ask for: 125 mm/s, reached on the ramp


def drive(g: Gate, lost: list[bool], late: list[bool], *, send_delay: bool = True) -> list[float]:
    """An independent robot: k cycles, packet k lost on the way to the gateway or its reply late.

    Returns the x step the robot executed each cycle (zero for a lost packet or a late reply, the
    reply's step otherwise); <Delay D> counts those cycles, as KUKA's controller does.
    """
    executed: list[float] = []
    late_count = 0
    for k, (is_lost, is_late) in enumerate(zip(lost, late, strict=True)):
        ipoc = 100 + k * STEP
        if is_lost:
            executed.append(0.0)
            late_count += 1
            continue
        g.robot_report(ipoc, late_count if send_delay else None)
        _, corr = g.decide(ipoc, cmd(k + 1, ipoc, delta=(V, 0, 0, 0, 0, 0)), OK)
        if is_late:
            executed.append(0.0)
            late_count += 1
        else:
            executed.append(corr[0] / MM_PER_M)
    ipoc = 100 + len(lost) * STEP  # the next packet tells the gateway about the last reply
    g.robot_report(ipoc, late_count if send_delay else None)
    return executed


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.booleans(), st.booleans()).map(
    lambda lt: (lt[0] and lt[1], lt[1] and not lt[0])), min_size=5, max_size=120).filter(
    lambda xs: not xs[0][0]))
def test_a_missed_cycle_costs_the_robots_own_zero_step_and_nothing_more(events) -> None:
    """Whatever replies the robot missed or packets were lost: every step change the robot executes
    is within the ramp, except the robot's own zero step in a missed cycle; and the commanded sum
    (the supervisor's wall reference) is exactly what the robot executed."""
    lost = [e[0] for e in events]
    late = [e[1] for e in events]
    g = gate()
    executed = drive(g, lost, late)
    prev = 0.0
    for k, e in enumerate(executed):
        robot_zero = lost[k] or late[k]
        assert robot_zero or abs(e - prev) <= A * (1 + 1e-9) + 1e-12, (k, prev, e)
        prev = e
    assert g.commanded[0] == pytest.approx(sum(executed), abs=1e-12)


def test_after_a_late_reply_the_ramp_restarts_from_the_robots_zero_step() -> None:
    n = 40
    late = [k == 30 for k in range(n)]
    g = gate()
    executed = drive(g, [False] * n, late)
    assert executed[30] == 0.0 and 0 < executed[31] <= A * (1 + 1e-9)  # one jolt, the robot's own
    assert g.counters["replies_dropped_by_robot"] == 1
    assert g.commanded[0] == pytest.approx(sum(executed), abs=1e-12)


def test_without_delay_an_ipoc_gap_still_restarts_the_ramp_from_zero() -> None:
    n = 40
    lost = [k == 30 for k in range(n)]
    g = gate()
    executed = drive(g, lost, [False] * n, send_delay=False)
    assert executed[30] == 0.0 and executed[31] <= A * (1 + 1e-9)
    assert g.commanded[0] == pytest.approx(sum(executed), abs=1e-12)


def test_with_holdon_a_late_cycle_repeats_the_last_executed_step() -> None:
    g = Gate(ipoc_per_cycle=STEP, max_age_cycles=MAX_AGE, max_step_mm=LIM_MM, max_step_deg=LIM_DEG,
             heartbeat_stale_s=STALE_S, ts=TS, holdon=True)
    n = 10  # still on the ramp up: each step longer than the one before
    for k in range(n):
        ipoc = 100 + k * STEP
        g.robot_report(ipoc, 0)
        g.decide(ipoc, cmd(k + 1, ipoc, delta=(V, 0, 0, 0, 0, 0)), OK)
    sent, before = g.sent[0], g._executed_before[0]
    assert sent > before
    g.robot_report(100 + n * STEP, 1)  # the last reply was late: the robot repeated the one before
    assert g.prev[0] == before
    assert g.commanded[0] == pytest.approx(sum(A * (k + 1) for k in range(n - 1)) + before)
