"""Rotations: KUKA A B C angles, rotation matrices and rotation vectors, and base-frame increments.

Conventions (all angles in rad):

- KUKA ``A B C`` are rotations about z, y and x: ``R = Rz(A) Ry(B) Rx(C)``. ``R`` maps vectors
  given in the tool (or sensor) frame into the base frame: ``v_base = R @ v_tool``.
- A rotation vector ``phi`` is axis times angle, ``R = exp([phi]x)``, with ``|phi|`` in [0, pi].
- A base-frame rotation increment ``(rx, ry, rz)`` is a rotation vector applied on the left:
  ``R_new = exp([d]x) @ R`` (rotation about the base frame's axes, through the tool's origin).
  This is what the controller's ``delta[3:6]`` means.

Gimbal lock (B = +-90 deg): there ``A`` and ``C`` are not separately defined, only ``C - A``
(B = +90 deg) or ``A + C`` (B = -90 deg). :func:`matrix_to_abc` computes ``B`` with a formula that
is well conditioned everywhere, and, when ``cos B`` is below :data:`GIMBAL_COS`, keeps ``A`` at
a reference value (the previous ``A`` when one is given, else 0) and puts the whole remaining
rotation into ``C``. Away from the lock ``A`` and ``C`` are accurate to about ``eps / cos B``,
which is inherent to the parametrisation, not to the formulas; the rotation they describe stays
accurate to rounding everywhere.

The scalar kernels (``abc9``, ``exp9``, ``log9``, ``mul9``, ``mul9_t``, ``abc_of9``) work on nine
floats (row-major), which is faster than numpy for 3x3 matrices in a 4 ms cycle (core.walls uses
them); the public functions above them take and give numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from core.vectors import Vec3

Mat9 = tuple[float, float, float, float, float, float, float, float, float]
"""A 3x3 matrix as nine floats, row-major."""

GIMBAL_COS = 1e-9
"""Below this ``cos B`` the A B C split is treated as locked (see the module docstring)."""

_SMALL_ANGLE = 1e-4  # rad: below it exp and log use their Taylor series
_NEAR_PI_COS = -0.9  # cos(angle) below which log takes the axis from the symmetric part
IDENTITY9: Mat9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def abc9(a: float, b: float, c: float) -> Mat9:
    """Rz(a) Ry(b) Rx(c) as nine floats."""
    ca, sa = math.cos(a), math.sin(a)
    cb, sb = math.cos(b), math.sin(b)
    cc, sc = math.cos(c), math.sin(c)
    return (
        ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc,
        sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc,
        -sb, cb * sc, cb * cc,
    )  # fmt: skip


def _wrap(angle: float) -> float:
    """An angle wrapped into (-pi, pi]."""
    w = math.remainder(angle, math.tau)
    return math.pi if w == -math.pi else w


def abc_of9(m: Mat9, a_ref: float = 0.0) -> Vec3:
    """A B C of nine floats; at gimbal lock A stays at ``a_ref`` (see the module docstring)."""
    r00, r01, _r02, r10, r11, _r12, r20, r21, r22 = m
    cb = math.hypot(r00, r10)
    b = math.atan2(-r20, cb)
    if cb >= GIMBAL_COS:
        return (_wrap(math.atan2(r10, r00)), b, _wrap(math.atan2(r21, r22)))
    a = _wrap(a_ref)
    if r20 < 0.0:  # B = +90 deg: r01 = sin(C - A), r11 = cos(C - A)
        c = a + math.atan2(r01, r11)
    else:  # B = -90 deg: r01 = -sin(A + C), r11 = cos(A + C)
        c = math.atan2(-r01, r11) - a
    return (a, b, _wrap(c))


def exp9(x: float, y: float, z: float) -> Mat9:
    """Rodrigues' formula, exp([v]x), with a Taylor series for small angles."""
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        s = 1.0 - t2 / 6.0  # sin(t)/t
        k = 0.5 - t2 / 24.0  # (1 - cos t)/t^2
        c = 1.0 - k * t2  # cos t, to the same order
    else:
        t = math.sqrt(t2)
        s = math.sin(t) / t
        k = (1.0 - math.cos(t)) / t2
        c = math.cos(t)
    return (
        c + k * x * x, k * x * y - s * z, k * x * z + s * y,
        k * x * y + s * z, c + k * y * y, k * y * z - s * x,
        k * x * z - s * y, k * y * z + s * x, c + k * z * z,
    )  # fmt: skip


def log9(m: Mat9) -> Vec3:
    """Rotation vector of a rotation matrix, accurate near 0 and near pi."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = m
    sx, sy, sz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # sin(t) * axis
    c = 0.5 * (r00 + r11 + r22 - 1.0)  # cos(t)
    s = math.sqrt(sx * sx + sy * sy + sz * sz)
    if c > _NEAR_PI_COS:
        t = math.atan2(s, c)
        f = 1.0 + t * t / 6.0 if t < _SMALL_ANGLE else t / s  # t / sin(t)
        return (f * sx, f * sy, f * sz)
    # Near pi: (R + R^T)/2 - cos(t) I = (1 - cos t) k k^T; take its largest column, sign from s.
    t = math.atan2(s, c)
    d = (r00 - c, r11 - c, r22 - c)
    i = max(range(3), key=d.__getitem__)
    if i == 0:
        col = (d[0], 0.5 * (r01 + r10), 0.5 * (r02 + r20))
    elif i == 1:
        col = (0.5 * (r01 + r10), d[1], 0.5 * (r12 + r21))
    else:
        col = (0.5 * (r02 + r20), 0.5 * (r12 + r21), d[2])
    n = math.sqrt(col[0] ** 2 + col[1] ** 2 + col[2] ** 2)
    kx, ky, kz = col[0] / n, col[1] / n, col[2] / n
    if kx * sx + ky * sy + kz * sz < 0.0:
        kx, ky, kz = -kx, -ky, -kz
    return (t * kx, t * ky, t * kz)


def mul9(p: Mat9, q: Mat9) -> Mat9:
    """Matrix product p @ q of nine-float matrices."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = p
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = q
    return (
        p0 * q0 + p1 * q3 + p2 * q6, p0 * q1 + p1 * q4 + p2 * q7, p0 * q2 + p1 * q5 + p2 * q8,
        p3 * q0 + p4 * q3 + p5 * q6, p3 * q1 + p4 * q4 + p5 * q7, p3 * q2 + p4 * q5 + p5 * q8,
        p6 * q0 + p7 * q3 + p8 * q6, p6 * q1 + p7 * q4 + p8 * q7, p6 * q2 + p7 * q5 + p8 * q8,
    )  # fmt: skip


def mul9_t(p: Mat9, q: Mat9) -> Mat9:
    """p @ q^T of nine-float matrices (relative rotation when both are rotations)."""
    return mul9(p, (q[0], q[3], q[6], q[1], q[4], q[7], q[2], q[5], q[8]))


def _nine(r: np.ndarray | Sequence[Sequence[float]]) -> Mat9:
    """Nine floats of a 3x3 array-like, row-major; raises ValueError for another shape."""
    a = np.asarray(r, dtype=float)
    if a.shape != (3, 3):
        raise ValueError(f"expected a 3x3 matrix, got shape {a.shape}")
    return tuple(a.ravel().tolist())  # type: ignore[return-value]


def _matrix(m: Mat9) -> np.ndarray:
    return np.array(m, dtype=float).reshape(3, 3)


def abc_to_matrix(abc: Sequence[float]) -> np.ndarray:
    """Rotation matrix of KUKA A B C (rad): Rz(A) Ry(B) Rx(C), tool frame to base frame."""
    a, b, c = abc
    return _matrix(abc9(float(a), float(b), float(c)))


def matrix_to_abc(r: np.ndarray | Sequence[Sequence[float]], a_ref: float = 0.0) -> Vec3:
    """KUKA A B C (rad; A, C in (-pi, pi], B in [-pi/2, pi/2]) of a rotation matrix.

    ``a_ref`` is the A to keep at gimbal lock (pass the previous A for continuity).
    """
    return abc_of9(_nine(r), a_ref)


def rotvec_to_matrix(v: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle, rad)."""
    x, y, z = v
    return _matrix(exp9(float(x), float(y), float(z)))


def matrix_to_rotvec(r: np.ndarray | Sequence[Sequence[float]]) -> Vec3:
    """Rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix."""
    return log9(_nine(r))


def apply_increment(abc: Sequence[float], increment: Sequence[float]) -> Vec3:
    """A B C after rotating ``abc`` by a base-frame increment (rx, ry, rz): exp([d]x) @ R(abc)."""
    a, b, c = (float(v) for v in abc)
    x, y, z = (float(v) for v in increment)
    return abc_of9(mul9(exp9(x, y, z), abc9(a, b, c)), a)


def increment_between(abc_from: Sequence[float], abc_to: Sequence[float]) -> Vec3:
    """The base-frame increment d with R(abc_to) = exp([d]x) @ R(abc_from) (|d| <= pi)."""
    return log9(mul9_t(abc9(*(float(v) for v in abc_to)), abc9(*(float(v) for v in abc_from))))
