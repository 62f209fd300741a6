"""The controller's Zenoh side: one MotionCommand per RobotState, computed inline in the state's callback.

Inputs are latest-value boxes (the newest wrench only, never a queue). The rule is
:class:`services.controller.pipeline.ControllerCore`; this class only decodes, calls it and publishes.
"""

from __future__ import annotations

import threading
import time

import zenoh

from common import bus
from common.bus import HealthState, LatestBox, decode_or_count, percentiles
from common.cyclecheck import CycleGuard, report_to
from common.messages import MotionCommand, RobotState, Vec6, Wrench, decoder, encode, new_epoch
from common.runner import Service
from core.units import MS_PER_NS
from services.controller.config import ControllerConfig
from services.controller.pipeline import ControllerCore, as_vec6

LATENCY_WINDOW = 2000
COUNTERS = ("commands", "no_force_cycles", "nonfinite_forces", "malformed", "model_followed_robot")


class ControllerShell:
    """Wires ControllerCore to Zenoh through the service runner."""

    def __init__(self, svc: Service, config: ControllerConfig) -> None:
        self.core = ControllerCore(config)
        self.lock = threading.Lock()
        self.epoch = new_epoch()  # this run's identity (not a time: clocks step)
        self.seq = 0
        self.wrench_box: LatestBox[Wrench] = LatestBox()
        self.pose: Vec6 | None = None  # the newest robot pose (the overload check's payload compensation)
        self.compute_us: list[float] = []
        self.wrench_age_ms: list[float] = []  # newest force sample's arrival -> the robot packet's, ms
        self.health = svc.health
        self.health.zero(*COUNTERS)
        self.health.extra = self._refresh_health
        self.cycle = CycleGuard(svc.name, config.cell.cycle.cycle_s, config.cell.cycle.ipoc_per_cycle,
                                report_to(self.health, log=svc.log))  # until it matches: no force
        self._dec_state = decoder(RobotState)
        self._dec_wrench = decoder(Wrench)
        self.pub = svc.publisher(  # late joiners get the last seconds
            svc.keys.command, rate_hz=bus.CYCLE_RATE_MAX_HZ, express=True, priority=zenoh.Priority.REAL_TIME)
        svc.subscriber(svc.keys.wrench, self._on_wrench)
        svc.subscriber(svc.keys.robot_state, self._on_state)

    def _on_wrench(self, sample: zenoh.Sample) -> None:
        msg = decode_or_count(sample, self._dec_wrench, self.health)
        if msg is not None:
            self.wrench_box.set(msg)
            with self.lock:
                self.core.observe_wrench(msg, self.pose)

    def _on_state(self, sample: zenoh.Sample) -> None:
        t0 = time.perf_counter_ns()
        state = decode_or_count(sample, self._dec_state, self.health)
        if state is None:
            return
        self.pose = state.pose
        wrench, _, wrench_t = self.wrench_box.get()
        if not self.cycle.observe(state.ipoc, state.recv_ns or state.stamp_ns):
            wrench = None  # the cycle is not (yet) the cell spec's: no force, the model stops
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
            self.wrench_age_ms.append((state.recv_ns - wrench.recv_ns) * MS_PER_NS)
            if len(self.wrench_age_ms) > LATENCY_WINDOW:
                del self.wrench_age_ms[: LATENCY_WINDOW // 2]
        self.compute_us.append((time.perf_counter_ns() - t0) / 1000.0)
        if len(self.compute_us) > LATENCY_WINDOW:
            del self.compute_us[: LATENCY_WINDOW // 2]

    def _refresh_health(self, h: HealthState) -> None:
        """The rule's own counters into the health answer (a Zenoh thread; reads only)."""
        h.counters["no_force_cycles"] = self.core.no_force_cycles
        h.counters["nonfinite_forces"] = self.core.model.nonfinite  # > 0: hrc up lists it as a problem
        h.counters["model_followed_robot"] = self.core.followed
        h.counters["overload_cycles"] = self.core.overload_cycles
        h.counters["frozen_sensor_cycles"] = self.core.frozen_cycles
        h.counters["sensor_frozen"] = int(self.core.liveness.frozen)
        h.counters.update(self.cycle.counters())
        h.latency_ms["wrench_age"] = percentiles(list(self.wrench_age_ms))
        h.latency_ms["compute"] = {k: (v if k == "n" else v / 1000.0)  # us -> ms, but not the count
                                   for k, v in percentiles(list(self.compute_us)).items()}
