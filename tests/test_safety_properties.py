"""The safety invariants of the chain that can move the robot, as properties over any inputs.

The rules that decide the robot's motion (the supervisor's SafetySupervisor and robot_gw's Gate) are
run cycle by cycle against an independent robot (it executes a reply if it came in time, else zero,
HOLDON=0, and counts the cycles it missed in <Delay D>), with hypothesis choosing everything that
can go wrong: the controller's commands (any size, NaN), approvals lost, late or repeated, approvals
from another supervisor run (a rogue or a replaced one), the supervisor restarting (a new epoch,
whatever its number: clocks do not matter), robot packets lost, replies late. Whatever the
sequence:

1. every step change the robot executes is within the ramp (a_max * ts^2), except the robot's own
   zero step in a cycle it missed;
2. the robot never passes the outer wall;
3. what robot_gw says it commanded (the supervisor's wall reference) is what the robot executed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.cell import CellSpec
from common.messages import ApprovedCommand, ForceSample, MotionCommand, RobotState, Wrench
from core.payload import PayloadParams
from core.units import DEG_PER_RAD, MM_PER_M
from core.walls import WallAxis, WallParams
from services.robot_gw.gate import Gate, SupervisorView
from services.safety_walls.config import SafetyConfig
from services.safety_walls.supervisor import SafetySupervisor

TS = 0.004
STEP = 4  # IPOC per cycle
BOX = WallAxis(lo=-0.02, hi=0.02, margin=0.01, h=0.002)  # a small box: the walls are reached often
ROT = WallAxis(lo=-0.3, hi=0.3, margin=0.1, h=0.02)
WALLS = WallParams(position=(BOX, BOX, BOX), orientation=(ROT, ROT, ROT), centre_abc=(0.0, 0.0, 0.0))
CONFIG = SafetyConfig(cell=CellSpec(walls=WALLS, payload=PayloadParams(mass=0.0, com=(0.0, 0.0, 0.0))))
LIM = CONFIG.accel_cap * TS * TS  # m: the largest change of a step
OUTER_HI = BOX.hi + BOX.margin
OUTER_LO = BOX.lo - BOX.margin
EPS = 1e-9


@dataclass(frozen=True)
class Cycle:
    """What happens in one robot cycle."""

    command: tuple[float, float, float]  # the controller's proposed step, m
    nan: bool  # the controller proposes NaN
    packet_lost: bool  # the robot's packet never reaches robot_gw
    reply_late: bool  # robot_gw's reply reaches the robot after its deadline
    approval: str  # "ok", "lost", "late" (arrives a cycle later), "repeat" (the previous one again)
    rogue: bool  # an approval of another supervisor run arrives too (a replaced or forged epoch)
    restart: bool  # the supervisor restarts before this cycle (a new run: new epoch, no memory)


step_m = st.floats(-0.003, 0.003, allow_nan=False)  # up to 750 mm/s asked
cycles = st.builds(
    Cycle, st.tuples(step_m, step_m, step_m), st.just(False),
    st.sampled_from([False] * 19 + [True]), st.sampled_from([False] * 15 + [True]),
    st.sampled_from(["ok"] * 12 + ["lost", "late", "repeat"]), st.sampled_from([False] * 19 + [True]),
    st.sampled_from([False] * 60 + [True]))
nan_cycles = st.builds(Cycle, st.just((0.0, 0.0, 0.0)), st.just(True), st.just(False), st.just(False),
                       st.just("ok"), st.just(False), st.just(False))


def wrench(k: int) -> Wrench:
    """A live sensor: a little noise, the sample counter moving."""
    f = (0.01 * math.sin(k), 0.01 * math.cos(k), 0.0)
    return Wrench(seq=k, stamp_ns=k, force=f, torque=(0.0, 0.0, 0.0), valid=True, ft_sequence=k,
                  rdt_sequence=k, recv_ns=k * 4_000_000,
                  earlier=(ForceSample(k, k, f, (0.0, 0.0, 0.0), True, 0, k * 4_000_000 - 1),))


def run(events: list[Cycle]) -> None:
    gate = Gate(ipoc_per_cycle=STEP, max_age_cycles=4, max_step_mm=1.5, max_step_deg=0.25,
                heartbeat_stale_s=0.1, ts=TS, a_max=CONFIG.accel_cap, rot_a_max=CONFIG.rot_accel_cap)
    sup = SafetySupervisor(CONFIG)
    epoch, seq = 1000, 0
    pos = [0.0, 0.0, 0.0]
    executed_sum = [0.0, 0.0, 0.0]
    prev_exec = (0.0, 0.0, 0.0)
    late_count = 0
    late_box: ApprovedCommand | None = None
    last_sent: ApprovedCommand | None = None
    for k, ev in enumerate(events):
        ipoc = 100 + STEP * k
        if ev.restart:
            sup = SafetySupervisor(CONFIG)  # a new process: nothing remembered
            epoch = (epoch * 7919) % 100_003 + 1  # a new run's epoch: any number, larger or not
            seq = 0
        if ev.packet_lost:
            executed = (0.0, 0.0, 0.0)
            late_count += 1
            robot_zero = True
        else:
            gate.robot_report(ipoc, late_count)
            state = RobotState(seq=k + 1, stamp_ns=k, ipoc=ipoc, pose=(*pos, 0.0, 0.0, 0.0),
                               last_step=gate.prev, last_step_ipoc=gate.prev_ipoc,
                               commanded=tuple(gate.commanded))  # type: ignore[arg-type]
            delta = (math.nan, 0.0, 0.0) if ev.nan else ev.command
            cmd = MotionCommand(seq=k + 1, stamp_ns=k, ipoc=ipoc, delta=(*delta, 0.0, 0.0, 0.0),
                                velocity=(*(d / TS for d in delta), 0.0, 0.0, 0.0))
            w = wrench(k)
            sup.observe_wrench(w, state.pose)
            v = sup.evaluate(cmd, state, 0, w, 0)
            seq += 1
            fresh = ApprovedCommand(seq=seq, stamp_ns=k, ipoc=ipoc, delta=v.delta, epoch=epoch,
                                    plan=v.plan, last_ipoc=ipoc + STEP * len(v.plan), a_max=CONFIG.accel_cap,
                                    rot_a_max=CONFIG.rot_accel_cap, wall_gain=v.wall_gain)
            delivered: ApprovedCommand | None
            if ev.approval == "ok":
                delivered = fresh
            elif ev.approval == "lost":
                delivered = None
            elif ev.approval == "late":
                delivered, late_box = late_box, fresh
            else:  # a repeat of what came before (a duplicate, a replay)
                delivered = last_sent
            if ev.approval != "late" and late_box is not None:
                delivered, late_box = late_box if delivered is None else delivered, None
            sup_view = SupervisorView(present=True, heartbeat_age_s=0.0, epoch=epoch)
            if ev.rogue:  # another run's approval, steering sideways, is what the box holds this cycle
                delivered = msgspec.structs.replace(fresh, epoch=epoch + 1, seq=10**9,
                                                    delta=(0.0, 0.0008, 0.0, 0.0, 0.0, 0.0))
            _outcome, corr = gate.decide(ipoc, delivered, sup_view)
            if delivered is not None:
                last_sent = delivered
            sent = (corr[0] / MM_PER_M, corr[1] / MM_PER_M, corr[2] / MM_PER_M)
            assert all(math.isfinite(x) for x in corr)
            assert abs(corr[3]) + abs(corr[4]) + abs(corr[5]) < 1e-9 * DEG_PER_RAD  # no rotation asked
            if ev.reply_late:
                executed = (0.0, 0.0, 0.0)
                late_count += 1
                robot_zero = True
            else:
                executed = sent
                robot_zero = False
        change = math.dist(executed, prev_exec)
        assert robot_zero or change <= LIM * (1 + 1e-9) + EPS, (k, prev_exec, executed, ev)
        for i in range(3):
            pos[i] += executed[i]
            executed_sum[i] += executed[i]
            assert OUTER_LO - EPS <= pos[i] <= OUTER_HI + EPS, (k, i, pos, ev)
        prev_exec = executed
    gate.robot_report(100 + STEP * len(events), late_count)  # the next packet reports the last reply
    for i in range(3):
        assert abs(gate.commanded[i] - executed_sum[i]) < 1e-12, (gate.commanded, executed_sum)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(cycles | nan_cycles, min_size=20, max_size=400))
def test_no_inputs_losses_or_restarts_make_a_jolt_or_cross_the_outer_wall(events: list[Cycle]) -> None:
    run(events)


def test_a_hard_push_into_the_wall_with_every_fault_at_once_stays_inside() -> None:
    """A fixed worst case beside the random ones: 0.75 m/s asked into +x for 2 s, with lost and late
    approvals, lost packets and late replies every few cycles, a restart midway."""
    events = []
    for k in range(500):
        events.append(Cycle((0.003, 0.0, 0.0), False, k % 13 == 5, k % 11 == 7,
                            ("lost", "late", "repeat", "ok", "ok")[k % 5], k % 17 == 3, k == 250))
    run(events)


def test_the_supervisor_dying_at_full_speed_near_the_wall_still_stops_inside() -> None:
    """The horizon's braking check is what makes this hold: from any approval, braking on the ramp
    from the end of its horizon stays inside the outer wall. Every approval after cycle n is lost
    (the supervisor died), for each n of the approach."""
    for n in range(5, 60, 3):
        events = [Cycle((0.003, 0.0, 0.0), False, False, False, "ok" if k < n else "lost", False, False)
                  for k in range(200)]
        run(events)
