"""safety_walls' Zenoh side: every MotionCommand judged inline, a heartbeat at a fixed rate.

Every MotionCommand is judged inline in its Zenoh callback by the pure
:class:`services.safety_walls.supervisor.SafetySupervisor` and answered with one ApprovedCommand
(the approved step, or a zero step for a hold). A heartbeat SafetyStatus goes out at a fixed rate
whether or not commands flow; robot_gw executes nothing while that heartbeat or this process's
liveliness token is missing.
"""

from __future__ import annotations

import threading
import time

import zenoh

from common import bus
from common.bus import HealthState, LatestBox, decode_or_count
from common.cyclecheck import CycleGuard, report_to
from common.messages import (
    ApprovedCommand,
    MotionCommand,
    Reply,
    RobotState,
    SafetyStatus,
    Wrench,
    decoder,
    encode,
    new_epoch,
)
from common.runner import Service
from core.units import NS_PER_S
from services.safety_walls.config import SafetyConfig
from services.safety_walls.live import LiveParams
from services.safety_walls.supervisor import SafetySupervisor, supervisor_params

COUNTERS = ("approved", "vetoed", "scaled", "malformed", "resets", "latched")


class SafetyShell:
    """Wires a SafetySupervisor to Zenoh: inputs into latest-value boxes, commands judged inline."""

    def __init__(self, svc: Service, config: SafetyConfig) -> None:
        self.svc = svc
        self.keys = keys = svc.keys
        self.log = svc.log
        self.config = config
        self.sup = SafetySupervisor(supervisor_params(config))
        self.lock = threading.Lock()  # callbacks may run on several Zenoh threads
        self.epoch = new_epoch()  # this run's identity (not a time: clocks step)
        self.ipoc_per_cycle = config.cell.cycle.ipoc_per_cycle  # the cell spec's
        self.seq = 0
        self.status_seq = 0
        self.state_box: LatestBox[RobotState] = LatestBox()
        self.wrench_box: LatestBox[Wrench] = LatestBox()
        self.last_command_ns = 0
        self.last_reasons: tuple[str, ...] = ()
        self.health = svc.health
        self.health.zero(*COUNTERS)
        self.health.extra = self._refresh_health
        # the cycle check (common.cyclecheck): hold until the robot states' cycle matches the cell spec
        self.cycle = CycleGuard(svc.name, config.cell.cycle.cycle_s, config.cell.cycle.ipoc_per_cycle,
                                report_to(self.health, log=svc.log))  # health and log/safety_walls
        self._dec_state = decoder(RobotState)
        self._dec_wrench = decoder(Wrench)
        self._dec_cmd = decoder(MotionCommand)
        self.pub_approved = svc.publisher(  # late joiners get the last seconds
            keys.approved, rate_hz=bus.CYCLE_RATE_MAX_HZ, express=True, priority=zenoh.Priority.REAL_TIME)
        self.pub_status = svc.publisher(keys.safety_status, rate_hz=config.heartbeat_hz, express=True)
        self.sensor_present = False  # sensor_gw's liveliness token: gone means no force, at once
        svc.subscriber(keys.robot_state, self._on_state)
        svc.subscriber(keys.wrench, self._on_wrench)
        svc.liveliness_subscriber(keys.alive("sensor_gw"), self._on_sensor_alive)
        self.armed = False
        svc.queryable(keys.safety_reset, self._on_reset)
        self.live = LiveParams(self)  # hrc param for the limits and walls, at rest only (live.py)

    def _on_state(self, sample: zenoh.Sample) -> None:
        msg = decode_or_count(sample, self._dec_state, self.health)
        if msg is not None:
            self.cycle.observe(msg.ipoc, msg.recv_ns or msg.stamp_ns)
            self.state_box.set(msg)

    def _on_wrench(self, sample: zenoh.Sample) -> None:
        msg = decode_or_count(sample, self._dec_wrench, self.health)
        if msg is not None:
            self.wrench_box.set(msg)
            state = self.state_box.get()[0]
            with self.lock:  # every record the message carries, at the newest pose
                self.sup.observe_wrench(msg, state.pose if state is not None else None)

    def _on_sensor_alive(self, sample: zenoh.Sample) -> None:
        self.sensor_present = sample.kind == zenoh.SampleKind.PUT

    def _on_command(self, sample: zenoh.Sample) -> None:
        cmd = decode_or_count(sample, self._dec_cmd, self.health)
        if cmd is None:
            return
        now = time.monotonic_ns()
        state, _, state_t = self.state_box.get()
        wrench, _, wrench_t = self.wrench_box.get()
        if not self.sensor_present:  # a dead sensor_gw is seen at once, not after wrench_timeout
            wrench = None
        with self.lock:
            self.last_command_ns = now
            if self.cycle.holding:
                verdict = self.sup.hold(self.cycle.reason())
            else:
                verdict = self.sup.evaluate(cmd, state, now - state_t, wrench, now - wrench_t)
            self.seq += 1
            out = ApprovedCommand(
                seq=self.seq,
                stamp_ns=time.time_ns(),
                ipoc=cmd.ipoc,
                delta=verdict.delta,
                epoch=self.epoch,
                command_seq=cmd.seq if verdict.approved else 0,
                zones=verdict.zones,
                scaled=verdict.scaled,
                wrench_recv_ns=cmd.wrench_recv_ns,
                state_recv_ns=cmd.state_recv_ns,
                plan=verdict.plan,
                last_ipoc=cmd.ipoc + len(verdict.plan) * self.ipoc_per_cycle,
                a_max=self.sup.params.a_max,
                rot_a_max=self.sup.params.rot_a_max,
                wall_gain=verdict.wall_gain,
            )
            self.last_reasons = verdict.reasons
        self.pub_approved.put(encode(out))
        self.health.count("approved" if verdict.approved else "vetoed")
        if not verdict.approved and verdict.reasons:
            self.health.count("veto: " + verdict.reasons[0].split(":")[0])
        if verdict.scaled:
            self.health.count("scaled")
        if verdict.braking:
            self.health.count("braking for the wall")

    def _on_reset(self, query: zenoh.Query) -> None:
        who = query.payload.to_bytes().decode("utf-8", "replace") if query.payload else ""
        with self.lock:
            ok, detail = self.sup.reset()
        self.health.count("resets")
        self.log("warn", "latch_reset", by=who or "unnamed", detail=detail)
        query.reply(self.keys.safety_reset, encode(Reply(ok=ok, detail=detail)))

    def status(self) -> SafetyStatus:
        """The heartbeat: ok only when not latched and every input is fresh."""
        now = time.monotonic_ns()
        c = self.config
        reasons = list(self.last_reasons)
        _, n_state, state_t = self.state_box.get()
        _, n_wrench, wrench_t = self.wrench_box.get()
        if n_state == 0 or now - state_t > c.state_timeout * NS_PER_S:
            reasons.append("robot state stale")
        if n_wrench == 0 or now - wrench_t > c.wrench_timeout * NS_PER_S:
            reasons.append("wrench stale")
        if self.last_command_ns == 0 or now - self.last_command_ns > c.command_timeout * NS_PER_S:
            reasons.append("command stale")
        with self.lock:
            latched = self.sup.latched
            if latched:
                reasons.insert(0, "latched: " + self.sup.latch_reason)
            self.status_seq += 1
            return SafetyStatus(
                seq=self.status_seq,
                stamp_ns=time.time_ns(),
                ok=not reasons,
                latched=latched,
                epoch=self.epoch,
                zones=self.sup.zones,
                reasons=tuple(dict.fromkeys(reasons)),
                approved=self.sup.approved,
                vetoed=self.sup.vetoed,
            )

    def _refresh_health(self, h: HealthState) -> None:
        h.ok = not self.sup.latched and not self.cycle.reported
        h.counters["latched"] = int(self.sup.latched)
        h.counters["samples_checked"] = self.sup.samples_checked
        h.counters["sensor_frozen"] = int(self.sup.liveness.frozen)
        h.counters["sensor_frozen_events"] = self.sup.liveness.events
        h.counters.update(self.cycle.counters())

    def run(self) -> None:
        """Publish the heartbeat at a fixed rate until stopped, on absolute deadlines."""
        period = 1.0 / self.config.heartbeat_hz
        next_t = time.monotonic()
        last_latched = None
        beats = 0
        svc = self.svc
        while not svc.stopped:
            beats += 1
            if not self.armed and beats > self.config.arm_after_beats:
                self.arm()
            if beats % max(1, int(self.config.heartbeat_hz)) == 0:
                svc.keep_realtime()  # threads Zenoh started since
            self.live.beat()  # the rest watch samples the newest state here, not per cycle
            st = self.status()
            self.pub_status.put(encode(st))
            if st.latched != last_latched:
                self.log("warn" if st.latched else "info", "latch", latched=st.latched, reasons=st.reasons)
                last_latched = st.latched
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:
                next_t = time.monotonic()
                delay = 0.0
            svc.wait(max(0.0, delay))

    def arm(self) -> None:
        """Start judging commands, once robot_gw has had time to see this epoch's heartbeat.

        Approvals sent before robot_gw knows the new epoch would be refused there, while the
        acceleration cap here would count them as executed: the first real step would then be
        several ramp steps at once.
        """
        self.svc.subscriber(self.keys.command, self._on_command)
        self.armed = True
        self.log("info", "armed", after_heartbeats=self.config.arm_after_beats)
