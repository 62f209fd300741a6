"""Checks of every force sample, not only the newest: its limits, and whether the sensor is alive.

Two pure rules that the supervisor and the controller each run on every record sensor_gw publishes
(a Wrench message carries all records since the last one):

- :func:`first_over_limit`: a sample whose raw force, or whose external force or torque after
  the load's own wrench is taken off, exceeds a limit. The load's wrench in the sensor frame
  depends on the pose only, and a rotation keeps a vector's length, so the check per sample is a
  subtraction and two norms (the pose is the newest robot state's).
- :class:`Liveness`: a link can be alive while the data is dead (a sensor whose values froze, or
  that repeats one record). A run of valid samples whose six values all stay within ``tolerance``
  of the run's first, or whose ft_sequence does not advance, that has lasted ``frozen_after_s`` (by
  the samples' own read times) and ``min_samples`` samples, is a frozen sensor. A live sensor's
  noise moves some channel by at least one count within a few samples; that is the assumption, and
  ``tolerance`` is the room for a sensor that filters hard.

Floats and tuples only; no clock of its own.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

U32 = 1 << 32
HALF = 1 << 31
Vec3 = tuple[float, float, float]


class Sample(Protocol):
    """What the checks read of one record (common.messages.ForceSample has it)."""

    @property
    def ft_sequence(self) -> int: ...
    @property
    def force(self) -> Vec3: ...
    @property
    def torque(self) -> Vec3: ...
    @property
    def valid(self) -> bool: ...
    @property
    def recv_ns(self) -> int: ...


@dataclass(frozen=True, slots=True)
class ForceLimits:
    """Where a sample is an overload: raw force, and external force and torque (N, N m)."""

    force: float
    torque: float
    raw_force: float = math.inf


def _norm(a: float, b: float, c: float) -> float:
    return math.sqrt(a * a + b * b + c * c)


def first_over_limit(samples: Iterable[Sample], load_force: Vec3, load_torque: Vec3,
                     limits: ForceLimits) -> str:
    """'' if no valid sample is over a limit, else why, for the first that is.

    ``load_force``, ``load_torque``: what the load alone makes the sensor read at this pose
    (core.payload.wrench_of_payload). Invalid samples are not forces (their own rule counts them);
    a non-finite value in a valid sample is over every limit.
    """
    lfx, lfy, lfz = load_force
    ltx, lty, ltz = load_torque
    for s in samples:
        if not s.valid:
            continue
        fx, fy, fz = s.force
        tx, ty, tz = s.torque
        raw = _norm(fx, fy, fz)
        if not raw <= limits.raw_force:  # also NaN
            return f"raw force {raw:.0f} N over {limits.raw_force:.0f} N"
        fn = _norm(fx - lfx, fy - lfy, fz - lfz)
        if not fn <= limits.force:
            return f"external force {fn:.0f} N over {limits.force:.0f} N"
        tn = _norm(tx - ltx, ty - lty, tz - ltz)
        if not tn <= limits.torque:
            return f"external torque {tn:.0f} N m over {limits.torque:.0f} N m"
    return ""


class Liveness:
    """Whether a sensor's data is alive (see the module doc); ``observe`` every sample in order.

    Once frozen, the data counts as alive again only after ``min_samples`` valid samples in a row
    that each moved and advanced: a sensor that updates now and then is not taken for a live one.
    """

    __slots__ = ("_first", "_ft", "_live", "_n", "_prev", "_t0", "events", "frozen", "frozen_after_ns",
                 "min_samples", "reason", "tolerance")

    def __init__(self, frozen_after_s: float, tolerance: float = 0.0, min_samples: int = 8) -> None:
        if not (frozen_after_s > 0 and tolerance >= 0 and min_samples >= 2):
            raise ValueError("need frozen_after_s > 0, tolerance >= 0, min_samples >= 2")
        self.frozen_after_ns = frozen_after_s * 1e9
        self.tolerance = tolerance
        self.min_samples = min_samples
        self.frozen = False
        self.reason = ""
        self.events = 0  # times the data froze
        self._first: tuple[float, ...] | None = None  # the run's first values
        self._prev: tuple[float, ...] | None = None  # the previous sample's values
        self._ft: int | None = None  # the previous sample's ft_sequence
        self._t0 = 0  # the run's first read time
        self._n = 0  # samples in the run
        self._live = 0  # samples in a row that moved and advanced (to leave the frozen state)

    def _close(self, a: tuple[float, ...], b: tuple[float, ...]) -> bool:
        # |x - y| <= tol for every pair, in C (map); a NaN difference is never close
        return len(a) == len(b) and all(map(self.tolerance.__ge__, map(abs, map(operator.sub, a, b))))

    def observe(self, s: Sample) -> bool:
        """Account one sample; True while the data is frozen. Invalid samples are skipped."""
        if not s.valid:
            return self.frozen
        values = (*s.force, *s.torque)
        ft = s.ft_sequence % U32
        prev_ft, self._ft = self._ft, ft
        advanced = prev_ft is None or 0 < (ft - prev_ft) % U32 < HALF
        prev, self._prev = self._prev, values
        moved = advanced and (prev is None or not self._close(values, prev))
        self._live = self._live + 1 if moved else 0
        first = self._first
        if first is not None and (not advanced or self._close(values, first)):
            self._n += 1  # the run goes on
            if (not self.frozen and self._n >= self.min_samples
                    and s.recv_ns - self._t0 >= self.frozen_after_ns):
                self.frozen = True
                self.events += 1
                what = "repeats one record" if not advanced else "values do not change"
                self.reason = (f"sensor data frozen: {what} for {self._n} samples "
                               f"({(s.recv_ns - self._t0) / 1e6:.0f} ms)")
            return self.frozen
        self._first, self._t0, self._n = values, s.recv_ns, 1  # the data moved: a new run
        if self.frozen and self._live >= self.min_samples:
            self.frozen = False
            self.reason = ""
        return self.frozen
