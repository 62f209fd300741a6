"""The controller's Zenoh side: one MotionCommand per RobotState, computed inline in the state's callback.

Inputs are latest-value boxes (the newest wrench only, never a queue). The rule is
:class:`services.controller.pipeline.ControllerCore`; this class only decodes, calls it and publishes.
"""

from __future__ import annotations

import threading
import time

import msgspec
import zenoh

from common import bus
from common.bus import HealthState, LatestBox, decode_or_count
from common.cyclecheck import CycleGuard, report_to
from common.messages import ZERO6, MotionCommand, RobotState, Vec6, Wrench, decoder, encode, new_epoch
from common.runner import Service
from core.identify import Procedure
from core.units import MS_PER_NS
from services.controller import params
from services.controller.config import ControllerConfig
from services.controller.pipeline import ControllerCore, CoreParams, as_vec6

LATENCY_WINDOW = 2000
COUNTERS = ("commands", "no_force_cycles", "nonfinite_forces", "malformed", "model_followed_robot")


def core_params(cfg: ControllerConfig) -> CoreParams:
    """The rule's parameters, once, from the controller's config and the cell spec inside it."""
    if cfg.cell.payload is None:  # ControllerConfig refuses this already; the rule needs it
        raise ValueError("the controller needs the cell spec's payload")
    return CoreParams(
        model=cfg.model, payload=cfg.cell.payload, mount_abc=cfg.cell.mount.abc,
        axes_enabled=cfg.axes_enabled, wrench_timeout_s=cfg.wrench_timeout, overload_force=cfg.overload_force,
        overload_torque=cfg.overload_torque, frozen_after_s=cfg.frozen_after_s,
        frozen_tolerance=cfg.frozen_tolerance)


class ControllerShell:
    """Wires ControllerCore to Zenoh through the service runner."""

    def __init__(self, svc: Service, config: ControllerConfig, procedure: Procedure | None = None) -> None:
        self.core = ControllerCore(core_params(config))
        self.procedure = procedure  # payload identification instead of the admittance model
        self.log = svc.log
        self.lock = threading.Lock()
        self.epoch = new_epoch()  # this run's identity (not a time: clocks step)
        self.seq = 0
        self.wrench_box: LatestBox[Wrench] = LatestBox()
        self.pose: Vec6 | None = None  # the newest robot pose (the overload check's payload compensation)
        self.health = svc.health
        self.compute_ms = self.health.window("compute", LATENCY_WINDOW)  # state's callback, start to put
        self.wrench_age_ms = self.health.window("wrench_age", LATENCY_WINDOW)  # newest force -> packet
        self.health.zero(*COUNTERS)
        self.health.extra = self._refresh_health
        self.cycle = CycleGuard(svc.name, config.cell.cycle.cycle_s, config.cell.cycle.ipoc_per_cycle,
                                report_to(self.health, log=svc.log))  # until it matches: no force
        self._dec_state = decoder(RobotState)
        self._dec_wrench = decoder(Wrench)
        self.pub = svc.publisher(  # late joiners get the last seconds
            svc.keys.command, rate_hz=bus.CYCLE_RATE_MAX_HZ, express=True, priority=zenoh.Priority.REAL_TIME)
        if procedure is not None:  # the report, kept for late joiners (hrc up, a monitor)
            self.identify_pub = svc.publisher(svc.keys.identify, rate_hz=1.0)
            self.reported = False
        self.param_pub = svc.publisher(svc.keys.param_change, rate_hz=1.0)  # every accepted change
        self.keys = svc.keys
        svc.queryable(svc.keys.param_get, self._on_param_get)
        svc.queryable(svc.keys.param_set, self._on_param_set)  # the ACL lets only the operator ask
        svc.subscriber(svc.keys.wrench, self._on_wrench)
        svc.subscriber(svc.keys.robot_state, self._on_state)

    def _on_wrench(self, sample: zenoh.Sample) -> None:
        msg = decode_or_count(sample, self._dec_wrench, self.health)
        if msg is not None:
            self.wrench_box.set(msg)
            with self.lock:
                self.core.observe_wrench(msg, self.pose)
                if self.procedure is not None:
                    for s in msg.samples():
                        if s.valid:
                            self.procedure.observe((*s.force, *s.torque))

    def _on_state(self, sample: zenoh.Sample) -> None:
        t0 = time.perf_counter_ns()
        state = decode_or_count(sample, self._dec_state, self.health)
        if state is None:
            return
        self.pose = state.pose
        wrench, _, wrench_t = self.wrench_box.get()
        cycle_ok = self.cycle.observe(state.ipoc, state.recv_ns or state.stamp_ns)
        if not cycle_ok:
            wrench = None  # the cycle is not (yet) the cell spec's: no force, the model stops
        if self.procedure is not None:
            self._identify_cycle(state, cycle_ok)
            return
        with self.lock:
            out, used = self.core.step(state, wrench, time.monotonic_ns() - wrench_t)
            self.seq += 1
            cmd = MotionCommand(
                seq=self.seq,
                stamp_ns=time.time_ns(),
                ipoc=state.ipoc,
                delta=as_vec6(out.delta),
                velocity=as_vec6(out.v),
                epoch=self.epoch,
                intention=tuple(out.intention),
                b_v=as_vec6(out.b),
                m_v=as_vec6(out.m),
                tank_energy=as_vec6(out.tank),
                wrench_seq=wrench.seq if (used and wrench is not None) else 0,
                wrench_recv_ns=wrench.recv_ns if (used and wrench is not None) else 0,
                state_recv_ns=state.recv_ns,
                model=self.core.model.name,
            )
        self.pub.put(encode(cmd))
        self.health.count("commands")
        if used and wrench is not None and state.recv_ns:  # the force's age at the packet's arrival
            self.wrench_age_ms.add((state.recv_ns - wrench.recv_ns) * MS_PER_NS)
        self.compute_ms.add((time.perf_counter_ns() - t0) * MS_PER_NS)

    def _on_param_get(self, query: zenoh.Query) -> None:
        with self.lock:
            values = params.names(self.core.settings)
        query.reply(self.keys.param_get, msgspec.json.encode({"ok": True, "params": values}))

    def _on_param_set(self, query: zenoh.Query) -> None:
        """{"name": ..., "value": ..., "by": ...} -> the change, or why not (the field's reason)."""
        try:
            req = msgspec.json.decode(query.payload.to_bytes() if query.payload else b"{}")
            name, value = str(req["name"]), req["value"]
        except (msgspec.DecodeError, KeyError, TypeError):
            query.reply(self.keys.param_set, msgspec.json.encode(
                {"ok": False, "detail": 'want {"name": NAME, "value": VALUE}'}))
            return
        try:
            with self.lock:
                change = self.core.set_param(name, value, time.time_ns(), str(req.get("by", "")))
        except params.ParamError as exc:
            self.log("warn", "param_refused", name=name, value=value, detail=str(exc))
            query.reply(self.keys.param_set, msgspec.json.encode({"ok": False, "detail": str(exc)}))
            return
        self.param_pub.put(encode(change))  # recorded (an MCAP channel) and listed by hrc up
        self.log("info", "param_changed", **msgspec.to_builtins(change))
        query.reply(self.keys.param_set, msgspec.json.encode({"ok": True, "change": change}))

    def _identify_cycle(self, state: RobotState, cycle_ok: bool) -> None:
        """One cycle of the payload identification: its rotation step as the command (the supervisor
        approves it as any other); once it has finished, its report on keys.identify."""
        proc = self.procedure
        assert proc is not None
        with self.lock:
            if not cycle_ok and proc.cycles > 0 and not proc.finished:
                proc.abort("the robot's cycle is not the cell spec's any more")
            rx, ry, rz = proc.step(state.pose[3:6]) if (cycle_ok or proc.cycles > 0) else (0.0, 0.0, 0.0)
            ts = self.core.params.model.cycle_s
            self.seq += 1
            cmd = MotionCommand(seq=self.seq, stamp_ns=time.time_ns(), ipoc=state.ipoc,
                                delta=(0.0, 0.0, 0.0, rx, ry, rz),
                                velocity=(0.0, 0.0, 0.0, rx / ts, ry / ts, rz / ts),
                                epoch=self.epoch, b_v=ZERO6, m_v=ZERO6, state_recv_ns=state.recv_ns,
                                model="identify")
            report = proc.result if proc.finished and not self.reported else None
            if report is not None:
                self.reported = True
        self.pub.put(encode(cmd))
        self.health.count("commands")
        if report is not None:
            self.identify_pub.put(encode(report))  # recorded, and hrc up's end of the run
            self.log("info" if report.ok else "error",
                     "payload_identified" if report.ok else "payload_identification_refused",
                     mass_kg=report.mass_kg, com_m=report.com_m, condition=report.condition,
                     reason=report.reason)

    def _refresh_health(self, h: HealthState) -> None:
        """The rule's own counters into the health answer (a Zenoh thread; reads only)."""
        h.counters["no_force_cycles"] = self.core.no_force_cycles
        h.counters["nonfinite_forces"] = self.core.model.nonfinite  # > 0: hrc up lists it as a problem
        h.counters["model_followed_robot"] = self.core.followed
        h.counters["overload_cycles"] = self.core.overload_cycles
        h.counters["frozen_sensor_cycles"] = self.core.frozen_cycles
        h.counters["sensor_frozen"] = int(self.core.liveness.frozen)
        h.counters.update(self.cycle.counters())

