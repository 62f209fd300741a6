"""What the payload identification (core.identify) reports: plain structs, no mathematics, so that
common.messages can carry the report without loading the procedure (and the stand-ins, which build
on common, load none of the law library's frames and payload code)."""

from __future__ import annotations

import msgspec

from core.vectors import Vec3


class PoseSample(msgspec.Struct, frozen=True):
    """One pose's static sample: mean wrench (sensor frame) at the measured sensor orientation."""

    abc: Vec3  # the robot's A B C at the sample, rad
    force: Vec3
    torque: Vec3
    rotation: tuple[float, ...]  # base <- sensor, nine floats row-major
    n: int  # wrench samples averaged


class IdentifyReport(msgspec.Struct, frozen=True, kw_only=True, tag="identify_report"):
    """The outcome: the identified payload, or why there is none (nothing is written then)."""

    ok: bool
    reason: str = ""
    mass_kg: float | None = None
    com_m: Vec3 | None = None
    force_offset_n: Vec3 | None = None
    torque_offset_nm: Vec3 | None = None
    condition: float | None = None
    force_rms_n: float | None = None
    torque_rms_nm: float | None = None
    planned_condition: float | None = None
    tilt_rad: float | None = None
    poses: int = 0
    cycles: int = 0
    samples: tuple[PoseSample, ...] = ()
