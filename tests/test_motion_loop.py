"""The motion loop as a whole, without a network: the supervisor's rule and robot_gw's gate in one loop.

Approvals arrive on time, late, out of order, twice or never, the supervisor vanishes and comes
back, commands turn NaN: whatever happens, every step robot_gw commands differs from the previous
by at most a_max * ts^2 and the commanded position never passes the outer wall.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from common.cell import CellSpec
from common.messages import ZERO6, ApprovedCommand, MotionCommand, RobotState, Wrench
from core.limits import A_MAX_MPS2
from core.payload import PayloadParams
from core.walls import WallAxis, WallParams
from services.robot_gw.gate import Gate
from services.robot_gw.gate import SupervisorView as SupView
from services.safety_walls.config import SafetyConfig
from services.safety_walls.supervisor import SafetySupervisor

TS = 0.004
STEP = 4
MS = 1_000_000
A = A_MAX_MPS2 * TS * TS
X = WallAxis(lo=-0.02, hi=0.02, margin=0.02, h=0.05)  # small box, weak eq. 12: the braking check works
R = WallAxis(lo=-0.3, hi=0.3, margin=0.1, h=0.02)
CONFIG = SafetyConfig(cell=CellSpec(walls=WallParams(position=(X, X, X), orientation=(R, R, R)),
                                    payload=PayloadParams(mass=0.0, com=(0.0, 0.0, 0.0))))
EPOCH = 5
WRENCH = Wrench(seq=1, stamp_ns=1, force=(20.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0), valid=True)

pushes = st.lists(st.tuples(  # the operator: a steady asked step for a while
    st.one_of(st.floats(-0.002, 0.002), st.sampled_from([0.002, -0.002, 0.0])),  # asked x, m per cycle
    st.floats(-0.001, 0.001),  # asked y
    st.integers(1, 120),  # for this many cycles
), min_size=1, max_size=5)
fault = st.tuples(
    st.sampled_from([0, 0, 0, 0, 0, 0, 1, 2, 3, None]),  # delivery delay in cycles (None: lost)
    st.sampled_from([True] * 19 + [False]),  # supervisor's heartbeat and token present
    st.sampled_from([False] * 9 + [True]),  # deliver the newest approval twice
    st.sampled_from([False] * 49 + [True]),  # the command is NaN (latches; reset at once)
)


@settings(max_examples=150, deadline=None)
@given(pushes=pushes, faults=st.lists(fault, min_size=1, max_size=50), start=st.floats(-0.03, 0.03))
def test_no_sequence_of_inputs_makes_a_step_change_over_a_max_or_passes_the_outer_wall(
        pushes, faults, start) -> None:
    sup = SafetySupervisor(CONFIG)
    gate = Gate(ipoc_per_cycle=STEP, ts=TS, max_step_mm=1.5)
    pos = [start, 0.0, 0.0]
    in_flight: list[tuple[int, ApprovedCommand]] = []  # (due cycle, approval)
    newest: ApprovedCommand | None = None
    seq = 0
    asked = [(ax, ay) for ax, ay, count in pushes for _ in range(count)]
    for n, (ax, ay) in enumerate(asked):
        delay, present, twice, nan = faults[n % len(faults)]
        if nan:
            ax = math.nan
        ipoc = 1000 + STEP * n
        state = RobotState(seq=n + 1, stamp_ns=1, ipoc=ipoc, pose=(*pos, 0.0, 0.0, 0.0), last_step=gate.prev,
                           last_step_ipoc=gate.prev_ipoc, commanded=tuple(gate.commanded))
        cmd = MotionCommand(seq=n + 1, stamp_ns=1, ipoc=ipoc, delta=(ax, ay, 0.0, 0.0, 0.0, 0.0),
                            velocity=ZERO6)
        v = sup.evaluate(cmd, state, 1 * MS, WRENCH, 1 * MS)
        if sup.latched:
            sup.reset()  # an operator resets at once: the worst case for the ramp
        seq += 1
        approval = ApprovedCommand(seq=seq, stamp_ns=1, ipoc=ipoc, delta=v.delta, epoch=EPOCH, plan=v.plan,
                                   last_ipoc=ipoc + STEP * len(v.plan), wall_gain=v.wall_gain)
        if delay is not None:
            in_flight.append((n + delay, approval))
        arrived = [a for due, a in in_flight if due <= n]
        in_flight = [(due, a) for due, a in in_flight if due > n]
        for a in arrived:  # latest-value box: the last to arrive wins, even an older one
            newest = a
        if twice and newest is not None:
            newest = ApprovedCommand(**{f: getattr(newest, f) for f in newest.__struct_fields__})
        view = SupView(present=present, heartbeat_age_s=0.01 if present else None, epoch=EPOCH)
        before = gate.prev
        gate.decide(ipoc, newest, view)
        step = gate.prev
        assert math.dist(step[0:3], before[0:3]) <= A * (1 + 1e-9) + 1e-15
        for i in range(3):
            pos[i] += step[i]
            outer_hi = X.hi + X.margin
            outer_lo = X.lo - X.margin
            limit_hi = max(outer_hi, start if i == 0 else 0.0)
            limit_lo = min(outer_lo, start if i == 0 else 0.0)
            assert limit_lo - 1e-12 <= pos[i] <= limit_hi + 1e-12, (n, i, pos[i])


@given(step=st.floats(0.0, 0.002), lim=st.floats(1e-6, 1e-4))
def test_braking_length_is_the_sum_of_the_braking_steps(step: float, lim: float) -> None:
    from core.limits import brake3, braking_length

    s, total = (step, 0.0, 0.0), 0.0
    for _ in range(5000):
        s = brake3(s, lim)
        if s[0] == 0.0:
            break
        total += s[0]
    assert math.isclose(braking_length(step, lim), total, rel_tol=1e-9, abs_tol=1e-12)
