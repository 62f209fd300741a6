"""Parameters of the admittance models (Shen et al. 2022), validated, in SI units.

One :class:`AxisParams` per axis (x y z rx ry rz), a :class:`TankParams` for the passivity guard
and a :class:`ModelParams` that names the model and the discretisation. Every Struct is frozen and
refuses unknown fields; bounds live in the types so that ``common.config.load`` refuses a bad YAML
file with the path of the bad field. Rotational axes use the same fields in rotational units
(kg -> kg m^2, N -> N m, m -> rad). The presets and every assumption behind them are explained in
docs/CONTROL.md.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

import msgspec

KG_PER_PAPER_MASS = 1000.0
"""The paper's mass unit: Table 1 reads as N, mm/s, so m in N s^2/mm = 1000 kg (docs/CONTROL.md)."""
NSM_PER_PAPER_DAMPING = 1000.0
"""The paper's damping unit: N s/mm = 1000 N s/m."""

GRIP_RADIUS_M = 0.5
"""Lever arm (m) at which the cell preset maps the translational laws onto the rotational axes."""

ModelName = Literal["fixed", "reference", "proposed", "guarded"]
"""Every admittance law, in the order of presentation: the paper's three, then the project's own.
The one list: configs, ``hrc up --model``, the controller's ``--model`` and the experiments use it."""
MODEL_NAMES: tuple[str, ...] = get_args(ModelName)

Positive = Annotated[float, msgspec.Meta(gt=0)]
NonNegative = Annotated[float, msgspec.Meta(ge=0)]


def _d(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class AxisParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Admittance parameters of one axis; defaults are the paper's X axis in SI with a 10 N deadband."""

    m_d: Annotated[Positive, _d("kg (kg m^2): initial virtual mass, quiescence (eq. 8)")] = 150.0
    b_d: Annotated[Positive, _d("N s/m (N m s/rad): initial virtual damping, quiescence (eq. 6)")] = 120.0
    b_min: Annotated[Positive, _d("N s/m: b'_min, lowest damping of the acceleration law (eq. 6)")] = 50.0
    b_max: Annotated[Positive, _d("N s/m: b'_max, highest damping of the deceleration law (eq. 6)")] = 180.0
    l1: Annotated[NonNegative, _d("N s/m per m/s^2: lambda_1, damping drop per unit |a_b| (eq. 6-7)")] = 40.0
    l2: Annotated[NonNegative, _d("N s/m per m/s^2: lambda_2, damping rise per unit |a_b| (eq. 6-7)")] = 10.0
    alpha: Annotated[float, _d("1: depth of the OB-line mass drop (eq. 10)", ge=0, lt=1)] = 0.7
    phi: Annotated[NonNegative, _d("1/(N s/m): convergence rate of Lambda in b_v - b_d (eq. 10)")] = 0.2
    m_0: Annotated[Positive, _d("kg: virtual mass in the stopping state (eq. 8)")] = 100.0
    beta: Annotated[NonNegative, _d("s^2/m: steepness of Gamma in |a_b| (eq. 9)")] = 8.0
    gamma_scale: Annotated[NonNegative, _d("kg: the mass unit that Gamma of eq. 9 is expressed in")] = 1000.0
    abs_a_max: Annotated[Positive, _d(
        "m/s^2: |a|_max of eq. 7 and 9 (chosen from lambda_1, docs/CONTROL.md); not the cell's "
        "ramp limit, which is limits.a_max in cell.yaml")] = 1.75
    eps: Annotated[float, _d("1: reference-model smoothing per cycle", ge=0, lt=1)] = 0.99
    ref_b_low: Annotated[Positive, _d("N s/m: reference-model damping target while v*a > 0")] = 50.0
    ref_b_high: Annotated[Positive, _d("N s/m: reference-model damping target otherwise")] = 180.0
    v_zero: Annotated[NonNegative, _d("m/s: |v_b| <= v_zero counts as zero velocity (section 2.1)")] = 1e-4
    a_zero: Annotated[NonNegative, _d(
        "m/s^2: |a_b| <= a_zero counts as zero acceleration (section 2.1)")] = 1e-4
    f_zero: Annotated[NonNegative, _d("N: |f| <= f_zero (after the deadband) counts as no force")] = 0.0
    deadband: Annotated[NonNegative, _d(
        "N (N m): half-width of the force deadband, +-10 N in the paper")] = 10.0
    m_max: Annotated[Positive, _d(
        "kg (kg m^2): guarded model's bound on the virtual mass (docs/CONTROL.md)")] = 450.0
    m_min: Annotated[NonNegative, _d(
        "kg (kg m^2): guarded model: lightest virtual mass it renders (a wrongly light m_d)")] = 30.0
    osc_swing: Annotated[Positive, _d(
        "m/s (rad/s): guarded model: a velocity reversal counts past this swing")] = 0.004
    a_guard: Annotated[Positive, _d(
        "m/s^2 (rad/s^2): guarded model: commanded |a| past this is the loop")] = 0.25

    def __post_init__(self) -> None:
        if not self.b_min <= self.b_d <= self.b_max:
            raise ValueError(f"need b_min <= b_d <= b_max, got {self.b_min}, {self.b_d}, {self.b_max}")
        if self.ref_b_low > self.ref_b_high:
            raise ValueError(f"need ref_b_low <= ref_b_high, got {self.ref_b_low} > {self.ref_b_high}")


class TankParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Energy tank per axis (the passivity guard, beyond the paper): see core/tank.py."""

    enabled: Annotated[bool, _d(
        "False: no guard, parameters change exactly as the laws say (the paper)")] = True
    initial: Annotated[NonNegative, _d("J: energy in each axis's tank after reset")] = 0.5
    max: Annotated[NonNegative, _d("J: capacity; dissipated energy beyond it is not stored")] = 2.0

    def __post_init__(self) -> None:
        if self.initial > self.max:
            raise ValueError(f"need initial <= max, got {self.initial} > {self.max}")


class GuardParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The guarded model's oscillation detector and response (core/guard.py, docs/CONTROL.md)."""

    evidence_tau: Annotated[float, _d("s: memory of velocity reversals", gt=0, le=10)] = 1.0
    evidence_on: Annotated[float, _d("reversals (decayed sum) that mean oscillation", gt=0)] = 1.2
    rise_tau: Annotated[float, _d("s: e-folding time of the severity rise", gt=0, le=10)] = 0.1
    s_max: Annotated[float, _d("1: highest factor on damping and mass", ge=1, le=20)] = 4.0
    hold: Annotated[float, _d("s: severity held after the last detection", ge=0, le=60)] = 2.0
    relax_tau: Annotated[float, _d("s: then it relaxes toward 1 this fast", gt=0, le=60)] = 2.0
    mass_rise_tau: Annotated[float, _d("s: the law's mass target, rising", ge=0, le=10)] = 1.0
    mass_fall_tau: Annotated[float, _d("s: the law's mass target, falling", ge=0, le=10)] = 0.5
    mass_exponent: Annotated[float, _d(
        "1: while oscillating the mass rises by s**mass_exponent, the damping by s", ge=0, le=1)] = 0.75


def rotational(p: AxisParams, r: float = GRIP_RADIUS_M, deadband: float | None = None) -> AxisParams:
    """The translational parameters seen as torque about an axis at lever arm ``r`` (docs/CONTROL.md).

    A force F at r is a torque F r and a tip speed v is a rate v / r; keeping the feel at the grip
    scales masses and dampings by r^2, accelerations by 1/r, lambda by r^3, beta by r, phi by 1/r^2.
    """
    r2 = r * r
    return AxisParams(
        m_d=p.m_d * r2,
        b_d=p.b_d * r2,
        b_min=p.b_min * r2,
        b_max=p.b_max * r2,
        l1=p.l1 * r2 * r,
        l2=p.l2 * r2 * r,
        alpha=p.alpha,
        phi=p.phi / r2,
        m_0=p.m_0 * r2,
        beta=p.beta * r,
        gamma_scale=p.gamma_scale * r2,
        abs_a_max=p.abs_a_max / r,
        eps=p.eps,
        ref_b_low=p.ref_b_low * r2,
        ref_b_high=p.ref_b_high * r2,
        v_zero=p.v_zero / r,
        a_zero=p.a_zero / r,
        f_zero=p.f_zero * r,
        deadband=p.deadband * r if deadband is None else deadband,
        m_max=p.m_max * r2,
        m_min=p.m_min * r2,
        osc_swing=p.osc_swing / r,
        a_guard=p.a_guard / r,
    )


PAPER_AXIS = AxisParams()
"""Table 1 (X axis) in SI; the paper's hardware deadband of 10 N (docs/CONTROL.md)."""
CELL_ROT_AXIS = rotational(PAPER_AXIS)
"""Rotational axes of the cell: the X-axis law at a 0.5 m grip radius (5 N m deadband)."""

Axes6 = tuple[AxisParams, AxisParams, AxisParams, AxisParams, AxisParams, AxisParams]

_CELL_AXES: Axes6 = (PAPER_AXIS, PAPER_AXIS, PAPER_AXIS, CELL_ROT_AXIS, CELL_ROT_AXIS, CELL_ROT_AXIS)


class ModelParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Which admittance model, how it is discretised, and the parameters of its six axes."""

    model: ModelName = "proposed"  # the law (docs/CONTROL.md)
    discretisation: Literal["zoh", "euler"] = "zoh"  # exact zero-order hold, or the paper's eq. 4-5
    cycle_s: Annotated[float, msgspec.Meta(gt=0, le=0.1)] = 0.004  # s: the control period T_s (RSI IPO_FAST)
    axes: Axes6 = _CELL_AXES  # one per axis, order x y z rx ry rz
    tank: TankParams = TankParams()  # passivity guard, per axis
    guard: GuardParams = GuardParams()  # oscillation detector and response (guarded model only)
    # The model follows the robot: when a cap, brake or hold changed what was executed, the velocity
    # is set to it (services/controller/pipeline.py). False: the paper's open scheme.
    follow_robot: bool = True

    def __post_init__(self) -> None:
        if self.model == "guarded":  # m_max bounds the guarded law only; it must admit rest and stop
            for j, p in enumerate(self.axes):
                if p.m_max < p.m_d or p.m_max < p.m_0:
                    got = f"{p.m_max}, {p.m_d}, {p.m_0}"
                    raise ValueError(f"guarded model: need m_max >= m_d and m_0 on axis {j}, got {got}")
                if p.m_min > p.m_max:
                    got = f"{p.m_min}, {p.m_max}"
                    raise ValueError(f"guarded model: need m_min <= m_max on axis {j}, got {got}")


class ModelSettings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """What a person sets for the controller's model (controller.yaml ``model:``); :meth:`params`
    derives the rest: the rotational axes are the translational law seen at ``grip_radius``
    (:func:`rotational`), so editing b_d changes them too. The cycle comes from the cell spec."""

    model: Annotated[ModelName, _d("The law: fixed, reference, proposed or guarded (docs/CONTROL.md)")] = \
        "proposed"
    discretisation: Annotated[Literal["zoh", "euler"], _d(
        "zoh: exact zero-order hold; euler: the paper's eq. 4-5")] = "zoh"
    translation: Annotated[AxisParams, _d(
        "The law of the x, y and z axes (SI; defaults: Table 1 with a 10 N deadband)")] = PAPER_AXIS
    grip_radius: Annotated[float, _d(
        "m: lever arm at which the rotational axes rx ry rz take the translational law (derived, "
        "core.params.rotational: masses and dampings x r^2, accelerations / r, deadband x r)",
        gt=0, le=5.0)] = GRIP_RADIUS_M
    tank: Annotated[TankParams, _d("Passivity guard, per axis (core/tank.py)")] = TankParams()
    guard: Annotated[GuardParams, _d("Oscillation detector and response (guarded model only)")] = \
        GuardParams()
    follow_robot: Annotated[bool, _d(
        "The model follows the robot: when a cap, brake or hold changed what was executed, its velocity "
        "is set to it (services/controller/pipeline.py). False: the paper's open scheme")] = True

    def rotation(self) -> AxisParams:
        """The rotational axes' parameters, derived from the translational ones."""
        return rotational(self.translation, self.grip_radius)

    def params(self, cycle_s: float) -> ModelParams:
        """The model's full parameters at cycle ``cycle_s``: three translational axes, three derived."""
        t, r = self.translation, self.rotation()
        return ModelParams(model=self.model, discretisation=self.discretisation, cycle_s=cycle_s,
                           axes=(t, t, t, r, r, r), tank=self.tank, guard=self.guard,
                           follow_robot=self.follow_robot)


def _check_model(model: str) -> None:
    if model not in MODEL_NAMES:
        raise ValueError(f"unknown model {model!r}, expected one of {MODEL_NAMES}")


def paper_preset(model: str = "proposed", discretisation: str = "euler") -> ModelParams:
    """Table 1 in SI on all six axes, the paper's Euler form, no tank: to reproduce the paper.

    Euler is the default here because it is what the paper prints (eq. 4-5); pass "zoh" to compare.
    The paper gives only the X axis; all six axes get it, as numbers (not physically scaled).
    The guarded model keeps its tank (the cell's), which is part of that law.
    """
    _check_model(model)
    return ModelParams(
        model=model,  # type: ignore[arg-type]  # a Literal checked at run time by _check_model above
        discretisation=discretisation,  # type: ignore[arg-type]  # a Literal checked at run time by _check_model above
        cycle_s=0.004,
        axes=(PAPER_AXIS,) * 6,
        tank=TankParams() if model == "guarded" else TankParams(enabled=False, initial=0.0, max=0.0),
        follow_robot=False,
    )


def unstable_preset(model: str = "proposed", discretisation: str = "euler") -> ModelParams:
    """The paper's robustness test: m_d = 0.025, b_d = 0.05 (paper units), i.e. 25 kg, 50 N s/m."""
    base = paper_preset(model, discretisation)
    axis = msgspec.structs.replace(
        PAPER_AXIS, m_d=0.025 * KG_PER_PAPER_MASS, b_d=0.05 * NSM_PER_PAPER_DAMPING
    )
    return msgspec.structs.replace(base, axes=(axis,) * 6)


def cell_preset(model: str = "proposed") -> ModelParams:
    """The cell's defaults: ZOH, tank on, +-10 N / +-5 N m deadband, rotational axes at 0.5 m."""
    _check_model(model)
    return ModelParams(model=model)  # type: ignore[arg-type]  # a Literal checked at run time by _check_model above
