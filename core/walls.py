"""Virtual walls (paper section 3, eq. 11-12): how much of a proposed step the robot may take.

Per axis there is an inner wall ``[lo, hi]`` around the centre ``x_c = (lo + hi) / 2`` and an
outer wall ``margin`` further out, ``[lo - margin, hi + margin]``. With ``x_prev`` the position at
the previous cycle and ``step`` the admittance model's increment for this cycle:

- inside the inner wall the step passes unchanged (eq. 11);
- between the walls a step toward the nearer wall is multiplied by
  ``1 / exp((|x_prev - x_c| - |x_lim - x_c|) / h)`` (eq. 12), a step away from it passes;
- at or beyond the outer wall a step toward the wall is zero, a step away passes.

Choices where the paper is silent (see docs/WALLS-AND-PAYLOAD.md):

- "toward the wall" is the step's sign (outward = away from the centre on ``x_prev``'s side).
  Eq. 12's literal test ``|x_prev + step - x_lim| > |x_prev - x_lim|`` would also attenuate an
  inward step that overshoots the inner wall by more than its start depth; we let it pass.
- eq. 12 alone never reaches zero (at the outer wall it still passes ``exp(-margin / h)``), and a
  step from inside may be longer than the margin. So every result is clipped: from a position
  within the outer walls the new position stays within them (exactly, in floating point); from a
  position beyond them it never moves further out. Clipping a step that would cross the opposite
  outer wall (a step longer than the whole range) is the only way a step away is shortened.
- a NaN or infinite input gives a zero step (fail-safe: hold still).
- the zone returned is the zone of ``x_prev``, the one that decided.

Orientation walls act on the rotation vector of ``R @ R_centre^T`` (:func:`orientation_coordinates`),
each component treated as an independent coordinate with its own ``WallAxis``: an approximation
that reads naturally for moderate ranges (tens of degrees), where the components are close to
rotations about the base axes. :func:`wall_steps` applies the law to the exact change of those
coordinates and maps the result back to a base-frame increment, so that the orientation invariant
holds as exactly as the position one (to rounding).
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec

from core.frames import abc9, exp9, log9, mul9, mul9_t
from core.units import RAD_PER_DEG
from core.vectors import Vec3, Vec6, Zone, all_finite

MAX_ORIENTATION_OUTER = math.pi / 2
"""rad: limit on every orientation outer wall, so the whole box keeps |phi| < pi (log is unique)."""

_STEP_GUARD = 2.0  # a mapped-back rotation step longer than this times the request is refused
_STEP_GUARD_ABS = 1e-12  # rad, slack on that guard for rounding


class WallAxis(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The walls of one axis, in the axis's unit (m for position, rad for orientation)."""

    lo: Annotated[float, msgspec.Meta(
        description="Inner wall, low side (x_min_i); the centre is (lo + hi) / 2")]
    hi: Annotated[float, msgspec.Meta(description="Inner wall, high side (x_max_i)")]
    margin: Annotated[float, msgspec.Meta(gt=0, description="Distance from the inner to the outer wall")]
    h: Annotated[float, msgspec.Meta(gt=0, description="Mobility parameter of eq. 12, the axis's unit")]

    def __post_init__(self) -> None:
        for name in ("lo", "hi", "margin", "h"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be a finite number, got {getattr(self, name)!r}")
        if not self.lo < self.hi:
            raise ValueError(f"inner wall lo ({self.lo}) must be below hi ({self.hi})")
        if not self.margin > 0:
            raise ValueError(f"margin ({self.margin}) must be > 0")
        if not self.h > 0:
            raise ValueError(f"h ({self.h}) must be > 0")


def _pos_axis() -> WallAxis:
    return WallAxis(lo=-0.05, hi=0.05, margin=0.05, h=0.01)


def _rot_axis() -> WallAxis:
    return WallAxis(lo=-5 * RAD_PER_DEG, hi=5 * RAD_PER_DEG, margin=5 * RAD_PER_DEG, h=1 * RAD_PER_DEG)


class WallParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Walls of the three position axes (m) and the three orientation coordinates (rad).

    The defaults are a small box (inner +-50 mm, outer +-100 mm; inner +-5 deg, outer +-10 deg)
    about the base origin and the zero orientation: no real cell works there, so a supervisor that
    refuses to arm while any axis is BEYOND (see :func:`zones`) will not move on the defaults.
    """

    position: Annotated[tuple[WallAxis, WallAxis, WallAxis], msgspec.Meta(
        description="Walls of x, y, z in the base frame, m")] = (_pos_axis(), _pos_axis(), _pos_axis())
    orientation: Annotated[tuple[WallAxis, WallAxis, WallAxis], msgspec.Meta(
        description="Walls of the three orientation coordinates about centre_abc, rad"
    )] = (_rot_axis(), _rot_axis(), _rot_axis())
    centre_abc: Annotated[Vec3, msgspec.Meta(
        description="KUKA A B C of the orientation whose coordinates are 0, rad")] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in self.centre_abc):
            raise ValueError(f"centre_abc must be finite, got {self.centre_abc!r}")
        for i, ax in enumerate(self.orientation):
            reach = max(abs(ax.lo - ax.margin), abs(ax.hi + ax.margin))
            if reach > MAX_ORIENTATION_OUTER:
                raise ValueError(
                    f"orientation[{i}]: outer wall reaches {reach:.4f} rad from the centre orientation; "
                    f"at most {MAX_ORIENTATION_OUTER:.4f} rad (90 deg) is allowed"
                )


def zone_of(x: float, axis: WallAxis) -> Zone:
    """Zone of one coordinate: INSIDE [lo, hi], BEYOND at or past the outer wall, else BETWEEN."""
    if not math.isfinite(x):
        return Zone.BEYOND
    if axis.lo <= x <= axis.hi:
        return Zone.INSIDE
    if x >= axis.hi + axis.margin or x <= axis.lo - axis.margin:
        return Zone.BEYOND
    return Zone.BETWEEN


def wall_step(x_prev: float, step: float, axis: WallAxis) -> tuple[float, Zone]:
    """The part of ``step`` the walls let through from ``x_prev`` (eq. 11-12), and x_prev's zone."""
    if not math.isfinite(x_prev):
        return 0.0, Zone.BEYOND
    zone = zone_of(x_prev, axis)
    if not math.isfinite(step):
        return 0.0, zone
    lo, hi = axis.lo, axis.hi
    high_side = x_prev >= 0.5 * (lo + hi)
    outward = step > 0.0 if high_side else step < 0.0
    passed = step
    if outward and zone is Zone.BETWEEN:
        depth = x_prev - hi if high_side else lo - x_prev  # = |x_prev - x_c| - |x_lim - x_c|
        passed = step / math.exp(depth / axis.h)  # eq. 12
    elif outward and zone is Zone.BEYOND:
        passed = 0.0
    # Never past an outer wall, never further out once beyond (clip, exact in floating point).
    upper = max(hi + axis.margin, x_prev)
    lower = min(lo - axis.margin, x_prev)
    if x_prev + passed > upper:
        passed = upper - x_prev
        while x_prev + passed > upper:
            passed = math.nextafter(passed, -math.inf)
    elif x_prev + passed < lower:
        passed = lower - x_prev
        while x_prev + passed < lower:
            passed = math.nextafter(passed, math.inf)
    return passed, zone


def orientation_coordinates(abc: Vec3, centre_abc: Vec3) -> Vec3:
    """Rotation vector of R(abc) @ R(centre_abc)^T in the base frame: what orientation walls act on."""
    return log9(mul9_t(abc9(*abc), abc9(*centre_abc)))


def zones(position: Vec3, rotvec: Vec3, params: WallParams) -> tuple[Zone, ...]:
    """Zones of all six coordinates (x y z, then orientation coordinates about x y z)."""
    return tuple(zone_of(x, ax) for x, ax in zip(position, params.position, strict=True)) + tuple(
        zone_of(x, ax) for x, ax in zip(rotvec, params.orientation, strict=True)
    )


def wall_steps(
    pose_prev_pos: Vec3, rotvec_prev: Vec3, delta: Vec6, params: WallParams
) -> tuple[Vec6, tuple[Zone, ...]]:
    """Apply the walls to one cycle's correction ``delta`` (m, rad; base frame x y z rx ry rz).

    ``rotvec_prev`` is :func:`orientation_coordinates` of the previous pose. The rotation part is
    walled in those coordinates: their exact change under ``delta[3:6]`` goes through
    :func:`wall_step` per axis and is mapped back to a base-frame increment.
    """
    px, zx = wall_step(pose_prev_pos[0], delta[0], params.position[0])
    py, zy = wall_step(pose_prev_pos[1], delta[1], params.position[1])
    pz, zz = wall_step(pose_prev_pos[2], delta[2], params.position[2])
    fx, fy, fz = rotvec_prev
    dx, dy, dz = delta[3], delta[4], delta[5]
    ox, oy, oz = params.orientation
    if not all_finite((fx, fy, fz, dx, dy, dz)):
        zr = (zone_of(fx, ox), zone_of(fy, oy), zone_of(fz, oz))
        return (px, py, pz, 0.0, 0.0, 0.0), (zx, zy, zz, *zr)
    r_prev = exp9(fx, fy, fz)
    nx, ny, nz = log9(mul9(exp9(dx, dy, dz), r_prev))
    cx, cy, cz = nx - fx, ny - fy, nz - fz  # the coordinates' change this step would make
    sx, zrx = wall_step(fx, cx, ox)
    sy, zry = wall_step(fy, cy, oy)
    sz, zrz = wall_step(fz, cz, oz)
    zs = (zx, zy, zz, zrx, zry, zrz)
    if sx == cx and sy == cy and sz == cz:
        return (px, py, pz, dx, dy, dz), zs
    rx, ry, rz = log9(mul9_t(exp9(fx + sx, fy + sy, fz + sz), r_prev))
    asked = math.sqrt(dx * dx + dy * dy + dz * dz)
    if math.sqrt(rx * rx + ry * ry + rz * rz) > _STEP_GUARD * asked + _STEP_GUARD_ABS:
        return (px, py, pz, 0.0, 0.0, 0.0), zs  # a wrap of the rotation vector: hold (fail-safe)
    return (px, py, pz, rx, ry, rz), zs
