"""Payload gravity compensation and identification for a wrist force/torque sensor.

Sign convention: the sensor reads the wrench that everything beyond it (the load, and the human
pushing on the load) exerts on it, in the sensor frame, torque about the sensor origin. With
``R`` the sensor's orientation in the base frame (``v_base = R @ v_sensor``) and ``g`` gravity in
the base frame (m/s^2, pointing down), a static load of mass ``m`` with centre of mass ``c``
(sensor frame) reads

    F = R^T m g + f0                 T = c x (R^T m g) + t0

with ``f0``, ``t0`` the sensor's offsets (what it reads with nothing attached, after any tare).
The human's wrench is what is left: :func:`external_wrench` returns it rotated into base axes.

Dynamic (inertial) forces of the load are not compensated: at hand-guiding speeds and the
accelerations the admittance law allows they are small against the weight, but a 40 kg load
accelerated at 0.5 m/s^2 still reads 20 N, which the deadband must absorb.

A tare changes the offsets: after a tare at pose ``R_t`` with nobody touching the load, use
:func:`offsets_after_tare` (the offsets become minus the load's reading at ``R_t``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

import msgspec
import numpy as np

from core.frames import Mat9
from core.vectors import Vec3

STANDARD_GRAVITY = 9.80665
"""m/s^2, standard acceleration of gravity (the default is (0, 0, -STANDARD_GRAVITY), base z up)."""

MIN_POSES = 3
"""Fewest static poses with distinct gravity directions that determine mass, com and offsets."""

MAX_CONDITION = 30.0
"""Default limit on the condition number of the (column-scaled) identification problems."""

ROTATION_TOL = 1e-6
"""How far R^T R may be from the identity (max abs element) for R to count as a rotation."""

Matrix3 = np.ndarray | Sequence[Sequence[float]] | Mat9
"""A 3x3 rotation: numpy, nested rows, or nine floats row-major (core.frames' kernels, no allocation)."""


def _finite3(name: str, v: Sequence[float]) -> None:
    if not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be finite, got {tuple(v)!r}")


class PayloadParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The load beyond the sensor and the sensor's offsets. Mass and centre of mass have no
    default on purpose: an uncompensated 40 kg load reads as a 390 N push."""

    mass: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0, description="Mass of the load, kg")]
    com: Annotated[Vec3, msgspec.Meta(description="Centre of mass in the sensor frame, m")]
    force_offset: Annotated[Vec3, msgspec.Meta(
        description="Sensor frame: the force reading with nothing attached, N")] = (0.0, 0.0, 0.0)
    torque_offset: Annotated[Vec3, msgspec.Meta(
        description="Sensor frame: the torque reading with nothing attached, N m")] = (0.0, 0.0, 0.0)
    gravity: Annotated[Vec3, msgspec.Meta(
        description="Gravity in the BASE frame, m/s^2")] = (0.0, 0.0, -STANDARD_GRAVITY)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass) and self.mass >= 0.0):
            raise ValueError(f"mass must be finite and >= 0 kg, got {self.mass!r}")
        for name in ("com", "force_offset", "torque_offset", "gravity"):
            _finite3(name, getattr(self, name))


class IdentifiedPayload(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The result of :func:`identify`: the parameters and how well they explain the samples."""

    payload: PayloadParams
    force_rms: float  # N, RMS residual of the force model over all samples and components
    torque_rms: float  # N m, the same for the torque model
    condition: float  # the larger condition number of the two (column-scaled) problems
    samples: int


def _rows(r: Matrix3) -> tuple[float, ...]:
    """Nine floats, row-major, of a 3x3 matrix (nine floats already, numpy or nested sequence)."""
    if len(r) == 9:  # a Mat9: the per-cycle callers pass one
        return tuple(r)  # nine floats, by the length just checked
    rows = r.tolist() if isinstance(r, np.ndarray) else r
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows  # type: ignore[misc]  # 3 rows of 3 here
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22)


def _weight_s(r: tuple[float, ...], payload: PayloadParams) -> Vec3:
    """R^T m g: the load's weight in the sensor frame."""
    m = payload.mass
    gx, gy, gz = payload.gravity
    return (
        m * (r[0] * gx + r[3] * gy + r[6] * gz),
        m * (r[1] * gx + r[4] * gy + r[7] * gz),
        m * (r[2] * gx + r[5] * gy + r[8] * gz),
    )


def external_wrench(
    force_s: Vec3, torque_s: Vec3, r_base_sensor: Matrix3, payload: PayloadParams
) -> tuple[Vec3, Vec3]:
    """The human's wrench in base axes (N; N m about the sensor origin): the reading minus the
    offsets and the load's weight. A non-finite input gives a non-finite output (check it)."""
    r = _rows(r_base_sensor)
    wx, wy, wz = _weight_s(r, payload)
    cx, cy, cz = payload.com
    ox, oy, oz = payload.force_offset
    px, py, pz = payload.torque_offset
    fx, fy, fz = force_s[0] - ox - wx, force_s[1] - oy - wy, force_s[2] - oz - wz
    tx = torque_s[0] - px - (cy * wz - cz * wy)
    ty = torque_s[1] - py - (cz * wx - cx * wz)
    tz = torque_s[2] - pz - (cx * wy - cy * wx)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    return (
        (r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz),
        (r00 * tx + r01 * ty + r02 * tz, r10 * tx + r11 * ty + r12 * tz, r20 * tx + r21 * ty + r22 * tz),
    )


def wrench_of_payload(r_base_sensor: Matrix3, payload: PayloadParams) -> tuple[Vec3, Vec3]:
    """What the sensor reads (sensor frame) with the load alone at this pose: weight plus offsets."""
    wx, wy, wz = _weight_s(_rows(r_base_sensor), payload)
    cx, cy, cz = payload.com
    ox, oy, oz = payload.force_offset
    px, py, pz = payload.torque_offset
    return (
        (wx + ox, wy + oy, wz + oz),
        (cy * wz - cz * wy + px, cz * wx - cx * wz + py, cx * wy - cy * wx + pz),
    )


def offsets_after_tare(payload: PayloadParams, r_base_sensor_at_tare: Matrix3) -> PayloadParams:
    """The payload with the offsets a tare at this pose (nobody touching the load) leaves behind."""
    bare = msgspec.structs.replace(payload, force_offset=(0.0, 0.0, 0.0), torque_offset=(0.0, 0.0, 0.0))
    f, t = wrench_of_payload(r_base_sensor_at_tare, bare)
    return msgspec.structs.replace(
        payload, force_offset=(-f[0], -f[1], -f[2]), torque_offset=(-t[0], -t[1], -t[2])
    )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _refuse(n: int, cond: float, limit: float) -> ValueError:
    return ValueError(
        f"payload identification refused: {n} sample(s), condition number {cond:.3g} (limit {limit:g}). "
        f"It needs at least {MIN_POSES} static poses whose gravity directions in the sensor frame differ "
        "clearly: tilt the load about two different horizontal axes (e.g. 6-8 poses spread over +-30 deg "
        "or more). Poses that differ only by a rotation about the vertical count as one; poses that all "
        "share one rotation axis work only with a wide spread (+-45 deg or more) about an axis far from "
        "vertical."
    )


def identify(
    samples: Sequence[tuple[Vec3, Vec3, Matrix3]],
    gravity: Vec3 = (0.0, 0.0, -STANDARD_GRAVITY),
    max_condition: float = MAX_CONDITION,
) -> IdentifiedPayload:
    """Least-squares mass, centre of mass and offsets from static samples (force_s, torque_s, R).

    Two linear problems: F = (R^T g) m + f0, then T = (m c) x (R^T g) + t0 = -[R^T g]x (m c) + t0.
    Raises ValueError when the poses are too few or too alike, or the result is not physical.
    """
    n = len(samples)
    g = np.asarray(gravity, dtype=float)
    g_norm = float(np.linalg.norm(g))
    if not (np.all(np.isfinite(g)) and g_norm > 0.0):
        raise ValueError(f"gravity must be a finite non-zero vector, got {tuple(gravity)!r}")
    if n < MIN_POSES:
        raise _refuse(n, math.inf, max_condition)
    a_f = np.zeros((3 * n, 4))
    a_t = np.zeros((3 * n, 6))
    b_f = np.empty(3 * n)
    b_t = np.empty(3 * n)
    eye = np.eye(3)
    for i, (force, torque, rot) in enumerate(samples):
        r = np.asarray(rot, dtype=float)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise ValueError(f"sample {i}: the rotation must be a finite 3x3 matrix")
        if np.max(np.abs(r.T @ r - eye)) > ROTATION_TOL or np.linalg.det(r) <= 0.0:
            raise ValueError(f"sample {i}: the matrix is not a rotation (R^T R != I or det(R) <= 0)")
        f, t = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
        if f.shape != (3,) or t.shape != (3,) or not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            raise ValueError(f"sample {i}: force and torque must be three finite numbers each")
        u = r.T @ g / g_norm  # unit gravity direction in the sensor frame (columns scaled to 1)
        rows = slice(3 * i, 3 * i + 3)
        a_f[rows, 0] = u
        a_f[rows, 1:] = eye
        a_t[rows, :3] = -_skew(u)
        a_t[rows, 3:] = eye
        b_f[rows] = f
        b_t[rows] = t
    cond = max(float(np.linalg.cond(a_f)), float(np.linalg.cond(a_t)))
    if not cond <= max_condition:
        raise _refuse(n, cond, max_condition)
    x_f = np.linalg.lstsq(a_f, b_f, rcond=None)[0]
    x_t = np.linalg.lstsq(a_t, b_t, rcond=None)[0]
    mass = float(x_f[0]) / g_norm
    if not mass > 0.0:
        raise ValueError(
            f"identified mass {mass:.4g} kg is not positive: check the sensor's sign convention "
            "(it must read the wrench the load exerts on it), the rotations and the gravity vector"
        )
    com = x_t[:3] / (mass * g_norm)
    payload = PayloadParams(
        mass=mass,
        com=tuple(com.tolist()),
        force_offset=tuple(x_f[1:].tolist()),
        torque_offset=tuple(x_t[3:].tolist()),
        gravity=tuple(g.tolist()),
    )
    return IdentifiedPayload(
        payload=payload,
        force_rms=float(np.sqrt(np.mean((a_f @ x_f - b_f) ** 2))),
        torque_rms=float(np.sqrt(np.mean((a_t @ x_t - b_t) ** 2))),
        condition=cond,
        samples=n,
    )
