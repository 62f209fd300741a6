"""The supervisor's rule: turn one MotionCommand into the steps robot_gw may execute, or a hold.

Pure: no Zenoh, no clock of its own (the shell passes ``now_ns``). Order of the limits, each of
which can only shrink a step or replace it by a braking one:

1. refuse: latched, non-finite command, stale or missing robot state or wrench, frozen sensor data
   (core.sensorcheck.Liveness, on every sample), a command that does not answer the newest robot
   state, external force over its limit on *any* sample since the last command (latches: every
   record sensor_gw published is checked as it arrives, :meth:`SafetySupervisor.observe_wrench`);
   a refusal is a zero step, which robot_gw reaches along its braking ramp (it never jumps to zero);
2. speed cap on the translation and on the rotation (the step scaled as a vector);
3. the virtual walls of eq. 11-12 on the supervisor's reference pose (the measured pose when
   motion starts, plus every step robot_gw reports it commanded since), which is where the robot
   ends up in relative mode once the corrections in flight through its tracking lag are executed;
   the eq. 12 factor per axis goes out as ``wall_gain`` so that the controller can tell the walls'
   attenuation (which its model must not follow) from caps and brakes (which it must);
4. the ramp: the step differs from the step robot_gw commanded last (RobotState.last_step) by
   a_max * ts^2 at most, speeding up or slowing down (core.limits);
5. the horizon: the step is approved for ``horizon_cycles`` cycles if that, plus braking at the
   ramp from its end, stays within the outer walls (core.horizon); else for this cycle only, as
   long as a step that then brakes to rest inside the walls; else the hardest braking step the
   ramp allows. So the robot comes to rest at the outer wall by braking, not by a zero step;
6. a final check of every invariant; a violation is an internal error and latches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import msgspec

from common.config import SensorMount
from common.messages import ONE6, ZERO6, MotionCommand, RobotState, Vec6, Wrench, Zone, out_of_range
from core.frames import Mat9, abc9, mul9
from core.horizon import plan_within
from core.limits import brake3, norm3, ramp3, step_change
from core.payload import PayloadParams, external_wrench, wrench_of_payload
from core.sensorcheck import ForceLimits, Liveness, first_over_limit
from core.units import NS_PER_S
from core.vectors import all_finite
from core.walls import WallParams, orientation_coordinates, wall_steps
from core.walls import zones as wall_zones
from services.safety_walls.config import SafetyConfig


@dataclass(frozen=True)
class Verdict:
    """What the supervisor decided for one command."""

    delta: Vec6  # the step to execute (ZERO6 for a hold)
    approved: bool  # False: a hold, for the reasons given
    scaled: bool = False  # a cap, a wall or the ramp changed the step
    zones: tuple[Zone, ...] = ()
    reasons: tuple[str, ...] = ()
    plan: tuple[Vec6, ...] = ()  # the steps approved for the next cycles (the horizon after this one)
    wall_gain: Vec6 = ONE6  # per axis: walled / unwalled step (eq. 12 factor)
    braking: bool = False  # the walls' braking check shortened the step or the horizon


def _xyz(values: list[float] | tuple[float, ...], at: int) -> tuple[float, float, float]:
    """Three of a six-vector from ``at`` (position 0 or rotation 3), as a typed triple."""
    return (values[at], values[at + 1], values[at + 2])


def _scale_to_norm(v: tuple[float, float, float], cap: float) -> tuple[tuple[float, float, float], bool]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n <= cap:
        return v, False
    k = cap / n
    return (v[0] * k, v[1] * k, v[2] * k), True


BISECTIONS = 16  # steps of the search for the longest step that still brakes inside the walls
MARGIN_RAMPS = 4  # the horizon's end stays this many ramp steps (a_max * ts^2) inside the outer wall
GAIN_FLOOR = 1e-12  # a step shorter than this (m or rad) has no wall gain of its own (1)


def _gain(walled: float, asked: float) -> float:
    if abs(asked) < GAIN_FLOOR:
        return 1.0
    return min(1.0, max(0.0, walled / asked))


class SupervisorParams(msgspec.Struct, frozen=True, kw_only=True):
    """What the supervisor's rule reads, built once at start from its config and the cell spec
    (:func:`supervisor_params`): one name per quantity, the cell spec's."""

    walls: WallParams  # eq. 11-12 (cell spec: walls)
    payload: PayloadParams  # the load on the sensor, for the external-force limit (cell spec)
    mount: SensorMount  # the sensor's orientation on the flange (cell spec)
    cycle_s: float  # the RSI cycle, s (cell spec: cycle.cycle_s)
    speed: float  # TCP hand-guiding speed, m/s (cell spec: limits.speed)
    rot_speed: float  # rad/s (limits.rot_speed)
    a_max: float  # the braking ramp, m/s^2 (limits.a_max); robot_gw refuses another
    rot_a_max: float  # rad/s^2 (limits.rot_a_max)
    horizon_cycles: int  # cycles an approval covers (limits.horizon_cycles)
    force_limit: float  # N, external, after payload compensation: latch above
    torque_limit: float  # N m, external
    raw_force_limit: float  # N, the raw reading
    invalid_wrench_latch: int  # consecutive invalid records that latch
    frozen_after_s: float  # a reading unchanged this long is a frozen sensor: hold
    frozen_tolerance: float  # N, N m: the room for a sensor that filters hard
    state_timeout: float  # s: an older RobotState holds
    wrench_timeout: float  # s: an older wrench holds
    max_command_lag: int  # IPOC units a command may lag the newest state
    resync_tolerance: float  # m: commanded sum vs measured pose before the reference resyncs
    rot_resync_tolerance: float  # rad
    start_latched: bool  # True: the first motion needs an explicit reset


def supervisor_params(cfg: SafetyConfig) -> SupervisorParams:
    """The supervisor's parameters, once, from safety_walls' config and the cell spec inside it."""
    cell = cfg.cell
    if cell.walls is None or cell.payload is None:
        raise ValueError("the supervisor needs the cell spec's walls and payload")
    return SupervisorParams(
        walls=cell.walls, payload=cell.payload, mount=cell.mount, cycle_s=cell.cycle.cycle_s,
        speed=cell.limits.speed, rot_speed=cell.limits.rot_speed, a_max=cell.limits.a_max,
        rot_a_max=cell.limits.rot_a_max, horizon_cycles=cell.limits.horizon_cycles,
        force_limit=cfg.force_limit, torque_limit=cfg.torque_limit, raw_force_limit=cfg.raw_force_limit,
        invalid_wrench_latch=cfg.invalid_wrench_latch, frozen_after_s=cfg.frozen_after_s,
        frozen_tolerance=cfg.frozen_tolerance, state_timeout=cfg.state_timeout,
        wrench_timeout=cfg.wrench_timeout, max_command_lag=cfg.max_command_lag,
        resync_tolerance=cfg.resync_tolerance, rot_resync_tolerance=cfg.rot_resync_tolerance,
        start_latched=cfg.start_latched)


@dataclass
class SafetySupervisor:
    """Stateful veto logic: latch, previous step, counters. One instance per supervisor process."""

    params: SupervisorParams
    latched: bool = False
    latch_reason: str = ""
    last_delta: Vec6 = ZERO6  # the last approved step
    anchor: tuple[list[float], tuple[float, ...]] | None = None  # (measured pose, commanded sum) at resync
    invalid_wrench_run: int = 0
    approved: int = 0
    vetoed: int = 0
    zones: tuple[Zone, ...] = (Zone.INSIDE,) * 6
    ref: list[float] | None = None  # wall reference: 3 positions (m) + 3 orientation coords (rad)
    samples_checked: int = 0  # force samples judged against the limits (every record, not the newest)
    _mount: Mat9 = field(init=False, repr=False)
    liveness: Liveness = field(init=False, repr=False)
    limits: ForceLimits = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c = self.params
        self.latched = c.start_latched
        self.latch_reason = "started latched" if self.latched else ""
        self._mount = abc9(*c.mount.abc)
        self.liveness = Liveness(c.frozen_after_s, c.frozen_tolerance)
        self.limits = ForceLimits(force=c.force_limit, torque=c.torque_limit, raw_force=c.raw_force_limit)

    # -- latch -----------------------------------------------------------------------------
    def latch(self, reason: str) -> None:
        """Enter the latched stop; only :meth:`reset` leaves it."""
        if not self.latched:
            self.latched = True
            self.latch_reason = reason
        self.last_delta = ZERO6
        self.ref = None
        self.anchor = None

    def reset(self) -> tuple[bool, str]:
        """Clear the latch (an explicit, logged operator action). Motion restarts from rest."""
        was = self.latch_reason
        self.latched = False
        self.latch_reason = ""
        self.invalid_wrench_run = 0
        self.last_delta = ZERO6
        self.ref = None
        self.anchor = None
        return True, f"latch cleared (was: {was or 'not latched'})"

    # -- the rule --------------------------------------------------------------------------
    def _hold(self, *reasons: str) -> Verdict:
        self.vetoed += 1
        self.last_delta = ZERO6
        return Verdict(ZERO6, False, zones=self.zones, reasons=reasons)

    def hold(self, reason: str) -> Verdict:
        """A hold decided outside the rule (the cycle check): a zero step, counted as a veto."""
        return self._hold(reason)

    def observe_wrench(self, wrench: Wrench, pose: Vec6 | None) -> None:
        """Judge every record a message carries, as it arrives: a long run of invalid ones latches,
        any one over a force limit latches (at the newest robot pose; before the first state nothing
        can move), and each feeds the liveness watch."""
        samples = wrench.samples()
        live = self.liveness
        for s in samples:
            if s.valid and all_finite(s.force) and all_finite(s.torque):
                self.invalid_wrench_run = 0
            else:
                self.invalid_wrench_run += 1
                if out_of_range(s.status):  # saturated: the force is at least the sensor's range
                    self.latch(f"a force/torque reading beyond the sensor's range (status {s.status:#010x}, "
                               f"ft_sequence {s.ft_sequence}): an overload")
                elif self.invalid_wrench_run >= self.params.invalid_wrench_latch:
                    self.latch(f"{self.invalid_wrench_run} invalid wrench samples in a row")
            live.observe(s)
        if pose is None or not all_finite(pose):
            return
        self.samples_checked += len(samples)
        r_base_sensor = mul9(abc9(pose[3], pose[4], pose[5]), self._mount)
        load_f, load_t = wrench_of_payload(r_base_sensor, self.params.payload)
        why = first_over_limit(samples, load_f, load_t, self.limits)
        if why:
            self.latch(why)

    def check_wrench(self, wrench: Wrench, pose: Vec6) -> str:
        """'' if the wrench is sane at this pose, else why not (and latch if it is dangerous)."""
        if not (wrench.valid and all_finite(wrench.force) and all_finite(wrench.torque)):
            return "wrench invalid"
        raw = math.sqrt(sum(f * f for f in wrench.force))
        if raw > self.params.raw_force_limit:
            self.latch(f"raw force {raw:.0f} N over {self.params.raw_force_limit:.0f} N")
            return "raw force over limit"
        r_base_sensor = mul9(abc9(pose[3], pose[4], pose[5]), self._mount)
        f_ext, t_ext = external_wrench(wrench.force, wrench.torque, r_base_sensor, self.params.payload)
        fn = math.sqrt(sum(f * f for f in f_ext))
        tn = math.sqrt(sum(t * t for t in t_ext))
        if fn > self.params.force_limit:
            self.latch(f"external force {fn:.0f} N over {self.params.force_limit:.0f} N")
            return "external force over limit"
        if tn > self.params.torque_limit:
            self.latch(f"external torque {tn:.0f} N m over {self.params.torque_limit:.0f} N m")
            return "external torque over limit"
        return ""

    def evaluate(
        self,
        cmd: MotionCommand,
        state: RobotState | None,
        state_age_ns: int,
        wrench: Wrench | None,
        wrench_age_ns: int,
    ) -> Verdict:
        """The step robot_gw may execute for ``cmd`` given the newest inputs and their ages."""
        c = self.params
        if not (all_finite(cmd.delta) and all_finite(cmd.velocity)):
            self.latch("non-finite command")
            return self._hold("non-finite command")
        if self.latched:
            return self._hold("latched: " + self.latch_reason)
        if state is None or state_age_ns > c.state_timeout * NS_PER_S:
            return self._hold("robot state stale")
        if not all_finite(state.pose):
            self.latch("non-finite robot pose")
            return self._hold("non-finite robot pose")
        if not (0 <= state.ipoc - cmd.ipoc <= c.max_command_lag):
            return self._hold("command does not answer the newest robot state")
        if wrench is None or wrench_age_ns > c.wrench_timeout * NS_PER_S:
            return self._hold("wrench stale")
        if self.liveness.frozen:
            return self._hold(self.liveness.reason)
        why = self.check_wrench(wrench, state.pose)
        if why:
            return self._hold(why)

        ts = c.cycle_s
        lim_t = step_change(c.a_max, ts)
        lim_r = step_change(c.rot_a_max, ts)
        t, s1 = _scale_to_norm(cmd.delta[0:3], c.speed * ts)
        r, s2 = _scale_to_norm(cmd.delta[3:6], c.rot_speed * ts)
        scaled = s1 or s2
        step = (*t, *r)

        rotvec = orientation_coordinates(state.pose[3:6], c.walls.centre_abc)
        measured = [*state.pose[0:3], *(float(v) for v in rotvec)]
        if self.anchor is None:
            # Arming: refuse while any axis is already beyond its outer wall (a wrong wall config
            # or a robot left outside): the operator could only steer toward a centre they did
            # not choose. Jog the robot inside, or fix the walls.
            now_zones = tuple(wall_zones(_xyz(measured, 0), _xyz(measured, 3), c.walls))
            if Zone.BEYOND in now_zones:
                self.zones = now_zones
                return self._hold("pose beyond the outer wall at arming: jog inside or fix the walls")
        ref = self._reference(state, measured)
        walled, zones = wall_steps(_xyz(ref, 0), _xyz(ref, 3), step, c.walls)
        self.zones = tuple(zones)
        if walled != step:
            scaled = True
        gain: Vec6 = tuple(_gain(walled[i], step[i]) for i in range(6))  # type: ignore[assignment]  # a 6-tuple by construction; mypy cannot count a generator's items

        # The ramp, against what robot_gw commanded last (it reports it in every state).
        e = state.last_step if all_finite(state.last_step) and len(state.last_step) == 6 else ZERO6
        rt, l1 = ramp3(e[0:3], walled[0:3], lim_t)
        rr, l2 = ramp3(e[3:6], walled[3:6], lim_r)
        scaled = scaled or l1 or l2
        ramped: Vec6 = (*rt, *rr)
        out, plan, braking = self._horizon(ref, e, ramped, lim_t, lim_r)

        # Invariants, checked once more on what leaves: finite, within both caps and the ramp.
        tn = norm3(out[0:3])
        rn = norm3(out[3:6])
        eps = 1e-12
        bad = not all_finite(out) or tn > c.speed * ts + eps or rn > c.rot_speed * ts + eps
        bad = bad or _dist3(out[0:3], e[0:3]) > lim_t * (1 + 1e-9) + eps
        bad = bad or _dist3(out[3:6], e[3:6]) > lim_r * (1 + 1e-9) + eps
        if bad:
            self.latch("internal: approved step broke an invariant")
            return self._hold("internal invariant")
        self.last_delta = out
        self.approved += 1
        reasons = ("braking: the outer wall is within the braking distance",) if braking else ()
        return Verdict(out, True, scaled=scaled or braking, zones=self.zones, reasons=reasons, plan=plan,
                       wall_gain=gain, braking=braking)

    def _reference(self, state: RobotState, measured: list[float]) -> list[float]:
        """Where the robot will be once every step commanded so far is executed (the walls' x_prev).

        The measured pose at the last resync plus the steps robot_gw reports it commanded since
        (RobotState.commanded); it snaps back to the measured pose when the two drift apart by more
        than the resync tolerance (a restarted robot_gw, a robot moved by other means).
        """
        c = self.params
        cm = state.commanded if len(state.commanded) == 6 and all_finite(state.commanded) else ZERO6
        anchor = self.anchor
        if anchor is not None:
            pose0, cm0 = anchor
            ref = [pose0[i] + cm[i] - cm0[i] for i in range(6)]
            far = any(abs(ref[i] - measured[i]) > c.resync_tolerance for i in range(3)) or any(
                abs(ref[i] - measured[i]) > c.rot_resync_tolerance for i in range(3, 6))
            if not far:
                self.ref = ref
                return ref
        self.anchor = (list(measured), tuple(cm))
        self.ref = list(measured)
        return self.ref

    def _horizon(self, ref: list[float], e: Vec6, ramped: Vec6, lim_t: float,
                 lim_r: float) -> tuple[Vec6, tuple[Vec6, ...], bool]:
        """(step, plan, braking): the longest horizon the walls allow with braking at its end."""
        c = self.params
        pos = (ref[0], ref[1], ref[2])
        rot = (ref[3], ref[4], ref[5])
        mt, mr = MARGIN_RAMPS * lim_t, MARGIN_RAMPS * lim_r
        hold = c.horizon_cycles

        def ok(d: Vec6, n: int) -> bool:
            return plan_within(pos, rot, d, n, lim_t, lim_r, c.walls, mt, mr)

        if ok(ramped, hold):
            return ramped, (ramped,) * (hold - 1), False
        if ok(ramped, 1):
            return ramped, (), False
        bt = brake3(e[0:3], lim_t)
        br = brake3(e[3:6], lim_r)
        brake: Vec6 = (*bt, *br)
        lo, hi = 0.0, 1.0  # the longest feasible step between the hardest brake and the ramped step
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if ok(_mix(brake, ramped, mid), 1):
                lo = mid
            else:
                hi = mid
        return _mix(brake, ramped, lo), (), True


def _mix(a: Vec6, b: Vec6, k: float) -> Vec6:
    """a + k (b - a)."""
    return tuple(a[i] + k * (b[i] - a[i]) for i in range(6))  # type: ignore[return-value]  # a 6-tuple by construction; mypy cannot count a generator's items


def _dist3(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
