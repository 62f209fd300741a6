"""Configuration of the safety supervisor: its limits on the external wrench, its watchdogs.

The walls, the payload, the sensor mount, the cycle and the speed and acceleration limits are the
cell's (cell.yaml, common/cell.py): the properties below read them from the spec. Each field's
description is in its type (the README table is generated from it: ``python -m common.configdoc``).
"""

from __future__ import annotations

from typing import Annotated, ClassVar

import msgspec

from common.cell import CellConfig
from common.config import SensorMount
from core.payload import PayloadParams
from core.walls import WallParams


def _d(text: str, **bounds: object) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)  # type: ignore[arg-type]


class SafetyConfig(CellConfig, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Everything safety_walls enforces. Loaded and checked before the first approval.

    The cell spec must hold ``walls`` and ``payload``: a supervisor that does not know the workspace
    and the load it guards refuses to start.
    """

    MOVED: ClassVar[dict[str, str]] = {
        "walls": "walls", "payload": "payload", "mount": "mount", "ts": "cycle.cycle_s",
        "speed_cap": "limits.speed", "rot_speed_cap": "limits.rot_speed", "accel_cap": "limits.a_max",
        "rot_accel_cap": "limits.rot_a_max", "horizon_cycles": "limits.horizon_cycles",
    }

    force_limit: Annotated[float, _d("External force (after payload compensation) above which to latch, N.",
                                     gt=0)] = 250.0
    torque_limit: Annotated[float, _d("External torque above which to latch, N m.", gt=0)] = 80.0
    raw_force_limit: Annotated[float, _d("Raw sensor force reading above which to latch, N.", gt=0)] = 900.0
    state_timeout: Annotated[float, _d("A RobotState older than this holds, s.", gt=0)] = 0.012
    wrench_timeout: Annotated[float, _d(
        "A Wrench older than this holds, s (sensor_gw's death is seen at once, by its token).", gt=0)] = 0.020
    command_timeout: Annotated[float, _d("No command for this long: status not ok, s.", gt=0)] = 0.050
    max_command_lag: Annotated[int, _d("IPOC units (ms) a command may lag the newest robot state.",
                                       ge=0, le=100)] = 8
    heartbeat_hz: Annotated[float, _d("Rate of the SafetyStatus heartbeat, Hz.", gt=0, le=1000)] = 50.0
    arm_after_beats: Annotated[int, _d("Heartbeats sent before the first command is judged.",
                                       ge=1, le=1000)] = 5
    invalid_wrench_latch: Annotated[int, _d("Consecutive invalid wrench samples that latch.", ge=1)] = 25
    frozen_after_s: Annotated[float, _d(
        "Valid samples whose six values stay within frozen_tolerance (or whose ft_sequence does not "
        "advance) for this long mean the sensor's data froze: hold until it moves again, s. A live "
        "sensor's noise changes some channel within a few samples.", gt=0, le=1.0)] = 0.05
    frozen_tolerance: Annotated[float, _d(
        "How far (N, N m) values may move and still count as not changing; 0: exactly the same. Raise "
        "it above 0 only for a sensor filtered so hard that its noise is below a count.", ge=0)] = 0.0
    resync_tolerance: Annotated[float, _d(
        "The wall reference snaps to the measured pose past this distance, m.", gt=0)] = 0.01
    rot_resync_tolerance: Annotated[float, _d("The same for orientation, rad.", gt=0)] = 0.02
    realtime: Annotated[bool, _d("SCHED_FIFO for Zenoh's threads, which judge the commands.")] = True
    rt_priority: Annotated[int, _d("SCHED_FIFO priority (below robot_gw's 40).", ge=2, le=99)] = 38
    start_latched: Annotated[bool, _d("True: the first motion needs an explicit reset.")] = False

    def __post_init__(self) -> None:
        missing = [n for n in ("walls", "payload") if getattr(self.cell, n) is None]
        if missing:
            raise ValueError(f"the cell spec has no {' and no '.join(missing)}: safety_walls refuses to "
                             "guard a workspace or a load it does not know")

    # -- from the cell spec (cell.yaml): the names the supervisor's code uses ------------------
    @property
    def walls(self) -> WallParams:
        """The cell's virtual walls (eq. 11-12; cell spec: walls)."""
        return self.cell.walls  # type: ignore[return-value]

    @property
    def payload(self) -> PayloadParams:
        """The load on the sensor, for the external-force limit (cell spec: payload)."""
        return self.cell.payload  # type: ignore[return-value]

    @property
    def mount(self) -> SensorMount:
        """The sensor mount (cell spec: mount)."""
        return self.cell.mount

    @property
    def ts(self) -> float:
        """The RSI cycle, s (cell spec: cycle.cycle_s)."""
        return self.cell.cycle.cycle_s

    @property
    def ipoc_per_cycle(self) -> int:
        """IPOC units per cycle (cell spec: cycle.ipoc_per_cycle)."""
        return self.cell.cycle.ipoc_per_cycle

    @property
    def speed_cap(self) -> float:
        """TCP hand-guiding speed, m/s (cell spec: limits.speed)."""
        return self.cell.limits.speed

    @property
    def rot_speed_cap(self) -> float:
        """Rotation speed about any axis, rad/s (cell spec: limits.rot_speed)."""
        return self.cell.limits.rot_speed

    @property
    def accel_cap(self) -> float:
        """The cell's a_max, m/s^2 (cell spec: limits.a_max); robot_gw's is the same by construction."""
        return self.cell.limits.a_max

    @property
    def rot_accel_cap(self) -> float:
        """The same for rotation, rad/s^2 (cell spec: limits.rot_a_max)."""
        return self.cell.limits.rot_a_max

    @property
    def horizon_cycles(self) -> int:
        """Cycles an approval covers (cell spec: limits.horizon_cycles)."""
        return self.cell.limits.horizon_cycles
