"""The plain vocabulary every law and message shares: six-vectors, axes, intentions, wall zones.

Vectors of six are ordered ``x y z rx ry rz`` (translation in m, rotation in rad about the base
frame's axes), the order of the paper's axes j = 1..6. Defined here, at the ground floor, so that
the laws import nothing above them; common/messages.py builds its messages on them.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable

AXES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
"""Axis names, in the order every six-vector uses."""

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]

ZERO6: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
ONE6: Vec6 = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)


def all_finite(values: Iterable[float]) -> bool:
    """True if every value is finite, in one C-level sum (the per-cycle checks call it often).

    A NaN or an infinity makes the sum NaN or infinite. A sum of finite values that overflows
    (values near 1.8e308, no pose, step or force a cell can have) also reads as not finite: the
    error is always toward refusing. tests/test_vectors.py checks it against the per-value test.
    """
    return math.isfinite(sum(values))


class Intention(enum.IntEnum):
    """Operating intention of one axis (paper section 2.1)."""

    QUIESCENCE = 0
    ACCELERATION = 1
    DECELERATION = 2
    STOPPING = 3


class Zone(enum.IntEnum):
    """Where one axis stands with respect to the virtual walls (paper section 3)."""

    INSIDE = 0  # inside the inner wall: steps pass unchanged (eq. 11)
    BETWEEN = 1  # between inner and outer wall: steps toward the wall attenuated (eq. 12)
    BEYOND = 2  # beyond the outer wall: no step toward the wall
