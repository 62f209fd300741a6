"""Cell-wide motion limits that the supervisor and robot_gw must agree on, and the braking ramp.

The commanded step (the relative correction of one RSI cycle) may differ from the previous one by
at most ``a_max * ts**2`` (translation, vector norm) and ``rot_a_max * ts**2`` (rotation), in any
scenario or fault. safety_walls checks every approval's horizon plus the braking distance of this
ramp from its end; robot_gw brakes along the same ramp when no approval is valid. Both read a_max
from the cell spec (common/cell.py ``Limits``, whose defaults are the constants here), and robot_gw
refuses an approval whose ramp is not its own (shared/DESIGN.md, Timing). Pure functions, no I/O.
"""

from __future__ import annotations

import math

A_MAX_MPS2 = 2.0
"""The cell spec's default (limits.a_max): m/s^2, largest change of the commanded TCP velocity (the
admittance model stays under 1 m/s^2)."""
ROT_A_MAX_RADPS2 = 4.0
"""rad/s^2: the same for the commanded rotation rate."""
HORIZON_CYCLES = 3
"""Cycles an approval may be executed for (its own IPOC and the next ones), before braking."""
A_MAX_TOLERANCE = 1e-9
"""Two a_max values closer than this (m/s^2 or rad/s^2) are the same ramp."""

Vec3 = tuple[float, float, float]


def step_change(a_max: float, ts: float) -> float:
    """Largest change of a per-cycle step, m (or rad), for acceleration ``a_max`` at cycle ``ts``."""
    return a_max * ts * ts


def norm3(v: tuple[float, ...]) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def ramp3(prev: Vec3, target: Vec3, limit: float) -> tuple[Vec3, bool]:
    """``target`` if it is within ``limit`` of ``prev`` (vector norm), else ``prev`` moved toward it by
    ``limit``; and whether it had to be limited. Every component lies between prev's and target's."""
    d = (target[0] - prev[0], target[1] - prev[1], target[2] - prev[2])
    n = norm3(d)
    if n <= limit:
        return target, False
    k = limit / n
    return (prev[0] + d[0] * k, prev[1] + d[1] * k, prev[2] + d[2] * k), True


def brake3(prev: Vec3, limit: float) -> Vec3:
    """One braking step: ``prev`` shortened by ``limit`` along itself, or zero once it is shorter."""
    n = norm3(prev)
    if n <= limit:
        return (0.0, 0.0, 0.0)
    k = 1.0 - limit / n
    return (prev[0] * k, prev[1] * k, prev[2] * k)


def braking_length(step: float, limit: float) -> float:
    """Total length of the steps after a step of length ``step`` while braking with :func:`brake3`.

    The steps are step - limit, step - 2 limit, ... while positive: with m = ceil(step / limit) - 1
    of them, m * step - limit * m (m + 1) / 2.
    """
    if not step > 0.0 or not limit > 0.0:
        return 0.0
    m = math.ceil(step / limit) - 1
    if m <= 0:
        return 0.0
    return m * step - limit * m * (m + 1) / 2.0

