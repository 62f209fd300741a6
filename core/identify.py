"""Payload identification as a procedure: which orientations, how to move between them, when the
force has settled, what a pose's sample is, and the solve (core.payload.identify). Pure: no I/O, no
clock (the robot's cycles are the clock), one call per robot cycle.

The procedure (docs/WALLS-AND-PAYLOAD.md, "Identifying the payload"):

1. plan: from the pose at the first cycle, nine orientations: the start and eight tilts of ``tilt``
   rad about horizontal base axes (x, y and the diagonals, every 45 deg round the vertical), in the
   order that walks round the circle. A tilt whose orientation would leave the inner orientation
   walls is shrunk until all fit; the condition number of the planned set is computed before
   anything moves (from a nominal load; it depends only on the orientations) and a set above
   ``max_condition`` is refused without moving;
2. move to each orientation about one fixed base axis along a ramp: the step (rad per cycle)
   changes by at most ``rot_accel * ts^2`` per cycle, never exceeds ``rot_speed * ts`` and brakes
   on the same ramp to end exactly on the target (:func:`next_step`);
3. settle: hold still until, over ``settle_s``, the measured orientation moved less than
   ``still_rad`` and every force (torque) component's standard deviation is below
   ``settle_force_n`` (``settle_torque_nm``); not within ``settle_timeout_s``: refused;
4. collect: the mean of every wrench sample over ``collect_s`` at the measured orientation is the
   pose's sample (a motion of the robot or a jump of the force during it: back to settle);
5. solve (core.payload.identify, its own condition check), then ramp back to the start orientation.

A pose the robot did not reach to within REACH_RAD (steps lost to late replies or the supervisor's
holds) is approached again from where the robot stopped, up to REACH_ATTEMPTS moves. Fail-safe:
anything unexpected (the robot not reaching a pose, no settling, no wrench samples, a refused solve)
ends the procedure with a reason, braking along the ramp to rest and holding still there; it never
moves on in doubt.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from typing import Annotated, Any

import msgspec
import numpy as np

from core.frames import IDENTITY9, Mat9, abc9, exp9, log9, mul9, mul9_t
from core.identify_report import IdentifyReport, PoseSample
from core.limits import braking_length
from core.payload import (
    MAX_CONDITION,
    STANDARD_GRAVITY,
    IdentifiedPayload,
    PayloadParams,
    identify,
    wrench_of_payload,
)
from core.vectors import Vec3
from core.walls import WallParams

POSES_ROUND = 8
"""Tilted orientations, every 360/POSES_ROUND deg round the vertical (plus the start)."""
BISECTIONS = 48
SHRINK = 0.9  # a tilt that leaves the inner orientation walls is multiplied by this until all fit
MIN_TILT = 0.02  # rad: below this no useful set fits inside the walls
WALL_SLACK = 0.01  # rad inside the inner orientation walls, for the robot's tracking
REACH_RAD = 0.01  # rad: at rest further than this from the pose's orientation: move again from there
REACH_ATTEMPTS = 3  # moves toward one pose before the procedure is refused (the robot does not follow)
MIN_SAMPLES_SHARE = 0.5  # a window needs at least this share of the expected sensor samples
JUMP_SIGMAS = 6.0  # a sample further than this many settle thresholds from the settled mean: not static
NOMINAL = PayloadParams(mass=1.0, com=(0.0, 0.0, 0.1))  # for the planned condition (mass and com cancel)


def _d(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class IdentifySettings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """How the identification moves and when it takes a sample (defaults: docs/WALLS-AND-PAYLOAD.md)."""

    tilt: Annotated[float, _d("Tilt of the eight poses from the start orientation, rad", gt=0, le=1.2)] = 0.25
    rot_speed: Annotated[float, _d("Rotation speed while moving, rad/s (at most the cell's)", gt=0,
                                   le=0.5)] = 0.1
    rot_accel: Annotated[float, _d("Change of the rotation speed, rad/s^2 (at most the cell's)", gt=0,
                                   le=2.0)] = 0.25
    settle_s: Annotated[float, _d("Window over which the force must be steady, s", gt=0, le=10)] = 0.5
    settle_force_n: Annotated[float, _d("Standard deviation of each force component that counts as "
                                        "settled, N", gt=0)] = 1.0
    settle_torque_nm: Annotated[float, _d("The same for the torque, N m", gt=0)] = 0.1
    still_rad: Annotated[float, _d("How far the measured orientation may move in the window, rad",
                                   gt=0)] = 2e-4
    collect_s: Annotated[float, _d("Averaging time of one pose's sample, s", gt=0, le=30)] = 1.0
    settle_timeout_s: Annotated[float, _d("Longest wait for the force to settle at a pose, s", gt=0,
                                          le=120)] = 10.0
    max_condition: Annotated[float, _d("Largest condition number accepted (planned and solved)",
                                       gt=1)] = MAX_CONDITION


class Phase(enum.StrEnum):
    """Where the procedure is."""

    MOVE = "move"
    SETTLE = "settle"
    COLLECT = "collect"
    RETURN = "return"
    STOPPING = "stopping"  # refused mid-way: braking to rest
    DONE = "done"  # identified and back at the start
    REFUSED = "refused"  # at rest, with a reason


def tilts(tilt: float) -> tuple[Vec3, ...]:
    """The start (no tilt) and POSES_ROUND tilts of ``tilt`` rad about horizontal base axes, in walking
    order round the vertical: base-frame rotation vectors applied to the start orientation."""
    out: list[Vec3] = [(0.0, 0.0, 0.0)]
    for k in range(POSES_ROUND):
        phi = 2.0 * math.pi * k / POSES_ROUND
        out.append((tilt * math.cos(phi), tilt * math.sin(phi), 0.0))
    return tuple(out)


def targets(start_abc: Vec3, tilt: float) -> tuple[Mat9, ...]:
    """Orientations (base <- tool, nine floats) of the planned poses from the start's A B C."""
    r0 = abc9(*start_abc)
    return tuple(mul9(exp9(*v), r0) for v in tilts(tilt))


def inside_walls(rot: Mat9, walls: WallParams | None, slack: float = WALL_SLACK) -> bool:
    """Whether an orientation's wall coordinates lie inside the inner orientation walls (by ``slack``)."""
    if walls is None:
        return True
    coords = log9(mul9_t(rot, abc9(*walls.centre_abc)))
    return all(ax.lo + slack <= c <= ax.hi - slack for c, ax in zip(coords, walls.orientation, strict=True))


def fit_tilt(start_abc: Vec3, tilt: float, walls: WallParams | None) -> float:
    """``tilt`` if its poses all lie inside the inner walls, else the largest ``tilt * SHRINK**k`` that
    does; 0 when that would be below MIN_TILT (the planned condition then decides about small tilts)."""
    t = tilt
    while not all(inside_walls(r, walls) for r in targets(start_abc, t)):
        t *= SHRINK
        if t < MIN_TILT:
            return 0.0
    return t


def planned_condition(rotations: Sequence[Mat9], mount: Mat9, gravity: Vec3) -> float:
    """Condition number of the identification problem these tool orientations give (inf: too few)."""
    samples = []
    for r in rotations:
        rs = np.array(mul9(r, mount)).reshape(3, 3)
        f, t = wrench_of_payload(rs, msgspec.structs.replace(NOMINAL, gravity=gravity))
        samples.append((f, t, rs))
    try:
        return identify(samples, gravity, max_condition=math.inf).condition
    except ValueError:
        return math.inf


def next_step(step: float, remaining: float, lim: float, cap: float) -> float:
    """The next step length (>= 0) along a move with ``remaining`` to go: within ``lim`` of ``step``,
    at most ``cap``, and short enough that braking by ``lim`` per cycle from it ends within
    ``remaining``; the largest such. When even the hardest braking overshoots: that braking step."""
    lo = max(0.0, step - lim)
    hi = max(lo, min(cap, step + lim, remaining))

    def fits(s: float) -> bool:
        return s + braking_length(s, lim) <= remaining * (1.0 + 1e-12) + 1e-15

    if fits(hi):
        return hi
    if not fits(lo):
        return lo
    a, b = lo, hi
    for _ in range(BISECTIONS):
        m = 0.5 * (a + b)
        a, b = (m, b) if fits(m) else (a, m)
    return a


def _angle_between(p: Mat9, q: Mat9) -> float:
    x, y, z = log9(mul9_t(p, q))
    return math.sqrt(x * x + y * y + z * z)


class Procedure:
    """The identification, one :meth:`step` per robot cycle; wrench samples through :meth:`observe`."""

    def __init__(self, settings: IdentifySettings, cycle_s: float, mount: Mat9, gravity: Vec3 = (
            0.0, 0.0, -STANDARD_GRAVITY), walls: WallParams | None = None, sensor_rate_hz: float = 1000.0,
                 rot_speed: float = math.inf, rot_a_max: float = math.inf) -> None:
        self.s = settings
        self.ts = ts = cycle_s
        self.mount = mount
        self.gravity = gravity
        self.walls = walls
        speed = min(settings.rot_speed, rot_speed)
        accel = min(settings.rot_accel, rot_a_max)
        self.cap = speed * ts  # rad per cycle
        self.lim = accel * ts * ts  # rad per cycle, change per cycle
        self.settle_cycles = max(1, round(settings.settle_s / ts))
        self.collect_cycles = max(1, round(settings.collect_s / ts))
        self.timeout_cycles = max(1, round(settings.settle_timeout_s / ts))
        self.min_samples = max(1, int(MIN_SAMPLES_SHARE * settings.settle_s * sensor_rate_hz))
        self.min_collect = max(1, int(MIN_SAMPLES_SHARE * settings.collect_s * sensor_rate_hz))
        self.phase = Phase.MOVE
        self.reason = ""
        self.cycles = 0
        self.plan: tuple[Mat9, ...] = ()
        self.tilt = 0.0
        self.planned = math.inf
        self.index = 0  # pose being approached / sampled
        self._attempts = 0  # moves toward it so far
        self.samples: list[PoseSample] = []
        self.result: IdentifyReport | None = None
        self._cmd: Mat9 | None = None  # the commanded orientation (the move's start + every own step)
        self._meas: Mat9 = IDENTITY9  # the newest measured orientation
        self._axis: Vec3 = (0.0, 0.0, 0.0)
        self._remaining = 0.0
        self._step = 0.0  # current step length along the move's axis, rad
        self._phase_cycle = 0
        self._window: deque[tuple[int, tuple[float, ...]]] = deque()
        self._poses: deque[Mat9] = deque(maxlen=self.settle_cycles)
        self._sum = np.zeros(6)
        self._n = 0
        self._collect_rot: Mat9 | None = None
        self._collect_abc: Vec3 = (0.0, 0.0, 0.0)
        self._settled_mean = np.zeros(6)
        self.solved: IdentifiedPayload | None = None

    # -- inputs ---------------------------------------------------------------------------------
    def observe(self, wrench: Sequence[float]) -> None:
        """One valid sensor sample (fx fy fz tx ty tz, sensor frame), as it arrives."""
        if self.phase is Phase.SETTLE:
            self._window.append((self.cycles, tuple(wrench)))
        elif self.phase is Phase.COLLECT:
            w = np.asarray(wrench, dtype=float)
            tol = np.array([self.s.settle_force_n] * 3 + [self.s.settle_torque_nm] * 3) * JUMP_SIGMAS
            if np.any(np.abs(w - self._settled_mean) > tol):
                self._to_settle()  # a jump: not static any more
                return
            self._sum += w
            self._n += 1

    def step(self, abc: Vec3) -> Vec3:
        """One robot cycle at the measured A B C (rad): the base-frame rotation step to command."""
        self.cycles += 1
        meas = self._meas = abc9(*abc)
        if self._cmd is None:
            self._start(abc, meas)
            if self.phase is Phase.REFUSED:
                return (0.0, 0.0, 0.0)
        assert self._cmd is not None
        if self.phase in (Phase.MOVE, Phase.RETURN):
            return self._move()
        if self.phase is Phase.STOPPING:
            return self._brake()
        if self.phase is Phase.SETTLE:
            self._settle(meas)
        elif self.phase is Phase.COLLECT:
            self._collect(meas, abc)
        return (0.0, 0.0, 0.0)

    def abort(self, reason: str) -> None:
        """End the procedure from outside (the shell's own checks): brake to rest, hold, refused."""
        if not self.finished:
            self._refuse(reason)

    @property
    def finished(self) -> bool:
        """At rest with a result (identified or refused)."""
        return self.phase in (Phase.DONE, Phase.REFUSED)

    # -- phases ---------------------------------------------------------------------------------
    def _start(self, abc: Vec3, meas: Mat9) -> None:
        self._cmd = meas
        self.tilt = fit_tilt(abc, self.s.tilt, self.walls)
        if self.tilt <= 0.0:
            self._refuse("no tilt of at least "
                         f"{MIN_TILT} rad keeps the poses inside the inner orientation walls", moving=False)
            return
        self.plan = targets(abc, self.tilt)
        self.planned = planned_condition(self.plan, self.mount, self.gravity)
        if not self.planned <= self.s.max_condition:
            self._refuse(f"the planned poses (tilt {self.tilt:.3f} rad) give condition number "
                         f"{self.planned:.3g}, above the limit {self.s.max_condition:g}: tilt further "
                         "(wider orientation walls) or raise the limit knowingly", moving=False)
            return
        self._begin_move(0)

    def _begin_move(self, index: int) -> None:
        """From rest at the measured orientation (steps the robot lost, to a late reply or a hold,
        are not carried on), toward pose ``index``."""
        self._cmd = self._meas
        self._attempts = self._attempts + 1 if index == self.index else 1
        self.index = index
        target = self.plan[index]
        x, y, z = log9(mul9_t(target, self._cmd))
        angle = math.sqrt(x * x + y * y + z * z)
        self._axis = (x / angle, y / angle, z / angle) if angle > 0.0 else (0.0, 0.0, 0.0)
        self._remaining = angle
        self._step = 0.0
        self._phase_cycle = self.cycles

    def _advance(self, s: float) -> Vec3:
        assert self._cmd is not None
        self._step = s
        self._remaining -= s
        d = (self._axis[0] * s, self._axis[1] * s, self._axis[2] * s)
        self._cmd = mul9(exp9(*d), self._cmd)
        return d

    def _move(self) -> Vec3:
        s = next_step(self._step, self._remaining, self.lim, self.cap)
        if s <= 0.0 and self._step <= 0.0:
            if self.phase is Phase.RETURN:
                self.phase = Phase.DONE
                self.result = self._report(ok=self.solved is not None)
            else:
                self._to_settle()
            return (0.0, 0.0, 0.0)
        return self._advance(s)

    def _brake(self) -> Vec3:
        s = max(0.0, self._step - self.lim)
        if s <= 0.0:
            self._step = 0.0
            self.phase = Phase.REFUSED
            self.result = self._report(ok=False)
            return (0.0, 0.0, 0.0)
        self._remaining = math.inf
        return self._advance(s)

    def _to_settle(self) -> None:
        self.phase = Phase.SETTLE
        self._phase_cycle = self.cycles
        self._window.clear()
        self._poses.clear()

    def _settle(self, meas: Mat9) -> None:
        self._poses.append(meas)
        while self._window and self._window[0][0] <= self.cycles - self.settle_cycles:
            self._window.popleft()
        waited = self.cycles - self._phase_cycle
        if waited > self.timeout_cycles:
            why = "no wrench samples" if not self._window else "the force did not settle"
            where = f"pose {self.index + 1}/{len(self.plan)}"
            self._refuse(f"{where}: {why} within {self.s.settle_timeout_s:g} s "
                         "(someone touching the part, or a swinging load)", moving=False)
            return
        if waited < self.settle_cycles or len(self._window) < self.min_samples:
            return
        if max(_angle_between(p, meas) for p in self._poses) > self.s.still_rad:
            return
        w = np.array([v for _, v in self._window])
        std = w.std(axis=0)
        if np.all(std[:3] <= self.s.settle_force_n) and np.all(std[3:] <= self.s.settle_torque_nm):
            off = _angle_between(meas, self.plan[self.index])
            if off > REACH_RAD:  # steps lost on the way (late replies, holds): again, from here
                if self._attempts >= REACH_ATTEMPTS:
                    where = f"pose {self.index + 1}/{len(self.plan)}"
                    self._refuse(f"{where}: the robot is {off:.3f} rad from it after {self._attempts} moves: "
                                 "the supervisor held or limited the motion",
                                 moving=False)
                    return
                self.phase = Phase.MOVE
                self._begin_move(self.index)
                return
            self.phase = Phase.COLLECT
            self._phase_cycle = self.cycles
            self._settled_mean = w.mean(axis=0)
            self._sum = np.zeros(6)
            self._n = 0
            self._collect_rot = meas
            self._collect_abc = (0.0, 0.0, 0.0)

    def _collect(self, meas: Mat9, abc: Vec3) -> None:
        assert self._collect_rot is not None
        if _angle_between(meas, self._collect_rot) > self.s.still_rad:
            self._to_settle()
            return
        self._collect_abc = abc
        if self.cycles - self._phase_cycle < self.collect_cycles:
            return
        if self._n < self.min_collect:
            self._to_settle()
            return
        mean = self._sum / self._n
        rot = mul9(self._collect_rot, self.mount)
        self.samples.append(PoseSample(abc=(float(abc[0]), float(abc[1]), float(abc[2])),
                                       force=tuple(mean[:3].tolist()), torque=tuple(mean[3:].tolist()),
                                       rotation=rot, n=self._n))
        if self.index + 1 < len(self.plan):
            self.phase = Phase.MOVE
            self._begin_move(self.index + 1)
            return
        self._solve()

    def _solve(self) -> None:
        data = [(s.force, s.torque, np.array(s.rotation).reshape(3, 3)) for s in self.samples]
        try:
            self.solved = identify(data, self.gravity, self.s.max_condition)
        except ValueError as exc:
            self.reason = str(exc)
            self.phase = Phase.REFUSED
            self.result = self._report(ok=False)
            return
        self.phase = Phase.RETURN
        self._begin_move(0)

    def _refuse(self, reason: str, moving: bool = True) -> None:
        self.reason = reason
        if moving and self._step > 0.0:
            self.phase = Phase.STOPPING
            return
        self._step = 0.0
        self.phase = Phase.REFUSED
        self.result = self._report(ok=False)

    def _report(self, ok: bool) -> IdentifyReport:
        planned = None if math.isinf(self.planned) else self.planned
        common: dict[str, Any] = {"reason": self.reason, "planned_condition": planned,
                  "tilt_rad": self.tilt, "poses": len(self.samples), "cycles": self.cycles,
                  "samples": tuple(self.samples)}
        r = self.solved
        if not ok or r is None:
            return IdentifyReport(ok=False, **common)
        p = r.payload
        return IdentifyReport(ok=True, mass_kg=p.mass, com_m=p.com, force_offset_n=p.force_offset,
                              torque_offset_nm=p.torque_offset, condition=r.condition,
                              force_rms_n=r.force_rms, torque_rms_nm=r.torque_rms, **common)
