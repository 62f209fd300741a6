"""A closed-loop operator arm: the hand is a mass held by a spring-damper arm toward a goal, gripping
the handle through a stiff, damped contact.

Per axis (x_h hand position, x_r the robot's measured position, x_g and v_g the goal trajectory):

    m_h a_h = k_h (x_g - x_h) + b_h (v_g - v_h) - F          (the arm: intrinsic stiffness and damping)
    F       = k_c (x_h - x_r) + b_c (v_h - v_r)               (the grip: the force the sensor measures)

The operator does not command a force: the force comes out of the coupling, so a robot that
answers too briskly and too late (low virtual mass and damping, tracking delay) against a stiff
arm oscillates -- the trembling the paper uses to calibrate its coefficients (Sec. 2.2, Fig. 4).
Between two control samples the robot position is interpolated linearly and the arm is integrated
with semi-implicit Euler on ``substeps`` sub-intervals (the grip is stiff). Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import msgspec
import numpy as np

AXES = 6

# A goal trajectory: time (s) -> (position, velocity) per axis, both arrays of length ``axes``.
Goal = Callable[[float], tuple[np.ndarray, np.ndarray]]


class OperatorParams(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Mechanical parameters of the operator's arm and grip (SI; the same on every axis)."""

    # Effective mass of hand and forearm moving with the handle, kg.
    m_h: float = 2.0
    # Arm stiffness toward the goal, N/m (relaxed ~100-300, braced/co-contracted ~1000-2000).
    k_h: float = 1000.0
    # Arm damping, N s/m.
    b_h: float = 20.0
    # Grip (palm-handle contact) stiffness, N/m.
    k_c: float = 20000.0
    # Grip damping, N s/m.
    b_c: float = 100.0
    # Integration sub-steps per control cycle.
    substeps: int = 8

    def __post_init__(self) -> None:
        for name in ("m_h", "k_c"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        for name in ("k_h", "b_h", "b_c"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be >= 0 and finite, got {value!r}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps!r}")


def still_goal(axes: int = AXES, x0: Sequence[float] | None = None) -> Goal:
    """A goal that stays where it is: the operator just holds the handle."""
    pos = np.zeros(axes) if x0 is None else np.asarray(x0, dtype=float).copy()
    vel = np.zeros(axes)
    return lambda t: (pos, vel)


class OperatorArm:
    """The operator's arm on ``axes`` axes; ``step(t, x_robot)`` returns the grip force at time t."""

    def __init__(
        self,
        goal: Goal,
        params: OperatorParams | None = None,
        ts: float = 0.004,
        axes: int = AXES,
        x0: Sequence[float] | None = None,
    ) -> None:
        if not (ts > 0 and math.isfinite(ts)):
            raise ValueError(f"ts must be a positive finite time, got {ts!r}")
        self.params = params or OperatorParams()
        self.goal = goal
        self.ts = ts
        self.axes = axes
        self._x0 = np.zeros(axes) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        """Hand at rest on the handle, at the initial position, no force."""
        self.t = t0
        self.x_h = self._x0.copy()
        self.v_h = np.zeros(self.axes)
        self._x_r = self._x0.copy()
        self.force = np.zeros(self.axes)
        g_x, g_v = self.goal(t0)
        self._g_x = np.asarray(g_x, dtype=float).copy()
        self._g_v = np.asarray(g_v, dtype=float).copy()

    def step(self, t: float, x_robot: Sequence[float]) -> np.ndarray:
        """Integrate the arm from the last sample to ``t`` with the robot moving linearly to ``x_robot``
        (the goal is sampled at both ends and interpolated linearly in between, like the robot)."""
        x_r1 = np.asarray(x_robot, dtype=float)
        if x_r1.shape != (self.axes,):
            raise ValueError(f"x_robot must have {self.axes} entries, got shape {x_r1.shape}")
        span = t - self.t
        if span < 0:
            raise ValueError(f"time went backwards: {t} after {self.t}")
        if span == 0:
            return self.force.copy()
        p = self.params
        n = p.substeps
        h = span / n
        g_x1, g_v1 = (np.asarray(a, dtype=float) for a in self.goal(t))
        k_c, b_c, k_h, b_h, inv_m = p.k_c, p.b_c, p.k_h, p.b_h, 1.0 / p.m_h
        # plain floats per axis: on 1-6 axes this is several times faster than numpy per sub-step
        for j in range(self.axes):
            xr0, xr1 = float(self._x_r[j]), float(x_r1[j])
            gx0, gx1 = float(self._g_x[j]), float(g_x1[j])
            gv0, gv1 = float(self._g_v[j]), float(g_v1[j])
            v_r = (xr1 - xr0) / span
            x_h, v_h = float(self.x_h[j]), float(self.v_h[j])
            for i in range(1, n + 1):
                w = i / n
                x_r = xr0 + (xr1 - xr0) * w
                x_g = gx0 + (gx1 - gx0) * w
                v_g = gv0 + (gv1 - gv0) * w
                grip = k_c * (x_h - x_r) + b_c * (v_h - v_r)
                v_h += (k_h * (x_g - x_h) + b_h * (v_g - v_h) - grip) * inv_m * h
                x_h += v_h * h
            self.x_h[j], self.v_h[j] = x_h, v_h
            self.force[j] = k_c * (x_h - xr1) + b_c * (v_h - v_r)
        self._x_r, self._g_x, self._g_v, self.t = x_r1.copy(), g_x1.copy(), g_v1.copy(), t
        return self.force.copy()


def min_jerk(s: float) -> tuple[float, float]:
    """Minimum-jerk shape on s in [0, 1]: (position fraction, d/ds); clamped outside."""
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s), 30.0 * s * s * (1.0 - s) ** 2


def drag_goal(
    distance: float = 0.3,
    move_s: float = 2.0,
    start_s: float = 0.5,
    dwell_s: float = 1.0,
    back: bool = True,
    axes: int = 1,
    axis: int = 0,
) -> Goal:
    """A dragging task: after ``start_s`` move ``distance`` m in ``move_s`` s (minimum jerk), dwell
    ``dwell_s`` s and, if ``back``, return the same way. The goal of the operator's arm on ``axis``."""
    if move_s <= 0:
        raise ValueError(f"move_s must be positive, got {move_s!r}")
    t_back = start_s + move_s + dwell_s

    def goal(t: float) -> tuple[np.ndarray, np.ndarray]:
        pos = np.zeros(axes)
        vel = np.zeros(axes)
        p, dp = min_jerk((t - start_s) / move_s)
        if back and t > t_back:
            q, dq = min_jerk((t - t_back) / move_s)
            p, dp = p - q, dp - dq
        pos[axis] = distance * p
        vel[axis] = distance * dp / move_s
        return pos, vel

    return goal


def looped(goal: Goal, period_s: float) -> Goal:
    """``goal`` again and again, every ``period_s`` s (for a task that ends where it began, at rest)."""
    if not (period_s > 0 and math.isfinite(period_s)):
        raise ValueError(f"period_s must be positive and finite, got {period_s!r}")
    return lambda t: goal(t % period_s)


def drag_duration(
    move_s: float = 2.0, start_s: float = 0.5, dwell_s: float = 1.0, back: bool = True, settle_s: float = 1.0
) -> float:
    """Length of a drag_goal task with ``settle_s`` s after the last move, s."""
    return start_s + move_s + dwell_s + (move_s if back else 0.0) + settle_s


class CellArm:
    """The closed-loop operator of the simulated cell (``hrc up --arm-stiffness``): one OperatorArm
    on base x dragging the handle ``distance`` m and back (drag_goal), from wherever the robot is
    at the first call (0.2 m stays inside the cell's x walls, 1.4 m inner edge from a 1.2 m start).
    ``force(t, x)`` takes scenario time (s) and the robot's x (m) each cycle. With ``loop`` the drag
    starts again every ``duration_s`` s, for as long as the cell runs (the continuous scenario)."""

    def __init__(self, k_h: float, ts: float = 0.004, distance: float = 0.2, move_s: float = 2.0,
                 start_s: float = 1.0, dwell_s: float = 1.0, loop: bool = False) -> None:
        self.params = OperatorParams(k_h=k_h)
        self.goal = drag_goal(distance, move_s, start_s, dwell_s, back=True)
        self.duration_s = drag_duration(move_s, start_s, dwell_s, back=True)
        if loop:
            self.goal = looped(self.goal, self.duration_s)
        self.ts = ts
        self._arm: OperatorArm | None = None
        self._x0 = 0.0
        self.last = 0.0

    def force(self, t: float, x_robot: float) -> float:
        """The grip force along base x (N) at scenario time ``t`` with the robot at ``x_robot`` (m)."""
        if self._arm is None:
            self._x0 = x_robot
            self._arm = OperatorArm(self.goal, self.params, ts=self.ts, axes=1)
            self._arm.reset(t)
        x = [x_robot - self._x0]
        # No cycle for a while (RSI was off: the robot stood still): the hand went on against the
        # robot at rest, integrated a cycle at a time (one long step would make the stiff grip blow up).
        while t - self._arm.t > 2 * self.ts:
            self._arm.step(self._arm.t + self.ts, x)
        if t > self._arm.t:
            self.last = float(self._arm.step(t, x)[0])
        return self.last
