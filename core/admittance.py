"""The three admittance models of Shen et al. (2022) and the project's guarded one, six axes, no I/O.

Per axis j the virtual system is f = m dv/dt + b v (eq. 2). Each call to :meth:`AdmittanceModel.step`
takes one raw wrench (base frame, N and N m), applies the deadband, classifies the operating
intention from the previous sample (section 2.1), lets the model's law choose b and m, guards the
mass change with the energy tank (core/tank.py) when enabled, and integrates one period, exactly
(zero-order hold) or with the paper's Euler form (eq. 4-5). docs/CONTROL.md explains every choice.

Pure Python floats on purpose: on 6-vectors, ``math.exp`` in a loop beats numpy's per-call overhead
(bench/bench_core.py, bench/RESULTS.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from core.deadband import deadband
from core.guard import OscillationWatch
from core.params import MODEL_NAMES, AxisParams, ModelParams
from core.tank import dissipated, pay_mass_change
from core.vectors import Intention

N_AXES = 6
MODELS: tuple[str, ...] = MODEL_NAMES
"""The model names make_model accepts, in the paper's order of presentation."""

EXP_ARG_MAX = 50.0
"""Cap on the exponent of Gamma (eq. 9) so that an absurd |a_b| cannot overflow math.exp."""

QUIESCENCE, ACCELERATION, DECELERATION, STOPPING = (int(i) for i in Intention)
_INTENTIONS: tuple[Intention, ...] = tuple(Intention)


class StepOut(NamedTuple):
    """The result of one step, per axis (x y z rx ry rz), SI units."""

    f: tuple[float, ...]  # N (N m): force after the deadband (and the f_zero threshold)
    intention: tuple[Intention, ...]  # section 2.1, from the previous sample and this f
    b: tuple[float, ...]  # N s/m (N m s/rad): damping used in this step
    m: tuple[float, ...]  # kg (kg m^2): mass used in this step (after the tank guard)
    a: tuple[float, ...]  # m/s^2 (rad/s^2): acceleration of this step (see docs/CONTROL.md)
    v: tuple[float, ...]  # m/s (rad/s): velocity at the end of the step
    delta: tuple[float, ...]  # m (rad): displacement increment of this step
    x: tuple[float, ...]  # m (rad): displacement integrated since reset
    tank: tuple[float, ...]  # J: energy left in each axis's tank (0 when the tank is disabled)


class ModelState(NamedTuple):
    """The internal state an AdmittanceModel carries from one step to the next."""

    intention: tuple[Intention, ...]
    b: tuple[float, ...]
    m: tuple[float, ...]
    a: tuple[float, ...]  # a_b for the next step
    v: tuple[float, ...]  # v_b for the next step
    x: tuple[float, ...]
    tank: tuple[float, ...]


def intention_of(v_b: float, a_b: float, f: float, p: AxisParams) -> int:
    """Operating intention (section 2.1) from the previous v_b, a_b and the current force f.

    1. a_b != 0 and a_b v_b >= 0: acceleration; 2. a_b == 0 and v_b == 0: quiescence;
    otherwise 3. f != 0: deceleration; 4. f == 0: stopping. "== 0" means within a_zero, v_zero,
    f_zero; the sign test a_b v_b >= 0 uses the raw values, so leaving rest (v_b == 0) accelerates.
    """
    if a_b > p.a_zero or a_b < -p.a_zero:
        if a_b * v_b >= 0.0:
            return ACCELERATION
    elif -p.v_zero <= v_b <= p.v_zero:
        return QUIESCENCE
    if f > p.f_zero or f < -p.f_zero:
        return DECELERATION
    return STOPPING


def proposed_law(intention: int, a_b: float, p: AxisParams) -> tuple[float, float]:
    """Damping and mass of the proposed model for one axis: (b_v, m_v) of eq. 6 and eq. 8-10.

    Gamma (eq. 9) takes |a_b|, the previous sample's acceleration, as eq. 6 does: a(k) is not known
    before m(k) is chosen.
    """
    abs_a = a_b if a_b >= 0.0 else -a_b
    if intention == ACCELERATION:
        b_v = p.b_d - p.l1 * abs_a  # eq. 6, acceleration
        if b_v < p.b_min:
            b_v = p.b_min
        g_arg = p.beta * (abs_a - p.a_max)
        gamma = math.exp(g_arg if g_arg < EXP_ARG_MAX else EXP_ARG_MAX)  # eq. 9
        return b_v, b_v * p.m_d / p.b_d + gamma * p.gamma_scale  # eq. 8, acceleration
    if intention == DECELERATION:
        b_v = p.b_d + p.l2 * abs_a  # eq. 6, deceleration
        if b_v > p.b_max:
            b_v = p.b_max
        lam = 1.0 - p.alpha * (1.0 - math.exp(-p.phi * (b_v - p.b_d)))  # eq. 10
        return b_v, b_v * p.m_d * lam / p.b_d  # eq. 8, deceleration
    if intention == STOPPING:
        return p.b_d + p.l2 * abs_a, p.m_0  # eq. 6 and eq. 8, stopping (b not capped, as printed)
    return p.b_d, p.m_d  # eq. 6 and eq. 8, quiescence


def reference_law(b_prev: float, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
    """Damping and mass of the reference model (our reading of Wu et al. 2021, docs/CONTROL.md).

    b goes toward ref_b_low while the operator accelerates the motion (v_b a_b > 0), toward
    ref_b_high otherwise, through b(k) = eps b(k-1) + (1 - eps) b_target; m keeps m_d / b_d.
    """
    target = p.ref_b_low if v_b * a_b > 0.0 else p.ref_b_high
    b = p.eps * b_prev + (1.0 - p.eps) * target
    return b, b * p.m_d / p.b_d


class AdmittanceModel:
    """Six independent admittance axes behind one interface; subclasses choose b and m per step."""

    name: str = ""

    def __init__(self, params: ModelParams) -> None:
        self.params = params
        self._axes: tuple[AxisParams, ...] = tuple(params.axes)
        self._ts = params.ts
        self._zoh = params.discretisation == "zoh"
        self._tank_on = params.tank.enabled
        self._tank_max = params.tank.max
        self.nonfinite = 0  # count of non-finite force components, replaced by 0 (hold)
        self.reset()

    def reset(self) -> None:
        """Back to rest: v = a = x = 0, quiescence, b = b_d, m = m_d, tanks at their initial level."""
        ax = self._axes
        self._v = [0.0] * N_AXES
        self._a = [0.0] * N_AXES
        self._x = [0.0] * N_AXES
        self._b = [p.b_d for p in ax]
        self._m = [p.m_d for p in ax]
        self._int = [QUIESCENCE] * N_AXES
        level = self.params.tank.initial if self._tank_on else 0.0
        self._tank = [level] * N_AXES

    @property
    def state(self) -> ModelState:
        """The state carried to the next step (a copy)."""
        return ModelState(
            tuple(_INTENTIONS[i] for i in self._int),
            tuple(self._b),
            tuple(self._m),
            tuple(self._a),
            tuple(self._v),
            tuple(self._x),
            tuple(self._tank),
        )

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        """(b, m) for axis j this step."""
        raise NotImplementedError

    def follow(self, axis: int, v: float) -> None:
        """Set one axis's velocity to what the robot executed (the model follows the robot)."""
        if math.isfinite(v):
            self._v[axis] = v

    def step(self, wrench: Sequence[float]) -> StepOut:
        """One control period: raw wrench (6, base frame, N and N m) in, the new motion state out."""
        if len(wrench) != N_AXES:
            raise ValueError(f"wrench must have {N_AXES} components, got {len(wrench)}")
        ts = self._ts
        zoh = self._zoh
        tank_on = self._tank_on
        vs, as_, xs, bs, ms, ints, tanks = self._v, self._a, self._x, self._b, self._m, self._int, self._tank
        law = self._law
        f_out = [0.0] * N_AXES
        d_out = [0.0] * N_AXES
        for j in range(N_AXES):
            p = self._axes[j]
            fr = wrench[j]
            if fr - fr != 0.0:  # NaN or infinite: hold (count it; the caller should not send it)
                self.nonfinite += 1
                fr = 0.0
            f = deadband(fr, p.deadband)
            if -p.f_zero <= f <= p.f_zero:
                f = 0.0
            v0 = vs[j]
            a0 = as_[j]
            it = intention_of(v0, a0, f, p)
            b, m = law(j, it, v0, a0, p)
            if tank_on:
                m, level = pay_mass_change(tanks[j], ms[j], m, v0)
            if zoh:
                # exact solution of m dv/dt + b v = f over one period with f, b, m held
                e = math.exp(-b * ts / m)
                v_inf = f / b
                v1 = v_inf + (v0 - v_inf) * e
                delta = v_inf * ts + (v0 - v_inf) * (m / b) * (1.0 - e)
                a1 = (v1 - v0) / ts
            else:
                a1 = (f - b * v0) / m  # eq. 5
                v1 = v0 + a1 * ts  # eq. 4
                if f == 0.0 and v1 * v0 < 0.0:  # Euler overshoot (b ts / m > 1): stop, do not reverse
                    # at rest, like quiescence: reporting a = -v0/ts would make the next step read
                    # "acceleration from rest" with a huge |a_b| (a Gamma spike of eq. 9)
                    v1 = 0.0
                    a1 = 0.0
                delta = v1 * ts  # eq. 5: x(k) - x(k-1) = v(k-1) ts + a(k) ts^2 = v(k) ts
            if it == QUIESCENCE and f == 0.0:
                # quiescence is rest (force, velocity and acceleration all zero, section 2.1)
                v1 = 0.0
                a1 = 0.0
                delta = 0.0
            if tank_on:
                level += dissipated(b, v0, v1, ts)
                tanks[j] = level if level < self._tank_max else self._tank_max
            vs[j] = v1
            as_[j] = a1
            xs[j] += delta
            bs[j] = b
            ms[j] = m
            ints[j] = it
            f_out[j] = f
            d_out[j] = delta
        return StepOut(
            tuple(f_out),
            tuple([_INTENTIONS[i] for i in ints]),
            tuple(bs),
            tuple(ms),
            tuple(as_),
            tuple(vs),
            tuple(d_out),
            tuple(xs),
            tuple(tanks),
        )


class FixedModel(AdmittanceModel):
    """Fixed admittance: b = b_d and m = m_d on every axis, whatever the intention."""

    name = "fixed"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        return p.b_d, p.m_d


class ReferenceModel(AdmittanceModel):
    """The reference model: intention-switched, smoothed damping with m / b fixed (reference_law)."""

    name = "reference"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        return reference_law(self._b[j], v_b, a_b, p)


class ProposedModel(AdmittanceModel):
    """The proposed adaptive model: eq. 6 for damping, eq. 8-10 for mass (proposed_law)."""

    name = "proposed"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        return proposed_law(intention, a_b, p)


class GuardedModel(AdmittanceModel):
    """The project's law: the proposed model's gains, smoothed, stiffened against oscillation.

    Per axis: the proposed law's (b, m), m kept within [m_min, m_max] and low-passed (rising always;
    falling only outside acceleration, where eq. 8 keeps the feel m/b = m_d/b_d); then b times the
    severity s of core.guard.OscillationWatch and m times s**mass_exponent, m capped at m_max again;
    the tank (on in every preset of this model) then pays for every mass rise. docs/CONTROL.md,
    "The guarded model".
    """

    name = "guarded"

    def reset(self) -> None:
        """Back to rest; the smoothed law at (b_d, max(m_d, m_min)) and no oscillation seen."""
        super().reset()
        self._m = [max(p.m_d, p.m_min) for p in self._axes]  # at rest too: no mass below m_min
        gp = self.params.guard
        self._mass_exp = gp.mass_exponent
        self._rise = 1.0 if gp.mass_rise_tau == 0.0 else -math.expm1(-self._ts / gp.mass_rise_tau)
        self._fall = 1.0 if gp.mass_fall_tau == 0.0 else -math.expm1(-self._ts / gp.mass_fall_tau)
        self._ms = list(self._m)
        self.watch = tuple(OscillationWatch(gp, self._ts, p.osc_swing, p.a_guard) for p in self._axes)

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        s = self.watch[j].update(v_b, a_b)
        b_t, m_t = proposed_law(intention, a_b, p)
        if intention == STOPPING and m_t > p.m_d:
            m_t = p.m_d  # a release never makes the axis heavier than at rest (m_0 > m_d: it coasts)
        if m_t < p.m_min:
            m_t = p.m_min  # a too light m_d rings on a stiff arm (the robustness test's 25 kg)
        if m_t > p.m_max:
            m_t = p.m_max
        m_s = self._ms[j]
        if m_t > m_s:
            m_s += (m_t - m_s) * self._rise
        elif intention == ACCELERATION:
            m_s = m_t  # eq. 8 keeps m/b = m_d/b_d while accelerating: the proposed law's agility, at once
        else:
            m_s += (m_t - m_s) * self._fall  # Lambda (eq. 10) and the stopping mass: no sudden lightness
        self._ms[j] = m_s
        m = s**self._mass_exp * m_s  # the damping ratio rises with s
        return s * b_t, (m if m < p.m_max else p.m_max)

    @property
    def severity(self) -> tuple[float, ...]:
        """The factor on damping and mass per axis (1: no oscillation lately)."""
        return tuple(w.severity for w in self.watch)


_CLASSES: dict[str, type[AdmittanceModel]] = {
    "fixed": FixedModel,
    "reference": ReferenceModel,
    "proposed": ProposedModel,
    "guarded": GuardedModel,
}
assert tuple(_CLASSES) == MODEL_NAMES, "every name in core.params.MODEL_NAMES needs its class here"


def make_model(params: ModelParams) -> AdmittanceModel:
    """The model params.model names, at rest."""
    return _CLASSES[params.model](params)
