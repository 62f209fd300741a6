"""Scripted operator forces: piecewise-linear force profiles as pure functions of time, with named phases.

A profile is a list of steps; each step ramps the force linearly to a target (``ramp`` seconds; 0 is
a sudden change) and then holds it (``hold`` seconds). The step's name is its phase, so metrics and
plots can find and shade "acceleration", "constant", "stopping" and "reversal". ``fig8()`` builds the
paper's simulated force signal (Sec. 4.1, Fig. 8): gradual application, constant dragging, sudden
removal, reverse application. ``push``/``release``/``reverse`` build sequences for cell scenarios;
``tilt_and_twist()`` (a :class:`MultiProfile`) has the operator torque the part about x and z.
The force is right-continuous: at the instant of a sudden change it already has the new value.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Sequence
from typing import Annotated

import msgspec
import numpy as np

AXES = 6

# Phase names the paper's analysis uses (Sec. 4.1); quiescence and final_stop frame them.
QUIESCENCE = "quiescence"
ACCELERATION = "acceleration"
CONSTANT = "constant"
STOPPING = "stopping"
REVERSAL = "reversal"
FINAL_STOP = "final_stop"
FIG8_PHASES: tuple[str, ...] = (ACCELERATION, CONSTANT, STOPPING, REVERSAL)

Seconds = Annotated[float, msgspec.Meta(ge=0.0)]


class Step(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Ramp linearly to ``force`` in ``ramp`` s, then hold it for ``hold`` s; ``name`` is the phase."""

    name: str
    force: float
    ramp: Seconds = 0.0
    hold: Seconds = 0.0


class Profile(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A force profile on one axis (0..5 = x, y, z, rx, ry, rz), starting from zero force at t = 0."""

    steps: tuple[Step, ...]
    axis: Annotated[int, msgspec.Meta(ge=0, le=AXES - 1)] = 0

    def __post_init__(self) -> None:
        for s in self.steps:
            for name in ("force", "ramp", "hold"):
                value = getattr(s, name)
                if not math.isfinite(value):
                    raise ValueError(f"step {s.name!r}: {name} must be finite, got {value!r}")
                if name != "force" and value < 0:
                    raise ValueError(f"step {s.name!r}: {name} must be >= 0, got {value!r}")


def _segments(profile: Profile) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start times, end times, start and end forces of the profile's positive-length linear pieces."""
    t0s, t1s, f0s, f1s = [], [], [], []
    t, f = 0.0, 0.0
    for s in profile.steps:
        if t + s.ramp > t:  # a ramp too short to move t in floating point is no piece
            t0s.append(t)
            t1s.append(t + s.ramp)
            f0s.append(f)
            f1s.append(s.force)
            t += s.ramp
        f = s.force
        if t + s.hold > t:
            t0s.append(t)
            t1s.append(t + s.hold)
            f0s.append(f)
            f1s.append(f)
            t += s.hold
    return np.array(t0s), np.array(t1s), np.array(f0s), np.array(f1s)


class MultiProfile(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Several one-axis profiles on one timeline (the same step names, ramps and holds), applied at
    once: an operator who tilts and twists together. ``steps`` is the timeline, so duration() and
    phases() read it like a Profile's; wrench() sums the parts."""

    parts: tuple[Profile, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("a MultiProfile needs at least one part")
        axes = [p.axis for p in self.parts]
        if len(set(axes)) != len(axes):
            raise ValueError(f"each part must have its own axis, got axes {axes}")
        timeline = [(s.name, s.ramp, s.hold) for s in self.parts[0].steps]
        for p in self.parts[1:]:
            if [(s.name, s.ramp, s.hold) for s in p.steps] != timeline:
                raise ValueError(f"part on axis {p.axis}: its steps need the first part's names and lengths")

    @property
    def steps(self) -> tuple[Step, ...]:
        """The shared timeline (the first part's steps: names, ramps, holds)."""
        return self.parts[0].steps


AnyProfile = Profile | MultiProfile


def duration(profile: AnyProfile) -> float:
    """Total length of the profile, s."""
    return float(sum(s.ramp + s.hold for s in profile.steps))


def force(profile: Profile, t: float | np.ndarray) -> float | np.ndarray:
    """The scripted force at time(s) ``t`` (N or N m); zero before the start, the last value after the end."""
    tt = np.asarray(t, dtype=float)
    t0s, t1s, f0s, f1s = _segments(profile)
    if t0s.size == 0:
        last = profile.steps[-1].force if profile.steps else 0.0
        out = np.where(tt < 0, 0.0, np.full_like(tt, last))
    else:
        i = np.clip(np.searchsorted(t0s, tt, side="right") - 1, 0, t0s.size - 1)
        frac = np.clip((tt - t0s[i]) / (t1s[i] - t0s[i]), 0.0, 1.0)
        out = f0s[i] + frac * (f1s[i] - f0s[i])
        out = np.where(tt < 0, 0.0, out)
        out = np.where(tt >= t1s[-1], profile.steps[-1].force, out)
    return float(out) if np.ndim(out) == 0 else out


def sample(profile: Profile, ts: float, t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The profile sampled every ``ts`` s at t = ts, 2 ts, ... up to ``t_end`` (default: its duration)."""
    if not (ts > 0 and math.isfinite(ts)):
        raise ValueError(f"ts must be a positive finite time, got {ts!r}")
    end = duration(profile) if t_end is None else t_end
    n = math.floor(end / ts + 1e-9)
    t = ts * np.arange(1, n + 1)
    return t, np.asarray(force(profile, t), dtype=float)


@functools.lru_cache(maxsize=64)
def _pieces(profile: Profile) -> tuple[list[float], list[float], list[float], list[float], float]:
    """_segments as plain lists, once per profile, and the force after the end."""
    t0s, t1s, f0s, f1s = (a.tolist() for a in _segments(profile))
    return t0s, t1s, f0s, f1s, profile.steps[-1].force if profile.steps else 0.0


def force_at(profile: Profile, t: float) -> float:
    """force() for one time, in plain floats (the sensor stand-in asks at 1 kHz; numpy's per-call
    cost was most of its CPU); the same value."""
    if t < 0:
        return 0.0
    t0s, t1s, f0s, f1s, last = _pieces(profile)
    if not t0s or t >= t1s[-1]:
        return last
    i = max(0, bisect.bisect_right(t0s, t) - 1)
    frac = min(1.0, max(0.0, (t - t0s[i]) / (t1s[i] - t0s[i])))
    return f0s[i] + frac * (f1s[i] - f0s[i])


def wrench(profile: AnyProfile, t: float) -> list[float]:
    """The scripted force at ``t`` as a six-component wrench (the profile's axes set, the rest zero)."""
    w = [0.0] * AXES
    for part in profile.parts if isinstance(profile, MultiProfile) else (profile,):
        w[part.axis] = force_at(part, t)
    return w


def phases(profile: AnyProfile) -> dict[str, tuple[float, float]]:
    """Named phase intervals [start, end) in s; a name used by several steps spans from first to last."""
    out: dict[str, tuple[float, float]] = {}
    t = 0.0
    for s in profile.steps:
        end = t + s.ramp + s.hold
        if s.name in out:
            out[s.name] = (out[s.name][0], end)
        else:
            out[s.name] = (t, end)
        t = end
    return out


def fig8(
    peak: float = 40.0,
    ramp: float = 1.0,
    hold: float = 4.0,
    pause: float = 6.0,
    reverse: float = 40.0,
    reverse_ramp: float = 0.2,
    reverse_duration: float = 2.0,
    lead: float = 0.5,
    tail: float = 3.0,
    axis: int = 0,
) -> Profile:
    """The paper's Fig. 8 signal: rest, gradual push to ``peak``, constant drag, sudden removal,
    a ``pause`` at zero force, reverse push to ``-reverse`` (``reverse_ramp`` s of its
    ``reverse_duration``), sudden removal, ``tail`` s at zero.

    Defaults (SI, paper preset b_d = 120 N s/m, deadband 10 N): 40 N settles the fixed model at
    (40 - 10)/120 = 0.25 m/s; its m/b = 1.25 s time constant needs about 4 s to fall below 1 cm/s,
    and the reference model (which reaches about 0.58 m/s) about 5.1 s, so the 6 s pause lets
    every model stop before the reversal.
    """
    if reverse_ramp > reverse_duration:
        raise ValueError(
            f"reverse_ramp ({reverse_ramp}) must not exceed reverse_duration ({reverse_duration})"
        )
    return Profile(
        axis=axis,
        steps=(
            Step(name=QUIESCENCE, force=0.0, hold=lead),
            Step(name=ACCELERATION, force=peak, ramp=ramp),
            Step(name=CONSTANT, force=peak, hold=hold),
            Step(name=STOPPING, force=0.0, hold=pause),
            Step(name=REVERSAL, force=-reverse, ramp=reverse_ramp, hold=reverse_duration - reverse_ramp),
            Step(name=FINAL_STOP, force=0.0, hold=tail),
        ),
    )


def push(force_n: float, ramp: float = 0.5, hold: float = 2.0, name: str = ACCELERATION) -> list[Step]:
    """A push: ramp to ``force_n`` and hold it (one step named ``name``)."""
    return [Step(name=name, force=force_n, ramp=ramp, hold=hold)]


def release(hold: float = 2.0, ramp: float = 0.0, name: str = STOPPING) -> list[Step]:
    """Let go: the force drops to zero (suddenly by default) and stays there for ``hold`` s."""
    return [Step(name=name, force=0.0, ramp=ramp, hold=hold)]


def reverse(force_n: float, ramp: float = 0.2, hold: float = 1.5, name: str = REVERSAL) -> list[Step]:
    """A push the other way: ramp to ``-|force_n|`` and hold it."""
    return [Step(name=name, force=-abs(force_n), ramp=ramp, hold=hold)]


def sequence(*parts: Sequence[Step], lead: float = 0.5, axis: int = 0) -> Profile:
    """Join push/release/reverse parts into one profile, after ``lead`` s of quiescence."""
    steps: list[Step] = [Step(name=QUIESCENCE, force=0.0, hold=lead)]
    for part in parts:
        steps.extend(part)
    return Profile(steps=tuple(steps), axis=axis)


RX, RZ = 3, 5  # wrench axes of the torques about base x and base z
TILT_TORQUE_NM = 15.0  # N m: 30 N at a 0.5 m grip, three times the cell's 5 N m deadband
BRAKE_TORQUE_NM = 12.0  # N m: the counter-torque that slows the part before letting go


def tilt_and_twist(torque: float = TILT_TORQUE_NM, brake: float = BRAKE_TORQUE_NM, push_s: float = 1.0,
                   brake_s: float = 0.5, settle_s: float = 4.0, lead: float = 1.0) -> MultiProfile:
    """The operator tilts the part about base x, lets go, twists it about base z, lets go, then
    turns it back about both axes at once and lets go. Each move is a torque ramped up (0.3 s)
    and held ``push_s`` s, a counter-torque (0.2 s ramp, ``brake_s`` s) that slows the part as a
    hand does, and a sudden release with ``settle_s`` s to watch it rest. With the cell's proposed
    model each move turns the part by about 12 deg (docs/WALLS-AND-PAYLOAD.md)."""
    moves = (  # name, torque about x, torque about z, in units of ``torque``/``brake``
        ("tilt", 1.0, 0.0, "release after tilt"),
        ("twist", 0.0, 1.0, "release after twist"),
        ("tilt and twist back", -1.0, -1.0, "release after turning back"),
    )
    plan: list[tuple[str, float, float, float, float]] = [(QUIESCENCE, 0.0, 0.0, 0.0, lead)]
    for name, kx, kz, rest in moves:
        plan.append((name, kx * torque, kz * torque, 0.3, push_s))
        plan.append((f"brake ({name})", -kx * brake, -kz * brake, 0.2, brake_s))
        plan.append((rest, 0.0, 0.0, 0.0, settle_s))

    def part(axis: int, column: int) -> Profile:
        steps = tuple(Step(name=row[0], force=row[column], ramp=row[3], hold=row[4]) for row in plan)
        return Profile(steps=steps, axis=axis)

    return MultiProfile(parts=(part(RX, 1), part(RZ, 2)))
