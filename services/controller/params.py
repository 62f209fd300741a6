"""The controller's live law parameters: names, validation and the bumpless blend. Pure, no I/O.

A parameter is a numeric field of the controller YAML's ``model:`` (core.params.ModelSettings):
``translation.<field>`` (the x y z law; the rotational axes follow, derived at ``grip_radius``)
and ``grip_radius``. A new value is validated exactly as the YAML is (msgspec's bounds and each
Struct's own checks, e.g. b_min <= b_d <= b_max); a refusal names the field and the reason.

Bumpless: the model's state (velocity, acceleration, intention, tanks) is kept, and the six axes'
parameters move from the old to the new values linearly over BLEND_S, so the commanded velocity
stays continuous and its rate of change moves over many cycles instead of in one.
"""

from __future__ import annotations

import math
from typing import Any

import msgspec

from common.messages import ParamChange
from core.params import AxisParams, ModelParams, ModelSettings

BLEND_S = 0.5
"""s over which the parameters move from the old values to the new."""


class ParamError(ValueError):
    """A name that is no parameter, or a value the field's bounds refuse (the text says which)."""


def names(settings: ModelSettings) -> dict[str, float]:
    """Every live parameter and its value now."""
    out = {f"translation.{k}": float(v) for k, v in msgspec.structs.asdict(settings.translation).items()}
    out["grip_radius"] = float(settings.grip_radius)
    return out


def with_value(settings: ModelSettings, name: str, value: float | str) -> ModelSettings:
    """The settings with ``name`` set to ``value``, validated like the YAML; ParamError otherwise."""
    if name not in names(settings):
        raise ParamError(f"{name!r} is not a parameter; one of: {', '.join(names(settings))}")
    try:
        v = float(value)
    except ValueError:
        raise ParamError(f"$.model.{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParamError(f"$.model.{name}: expected a finite number, got {value!r}")
    data: dict[str, Any] = msgspec.to_builtins(settings)
    head, _, field = name.partition(".")
    if field:
        data[head][field] = v
    else:
        data[head] = v
    try:
        return msgspec.convert(data, ModelSettings)
    except msgspec.ValidationError as exc:
        text = str(exc)
        where = text.replace("`$", "`$.model") if "`$" in text else f"$.model.{name}: {text}"
        raise ParamError(where) from None


def settings_of(params: ModelParams) -> ModelSettings:
    """The ModelSettings a ModelParams was derived from (grip_radius from the rotational masses)."""
    t, r = params.axes[0], params.axes[3]
    return ModelSettings(model=params.model, discretisation=params.discretisation, translation=t,
                         grip_radius=math.sqrt(r.m_d / t.m_d), tank=params.tank, guard=params.guard,
                         follow_robot=params.follow_robot)


def blend(old: ModelParams, new: ModelParams, k: float) -> ModelParams:
    """The parameters a share ``k`` (0..1) of the way from ``old`` to ``new`` (numeric axis fields
    linear; every blend of two valid axes is valid: the checks are linear inequalities)."""
    if k >= 1.0:
        return new
    if k <= 0.0:
        return old
    axes = []
    for a, b in zip(old.axes, new.axes, strict=True):
        da, db = msgspec.structs.asdict(a), msgspec.structs.asdict(b)
        axes.append(AxisParams(**{f: da[f] + (db[f] - da[f]) * k for f in da}))
    return msgspec.structs.replace(new, axes=tuple(axes))


def change(name: str, old: float, new: float, stamp_ns: int, by: str = "") -> ParamChange:
    """The record of one accepted change (published on keys.param_change, recorded, listed by hrc up)."""
    return ParamChange(name=name, old=old, new=new, stamp_ns=stamp_ns, blend_s=BLEND_S, by=by)
