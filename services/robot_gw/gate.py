"""Which correction goes to the robot for one RSI packet (pure decision logic, with counters).

The rule (docs/ARCHITECTURE.md, timing and failure behaviour): a correction is taken only from the
supervisor's approved commands; an approval is accepted once, only if it is the newest of its
supervisor run (``seq`` strictly greater than the last accepted of the same ``epoch``; a new epoch
is accepted only as the one the supervisor's heartbeat announces), from the supervisor whose
heartbeat is fresh, not latched, of the same epoch and not contradicted by a replaced run's
heartbeat, finite, within the hard per-cycle limit on every step of its plan, and computed with
this gateway's braking ramp (a_max). The accepted approval is then executed for
every IPOC its horizon covers (its own IPOC: ``delta``; the next ones: ``plan``), so a late pipeline
costs no motion. When no approval covers this IPOC (late, lost, expired, vetoed by the supervisor's
absence, a latched stop, an invalid approval) the gateway brakes: each step is the previous one
shortened by ``a_max * ts**2`` until rest, a ramp the supervisor's last approval already covered.
Every step, approved or braking, differs from the previous one by at most ``a_max * ts**2``
(translation, vector norm) and ``rot_a_max * ts**2`` (rotation): the ramp is applied last.

"The previous one" is the step the robot *executed*, as the robot itself reports it
(:meth:`Gate.robot_report`): a reply that reached the robot late was not executed (HOLDON=0: it
applied a zero step, counted in ``<Delay D>``), and neither was anything for a cycle whose packet
never reached us (an IPOC gap). The ramp then restarts from that zero step, so a missed reply costs
one step change (the robot's own) instead of two, and the commanded sum that the supervisor's wall
reference is built on stays equal to what the robot executed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from common.messages import ONE6, ZERO6, ApprovedCommand, Vec6
from core.limits import (
    A_MAX_MPS2,
    A_MAX_TOLERANCE,
    ROT_A_MAX_RADPS2,
    brake3,
    ramp3,
    step_change,
)
from core.units import DEG_PER_RAD, MM_PER_M

from .intake import MAX_PLAUSIBLE_GAP_CYCLES

HOLD: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
"""The zero relative correction (RSI X Y Z A B C): the robot holds its pose."""

RETIRED_EPOCHS = 64
"""Supervisor runs remembered as replaced (a replaced run's approvals are refused for good)."""
CONFLICT_HOLD_S = 1.0
"""How long a heartbeat from a replaced supervisor run holds the robot (two supervisors at once)."""

MAX_PLAN = 16
"""An approval covering more cycles than this (its own and its plan's) is refused: a horizon is short."""

# What happened in one cycle (exactly one per decide() call).
APPLIED = "applied"  # this IPOC's own approved step (the approval answers this IPOC)
CONTINUED = "continued"  # a later step of the newest approval's horizon (its IPOC's approval is late)
BRAKING = "braking"  # no approval covers this IPOC: the previous step shortened along the ramp
AT_REST = "at_rest"  # no approval covers this IPOC and the robot is already at rest: zero step
CYCLE_OUTCOMES: tuple[str, ...] = (APPLIED, CONTINUED, BRAKING, AT_REST)

# Why a newly arrived approval was not accepted (counted once per approval).
NO_COMMAND = "no_command"  # kept for the health counters' names: cycles without a new approval
STALE = "stale"  # its horizon (or this gateway's max_age_cycles) ends before this IPOC
FUTURE = "future_ipoc"  # answers an IPOC this gateway has not seen yet (another robot? a reset?)
DUPLICATE = "duplicate"  # seq not greater than the last accepted of its epoch: repeat or replay
OVER_LIMIT = "over_limit"  # a step of it is over the hard per-cycle limit, or its horizon too long
NON_FINITE = "non_finite"
NO_SUPERVISOR = "no_supervisor"  # token absent, heartbeat stale or never seen, or ok=False if required
LATCHED = "latched"  # the supervisor reports a latched stop
EPOCH_MISMATCH = "epoch_mismatch"  # the command is not from the supervisor whose heartbeat we see
EPOCH_CONFLICT = "epoch_conflict"  # a replaced supervisor run's heartbeat came back: two supervisors?
RAMP_MISMATCH = "ramp_mismatch"  # computed with another a_max than this gateway brakes with

REJECT_REASONS: tuple[str, ...] = (
    STALE, FUTURE, DUPLICATE, OVER_LIMIT, NON_FINITE, NO_SUPERVISOR, LATCHED, EPOCH_MISMATCH, EPOCH_CONFLICT,
    RAMP_MISMATCH,
)
_KEEP_PLAN = (STALE, DUPLICATE)  # a late or repeated delivery: the current plan stays valid
RAMP_LIMITED = "ramp_limited"  # cycles where the ramp shortened an approved step (should stay 0)
BRAKING_EVENTS = "braking_events"  # times braking started from motion
DROPPED_BY_ROBOT = "replies_dropped_by_robot"  # replies the robot reported late (not executed)
NEW_EPOCHS = "supervisor_epochs"  # supervisor runs whose approvals were accepted (restarts + 1)


@dataclass(frozen=True, slots=True)
class SupervisorView:
    """What robot_gw knows of the supervisor (safety_walls) at decision time: a view, not the rule."""

    present: bool  # its liveliness token alive/safety_walls is declared
    heartbeat_age_s: float | None  # seconds since its last SafetyStatus arrived; None: never
    latched: bool = False  # last SafetyStatus.latched
    ok: bool = True  # last SafetyStatus.ok
    epoch: int = 0  # last SafetyStatus.epoch
    conflict: bool = False  # a heartbeat of a replaced epoch arrived lately: two supervisor runs at once


class EpochWatch:
    """Which supervisor run the heartbeats come from; a replaced run's heartbeat coming back is a conflict.

    Fed with every heartbeat's epoch (and the time it arrived, monotonic s). A new epoch replaces the
    current one (a restarted supervisor, whatever its clock says: the epoch is a run's identity, not a
    time). A heartbeat of a replaced epoch means two supervisor runs are alive at once (an old one
    that was frozen and resumed): motion holds until none has come for CONFLICT_HOLD_S.
    """

    def __init__(self) -> None:
        self.current: int | None = None
        self.replaced: deque[int] = deque(maxlen=RETIRED_EPOCHS)
        self.conflict_at: float | None = None
        self.conflicts = 0

    def observe(self, epoch: int, now_s: float) -> None:
        """One heartbeat of ``epoch`` arrived at ``now_s``."""
        if epoch == self.current:
            return
        if epoch in self.replaced:
            self.conflict_at = now_s
            self.conflicts += 1
            return
        if self.current is not None:
            self.replaced.append(self.current)
        self.current = epoch

    def conflict(self, now_s: float) -> bool:
        """Whether a replaced run's heartbeat arrived within the last CONFLICT_HOLD_S."""
        return self.conflict_at is not None and now_s - self.conflict_at < CONFLICT_HOLD_S


_UNTRUSTED = SupervisorView(present=False, heartbeat_age_s=None)
"""Judged as if no supervisor were there: nothing is executed, the gate brakes."""


def to_rsi(delta: tuple[float, ...]) -> tuple[float, float, float, float, float, float]:
    """ApprovedCommand.delta (x y z rx ry rz; m, rad) as RSI RKorr (X Y Z mm; A=rz, B=ry, C=rx deg)."""
    x, y, z, rx, ry, rz = delta
    return (x * MM_PER_M, y * MM_PER_M, z * MM_PER_M, rz * DEG_PER_RAD, ry * DEG_PER_RAD, rx * DEG_PER_RAD)


def _finite6(v: tuple[float, ...]) -> bool:
    return len(v) == 6 and all(isinstance(x, float | int) and math.isfinite(x) for x in v)


class Gate:
    """Decides, packet by packet, the step to command: the newest approval's, or a braking step."""

    def __init__(
        self,
        *,
        ipoc_per_cycle: int = 4,
        max_age_cycles: int = 4,
        max_step_mm: float = 1.5,
        max_step_deg: float = 0.25,
        heartbeat_stale_s: float = 0.1,
        require_ok: bool = False,
        ts: float = 0.004,
        a_max: float = A_MAX_MPS2,
        rot_a_max: float = ROT_A_MAX_RADPS2,
        holdon: bool = False,
    ) -> None:
        self.ipoc_per_cycle = ipoc_per_cycle
        self.max_age_cycles = max_age_cycles
        self.max_step_mm = max_step_mm
        self.max_step_deg = max_step_deg
        self.heartbeat_stale_s = heartbeat_stale_s
        self.require_ok = require_ok
        self.a_max = a_max
        self.rot_a_max = rot_a_max
        self.lim_t = step_change(a_max, ts)  # m per cycle per cycle
        self.lim_r = step_change(rot_a_max, ts)  # rad per cycle per cycle
        self.holdon = holdon  # the robot repeats its last correction in a late cycle (HOLDON=1), else zero
        self.last_applied: tuple[int, int] | None = None  # (epoch, seq) of the last accepted approval
        self.retired: deque[int] = deque(maxlen=RETIRED_EPOCHS)  # epochs replaced by a newer accepted one
        self.current: ApprovedCommand | None = None  # the approval being executed
        self._judged: ApprovedCommand | None = None  # the last command object decided on
        # What was commanded in the last reply (RobotState reports it: the model follows the robot).
        self.prev: Vec6 = ZERO6  # m, rad
        self.prev_ipoc = 0
        self.prev_source = 0  # IPOC of the approval the last step came from (0: braking)
        self.prev_gain: Vec6 = ONE6
        self.prev_braking = False
        self.commanded = [0.0] * 6  # sum of every step the robot executed (as far as it reported)
        self.sent: Vec6 = ZERO6  # the step of the last reply sent (prev, until the robot says otherwise)
        self._executed_before: Vec6 = ZERO6  # the robot's executed step before the last reply (HOLDON=1)
        self.last_delay: int | None = None  # <Delay D> of the last packet (None: not sent)
        self.age_cycles = -1  # horizon index of the last executed approval step (-1: braking)
        self.counters: dict[str, int] = {
            **{o: 0 for o in CYCLE_OUTCOMES}, NO_COMMAND: 0, **{r: 0 for r in REJECT_REASONS},
            RAMP_LIMITED: 0, BRAKING_EVENTS: 0, "accepted": 0, DROPPED_BY_ROBOT: 0, NEW_EPOCHS: 0,
        }

    def supervisor_reason(self, sup: SupervisorView) -> str | None:
        """Why the supervisor does not allow motion now, or None if it does."""
        age = sup.heartbeat_age_s
        if not sup.present or age is None or not age <= self.heartbeat_stale_s:
            return NO_SUPERVISOR
        if sup.latched:
            return LATCHED
        if self.require_ok and not sup.ok:
            return NO_SUPERVISOR
        if sup.conflict:
            return EPOCH_CONFLICT
        return None

    def is_new(self, cmd: ApprovedCommand | None) -> bool:
        """True if ``cmd`` has not been decided on yet."""
        return cmd is not None and cmd is not self._judged

    def _over(self, step: tuple[float, ...]) -> bool:
        corr = to_rsi(step)
        return (
            not all(math.isfinite(v) for v in corr)  # finite in m/rad but overflowing in mm/deg
            or math.hypot(corr[0], corr[1], corr[2]) > self.max_step_mm
            or math.hypot(corr[3], corr[4], corr[5]) > self.max_step_deg
        )

    def _judge(self, ipoc: int, cmd: ApprovedCommand, sup: SupervisorView) -> str | None:
        """Why ``cmd`` may not be executed, or None if it becomes the approval to execute."""
        why = self.supervisor_reason(sup)
        if why is not None:
            return why
        if cmd.epoch != sup.epoch:
            return EPOCH_MISMATCH
        if cmd.epoch in self.retired:
            return EPOCH_CONFLICT  # a replaced supervisor run: its approvals never come back
        age = ipoc - cmd.ipoc
        if age < 0:
            return FUTURE
        plan = cmd.plan
        if len(plan) + 1 > MAX_PLAN:
            return OVER_LIMIT
        if age // self.ipoc_per_cycle > min(len(plan), self.max_age_cycles):
            return STALE
        last = self.last_applied
        if last is not None and cmd.epoch == last[0] and cmd.seq <= last[1]:
            return DUPLICATE  # (a new epoch is the heartbeat's own, checked above: a restarted supervisor)
        steps = (cmd.delta, *plan)
        if not all(_finite6(s) for s in steps) or not _finite6(cmd.wall_gain):
            return NON_FINITE
        if not (math.isfinite(cmd.a_max) and math.isfinite(cmd.rot_a_max)):
            return NON_FINITE
        tol = A_MAX_TOLERANCE
        if abs(cmd.a_max - self.a_max) > tol or abs(cmd.rot_a_max - self.rot_a_max) > tol:
            return RAMP_MISMATCH
        if any(self._over(s) for s in steps):
            return OVER_LIMIT
        if last is None or cmd.epoch != last[0]:
            self.counters[NEW_EPOCHS] += 1
            if last is not None:
                self.retired.append(last[0])
        self.last_applied = (cmd.epoch, cmd.seq)
        return None

    def _target(self, ipoc: int, sup: SupervisorView) -> tuple[Vec6 | None, int]:
        """The current approval's step for this IPOC and its index in the horizon, or (None, -1)."""
        cur = self.current
        if cur is None:
            return None, -1
        if self.supervisor_reason(sup) is not None or cur.epoch != sup.epoch:
            self.current = None
            return None, -1
        age = ipoc - cur.ipoc
        j = age // self.ipoc_per_cycle
        expired = j > len(cur.plan) or j > self.max_age_cycles or (cur.last_ipoc and ipoc > cur.last_ipoc)
        if age < 0 or expired:
            self.current = None  # its horizon is over (or the robot's clock went back)
            return None, -1
        return (cur.delta if j == 0 else cur.plan[j - 1]), j

    def robot_report(self, ipoc: int, delay: int | None) -> None:
        """What the robot executed since the last reply, from its own report; call before decide().

        ``delay`` is the packet's ``<Delay D>`` (the robot's running count of late cycles; None when
        the packet has none). Cycles between the last packet and this one (an IPOC gap) had no reply
        from us; a rise of the late count beyond them means the last reply itself came too late.
        Either way the robot applied zero for that cycle (HOLDON=0; the last correction again with
        HOLDON=1): the ramp restarts from what it executed and the commanded sum drops the step it
        never made. Without ``<Delay>`` only the gaps can be seen.
        """
        last_ipoc, last_delay = self.prev_ipoc, self.last_delay
        self.last_delay = delay
        if last_ipoc == 0:
            return  # nothing sent yet
        step = ipoc - last_ipoc
        missing = -(-step // self.ipoc_per_cycle) - 1 if step > 0 else -1
        if missing < 0 or missing > MAX_PLAUSIBLE_GAP_CYCLES:  # the clock went back or jumped: a new stream
            self.prev = self.sent = ZERO6
            return
        late = delay - last_delay if delay is not None and last_delay is not None else 0
        acc = self.commanded
        executed = self.prev
        if late > missing:  # our last reply was among the late cycles: the robot did not execute it
            fallback = self._executed_before if self.holdon else ZERO6
            for i in range(6):
                acc[i] += fallback[i] - executed[i]
            executed = fallback
            self.counters[DROPPED_BY_ROBOT] += 1
        if missing:  # cycles without a reply of ours: zero, or the last correction again
            fallback = executed if self.holdon else ZERO6
            for i in range(6):
                acc[i] += missing * fallback[i]
            executed = fallback
        if executed is not self.prev:
            self.prev = executed
            self.prev_braking = not any(executed)

    def brake(self) -> tuple[str, tuple[float, ...]]:
        """Brake for a packet that cannot be trusted (invalid input): drop the approval, ramp down.

        The packet's own IPOC is not trusted either, so the gate's clock moves one cycle on.
        """
        self.current = None
        return self.decide(self.prev_ipoc + self.ipoc_per_cycle, None, _UNTRUSTED)

    def decide(
        self, ipoc: int, cmd: ApprovedCommand | None, sup: SupervisorView
    ) -> tuple[str, tuple[float, ...]]:
        """(outcome, correction X Y Z mm, A B C deg) for the packet with IPOC ``ipoc``.

        ``cmd`` is the newest approved command (or None). A command object is judged once; if it is
        accepted it is executed for every IPOC its horizon covers.
        """
        c = self.counters
        if cmd is None or cmd is self._judged:
            c[NO_COMMAND] += 1
        else:
            self._judged = cmd
            why = self._judge(ipoc, cmd, sup)
            if why is None:
                self.current = cmd
                c["accepted"] += 1
            else:
                c[why] += 1
                if why not in _KEEP_PLAN:
                    self.current = None  # doubt about the supervisor's stream: brake
        target, j = self._target(ipoc, sup)
        prev = self.prev
        if target is not None:
            t, lt = ramp3(prev[0:3], target[0:3], self.lim_t)  # type: ignore[arg-type]
            r, lr = ramp3(prev[3:6], target[3:6], self.lim_r)  # type: ignore[arg-type]
            if lt or lr:
                c[RAMP_LIMITED] += 1
            outcome = APPLIED if j == 0 else CONTINUED
            self.prev_gain = self.current.wall_gain if self.current is not None else ONE6
        else:
            t = brake3(prev[0:3], self.lim_t)  # type: ignore[arg-type]
            r = brake3(prev[3:6], self.lim_r)  # type: ignore[arg-type]
            moving = any(prev)
            outcome = BRAKING if moving else AT_REST
            if moving and not self.prev_braking:
                c[BRAKING_EVENTS] += 1
        step: Vec6 = (t[0], t[1], t[2], r[0], r[1], r[2])
        if not _finite6(step) or self._over(step):  # cannot happen for checked inputs: defence in depth
            t = brake3(prev[0:3], self.lim_t)  # type: ignore[arg-type]
            r = brake3(prev[3:6], self.lim_r)  # type: ignore[arg-type]
            step = (t[0], t[1], t[2], r[0], r[1], r[2])
            if not _finite6(step) or self._over(step):
                step = ZERO6
            outcome = BRAKING if any(prev) else AT_REST
            self.current = None
        self._executed_before = prev  # what the robot executed last, as far as it has told us
        self.prev = self.sent = step
        self.prev_ipoc = ipoc
        self.prev_braking = outcome in (BRAKING, AT_REST)
        self.prev_source = self.current.ipoc if not self.prev_braking and self.current is not None else 0
        self.age_cycles = j if outcome in (APPLIED, CONTINUED) else -1
        acc = self.commanded
        for i in range(6):
            acc[i] += step[i]
        c[outcome] += 1
        return outcome, to_rsi(step)
