"""safety_walls' live limits and walls: names, validation, the at-rest rule. Pure, no I/O.

A parameter is one number of the cell spec the supervisor enforces and robot_gw does not check:

- ``limits.speed`` and ``limits.rot_speed`` (the cell spec's ``limits:``, m/s and rad/s);
- ``walls.<axis>.<field>``, axis ``x y z`` (``walls.position[0..2]``, m) or ``rx ry rz``
  (``walls.orientation[0..2]``, rad), field ``lo hi margin h`` (core.walls.WallAxis).

``limits.a_max``, ``limits.rot_a_max`` and ``limits.horizon_cycles`` are not live: robot_gw brakes
along the same ramp and refuses an approval computed with another. A new value is validated exactly
as the cell spec is (msgspec's bounds and WallAxis/WallParams' own checks: lo < hi, margin > 0,
orientation reach <= 90 deg); a refusal names the field (``$.walls.position[0].hi``) and the reason.

A change is accepted only at rest (:class:`RestWatch`, fail-safe: no recent robot state is not
rest), and a wall change only if it leaves the robot's current pose, on the axis it changes, neither
beyond the new outer wall nor further outside the inner walls than it was (:func:`outside`): a robot
inside stays inside.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from typing import Any

import msgspec

from common.cell import Limits
from common.messages import ParamChange, RobotState, Vec6
from core.live_walls import WALL_FIELDS, ParamError, as_number, locate, rooted, walls_with_value
from core.units import NS_PER_S
from core.vectors import AXES, Zone
from core.walls import WallAxis, WallParams, orientation_coordinates, zones
from services.safety_walls.supervisor import SupervisorParams

SERVICE = "safety_walls"
REST_WINDOW_S = 0.5
"""s of robot states, all fresh and all still, before the robot counts as at rest."""
REST_MIN_SAMPLES = 5
"""Heartbeats within the window at least (25 at the default 50 Hz): a slower heartbeat cannot know rest."""
REST_MAX_GAP_S = 0.1
"""s between two looks at most: a heartbeat stalled longer could have missed a motion and its end."""
REST_SPEED_MPS = 0.001
"""m/s: a commanded step (robot_gw's last_step) or the measured motion over the window slower than
this counts as still (1 mm/s; a step of 4 um at 4 ms)."""
REST_ROT_SPEED_RADPS = 0.002
"""rad/s: the same for rotation (0.11 deg/s)."""


def names(sp: SupervisorParams) -> dict[str, float]:
    """Every live parameter and its value now."""
    out = {"limits.speed": float(sp.speed), "limits.rot_speed": float(sp.rot_speed)}
    for i, ax in enumerate((*sp.walls.position, *sp.walls.orientation)):
        for f in WALL_FIELDS:
            out[f"walls.{AXES[i]}.{f}"] = float(getattr(ax, f))
    return out


def with_value(sp: SupervisorParams, name: str, value: object) -> SupervisorParams:
    """The supervisor's parameters with ``name`` set to ``value``, validated like the cell spec (its
    Limits and WallParams, with every bound and check); ParamError, naming the field, otherwise."""
    group, _, field = locate(name)
    v = as_number(name, value)
    if group == "limits":
        limits = Limits(speed=sp.speed, rot_speed=sp.rot_speed, a_max=sp.a_max, rot_a_max=sp.rot_a_max,
                        horizon_cycles=sp.horizon_cycles)
        data: dict[str, Any] = msgspec.to_builtins(limits)
        data[field] = v
        try:
            new = msgspec.convert(data, Limits)
        except msgspec.ValidationError as exc:
            raise ParamError(rooted(str(exc), "$.limits")) from None
        return msgspec.structs.replace(sp, speed=new.speed, rot_speed=new.rot_speed)
    return msgspec.structs.replace(sp, walls=walls_with_value(sp.walls, name, v))


def wall_axis(name: str) -> int | None:
    """The axis (0..5) a wall parameter changes, None for a limit."""
    group, i, _ = locate(name)
    if group == "limits":
        return None
    return i if group == "position" else 3 + i


def _depth(x: float, ax: WallAxis) -> float:
    """How far ``x`` is outside the inner walls ``[lo, hi]`` (0 inside)."""
    return max(0.0, x - ax.hi, ax.lo - x)


def outside(walls: WallParams, pose: Vec6, axis: int | None = None, old: WallParams | None = None) -> str:
    """'' if the walls leave ``pose`` where it may be, else which axes they do not and where.

    On ``axis`` (or all six): never beyond the new outer wall, and never further outside the new inner
    walls than it was outside ``old`` (no old: not outside at all). So a change cannot put a robot
    that was inside between the walls or beyond them, nor push a robot that is between them deeper;
    widening a wall, or one on the other side, stays possible while the robot is between.
    """
    if not all(math.isfinite(v) for v in pose):
        return "the robot's pose is not finite"
    rot = orientation_coordinates((pose[3], pose[4], pose[5]), walls.centre_abc)
    coords = (pose[0], pose[1], pose[2], *rot)
    axes = (*walls.position, *walls.orientation)
    before = (*old.position, *old.orientation) if old is not None else None
    bad = []
    for i, z in enumerate(zones((pose[0], pose[1], pose[2]), rot, walls)):
        if axis not in (None, i) or z is Zone.INSIDE:
            continue
        ax = axes[i]
        was = _depth(coords[i], before[i]) if before is not None else 0.0
        if z is Zone.BEYOND or _depth(coords[i], ax) > was:
            where = f"inner wall [{ax.lo:g}, {ax.hi:g}], margin {ax.margin:g}"
            bad.append(f"{AXES[i]} at {coords[i]:.4f} is {z.name.lower()} ({where})")
    if not bad:
        return ""
    return "the robot's current pose would be outside the new inner walls: " + "; ".join(bad)


def _speeds(step: Vec6, cycle_s: float) -> tuple[float, float]:
    t = math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2) / cycle_s
    r = math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2) / cycle_s
    return t, r


def _angle(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """rad between the orientations of two poses (their A B C), whatever the angles' wrap."""
    return math.sqrt(sum(v * v for v in orientation_coordinates((a[3], a[4], a[5]), (b[3], b[4], b[5]))))


def _still(step: Vec6, cycle_s: float) -> bool:
    if len(step) != 6 or not all(math.isfinite(v) for v in step):
        return False
    t, r = _speeds(step, cycle_s)
    return t <= REST_SPEED_MPS and r <= REST_ROT_SPEED_RADPS


class RestWatch:
    """Whether the robot is known to be at rest: sampled at the heartbeat's rate, never per cycle.

    At rest means: for the last REST_WINDOW_S every sample saw a fresh robot state (not older than
    the supervisor's state_timeout), robot_gw's commanded step in each was still (REST_SPEED_MPS),
    the measured pose and robot_gw's commanded sum moved less than the window at that speed allows,
    and, at the request, the newest state is fresh and still and the last approved step is still.
    Anything missing (no state yet, a gap between looks over REST_MAX_GAP_S, a stale state, a short
    history) is not rest.
    """

    def __init__(self, cycle_s: float, state_timeout_s: float, window_s: float = REST_WINDOW_S) -> None:
        self.cycle_s = cycle_s
        self.state_timeout_ns = round(state_timeout_s * NS_PER_S)
        self.window_ns = round(window_s * NS_PER_S)
        # (now_ns, fresh, pose, commanded, last_step)
        self.samples: deque[tuple[int, bool, Vec6, Vec6, Vec6]] = deque()

    def observe(self, state: RobotState | None, state_age_ns: int, now_ns: int) -> None:
        """One heartbeat's look at the newest robot state (None: none yet) and its age."""
        if state is None:
            self.samples.clear()
            return
        fresh = 0 <= state_age_ns <= self.state_timeout_ns
        self.samples.append((now_ns, fresh, state.pose, state.commanded, state.last_step))
        while len(self.samples) > 2 and self.samples[1][0] <= now_ns - self.window_ns:
            self.samples.popleft()  # keep one sample at or before the window's start

    def why_not(self, state: RobotState | None, state_age_ns: int, now_ns: int,
                last_approved: Vec6) -> str:
        """'' when the robot is known to be at rest now, else why it is not (or not known to be)."""
        if state is None:
            return "no robot state seen yet: the robot is not known to be at rest"
        if not 0 <= state_age_ns <= self.state_timeout_ns:
            return (f"the newest robot state is {state_age_ns / NS_PER_S:.3f} s old (more than "
                    f"{self.state_timeout_ns / NS_PER_S:g} s): the robot is not known to be at rest")
        if not _still(state.last_step, self.cycle_s):
            t, r = _speeds(state.last_step, self.cycle_s)
            return f"the robot is moving ({t:.4f} m/s, {r:.4f} rad/s commanded): change only at rest"
        if not _still(last_approved, self.cycle_s):
            return "the supervisor's last approved step is a motion: change only at rest"
        window = [s for s in self.samples if s[0] >= now_ns - self.window_ns]
        if not self.samples or self.samples[0][0] > now_ns - self.window_ns:
            seen = (now_ns - self.samples[0][0]) / NS_PER_S if self.samples else 0.0
            return (f"robot states watched for {seen:.2f} s only, {self.window_ns / NS_PER_S:g} s at rest "
                    "are needed: try again")
        if len(window) < REST_MIN_SAMPLES:
            return (f"only {len(window)} looks at the robot state within the last "
                    f"{self.window_ns / NS_PER_S:g} s (heartbeat_hz too low): not known to be at rest")
        looks = [s[0] for s in self.samples] + [now_ns]
        gap = max(b - a for a, b in itertools.pairwise(looks))
        if gap > REST_MAX_GAP_S * NS_PER_S:
            return (f"no look at the robot state for {gap / NS_PER_S:.2f} s within the last "
                    f"{self.window_ns / NS_PER_S:g} s (a stalled heartbeat): not known to be at rest")
        if not all(s[1] for s in window):
            return (f"a robot state was stale within the last {self.window_ns / NS_PER_S:g} s: the robot "
                    "is not known to be at rest")
        if not all(_still(s[4], self.cycle_s) for s in window):
            return f"the robot moved within the last {self.window_ns / NS_PER_S:g} s: change only at rest"
        poses = [s[2] for s in window] + [state.pose]
        cms = [s[3] for s in window] + [state.commanded]
        span_s = max(self.window_ns / NS_PER_S, self.cycle_s)
        for what, vecs in (("measured pose", poses), ("commanded sum", cms)):
            if any(len(v) != 6 or not all(math.isfinite(x) for x in v) for v in vecs):
                return f"the robot's {what} is not finite: not known to be at rest"
            d_t = max(math.dist(a[0:3], vecs[0][0:3]) for a in vecs)
            # KUKA A B C wrap at +-pi (C = 180 deg reads as -180 deg): the angle between orientations
            d_r = max(_angle(a, vecs[0]) if what == "measured pose" else math.dist(a[3:6], vecs[0][3:6])
                      for a in vecs)
            if d_t > REST_SPEED_MPS * span_s or d_r > REST_ROT_SPEED_RADPS * span_s:
                return (f"the robot's {what} moved {d_t * 1000:.2f} mm, {d_r:.4f} rad within the last "
                        f"{span_s:g} s: change only at rest")
        return ""


def change(name: str, old: float, new: float, stamp_ns: int, by: str = "") -> ParamChange:
    """The record of one accepted change (no blend: the robot is at rest)."""
    return ParamChange(name=name, old=old, new=new, stamp_ns=stamp_ns, blend_s=0.0, by=by, service=SERVICE)
