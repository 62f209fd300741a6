"""One sample message of every cell type, on the key it travels on: test and benchmark traffic
(recorder throughput, codec round trips), filled the way the services fill them."""

from __future__ import annotations

import msgspec

from common.messages import (
    ApprovedCommand,
    ForceSample,
    Health,
    Intention,
    Keys,
    MotionCommand,
    Reply,
    RobotState,
    SafetyStatus,
    Wrench,
    Zone,
)


def messages_of_every_type(keys: Keys, seq: int, stamp_ns: int) -> list[tuple[str, msgspec.Struct]]:
    """One message of each cell type, on the key it travels on (Reply on a request key)."""
    v6 = (0.1 * seq, -0.2, 0.3, 0.0, 0.01, -0.01)
    return [
        (keys.wrench, Wrench(seq=seq, stamp_ns=stamp_ns, force=(1.0, 2.0, float(seq)),
                             torque=(0.1, 0.2, 0.3), valid=True, rdt_sequence=seq,
                             earlier=tuple(ForceSample(4 * seq - k, 4 * seq - k, (1.0, 2.0, 0.5 * k),
                                                       (0.1, 0.2, 0.3), True, 0, stamp_ns - k)
                                           for k in (3, 2, 1)))),
        (keys.robot_state, RobotState(seq=seq, stamp_ns=stamp_ns, ipoc=seq * 4, pose=v6)),
        (keys.command, MotionCommand(seq=seq, stamp_ns=stamp_ns, ipoc=seq * 4, delta=v6, velocity=v6,
                                     intention=(Intention.ACCELERATION,) * 6, b_v=(120.0,) * 6,
                                     m_v=(150.0,) * 6, model="proposed")),
        (keys.approved, ApprovedCommand(seq=seq, stamp_ns=stamp_ns, ipoc=seq * 4, delta=v6,
                                        command_seq=seq, zones=(Zone.BETWEEN,) * 6, scaled=True)),
        (keys.safety_status, SafetyStatus(seq=seq, stamp_ns=stamp_ns, ok=True, latched=False,
                                          reasons=("none",), approved=seq)),
        (keys.health("sensor_gw"), Health(service="sensor_gw", seq=seq, stamp_ns=stamp_ns,
                                          uptime_s=1.5, rates_hz={"wrench": 250.0},
                                          counters={"malformed": 0},
                                          latency_ms={"x": {"p50": 1.0}})),
        (keys.tare, Reply(ok=True, detail=f"tared {seq}")),
    ]
