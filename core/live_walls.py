"""Live wall parameters by name (``walls.x.hi``, ``limits.speed``): the pure part of
``hrc param set safety_walls``, shared by the supervisor (services/safety_walls/params.py) and the
3D scene of the recording and the live view (recording/scene.py), which redraws walls where the
supervisor now enforces them. A value is checked exactly as the cell spec's walls are.
"""

from __future__ import annotations

import math

import msgspec

from core.vectors import AXES
from core.walls import WallParams

LIMITS = ("speed", "rot_speed")
WALL_FIELDS = ("lo", "hi", "margin", "h")


class ParamError(ValueError):
    """A name that is no parameter, or a value the field's bounds refuse (the text says which)."""


def locate(name: str) -> tuple[str, int, str]:
    """('limits', -1, field) or ('position'|'orientation', index, field) for a parameter name."""
    head, _, rest = name.partition(".")
    if head == "limits" and rest in LIMITS:
        return "limits", -1, rest
    axis, _, field = rest.partition(".")
    if head == "walls" and axis in AXES and field in WALL_FIELDS:
        i = AXES.index(axis)
        return ("position", i, field) if i < 3 else ("orientation", i - 3, field)
    raise ParamError(f"{name!r} is not a parameter of the safety_walls; one of: limits.speed, "
                     f"limits.rot_speed, walls.<{'|'.join(AXES)}>.<{'|'.join(WALL_FIELDS)}>")


def as_number(name: str, value: object) -> float:
    """``value`` as a finite float, or ParamError naming the parameter."""
    try:
        v = float(value)  # type: ignore[arg-type]  # any object: float() refuses what is no number
    except (TypeError, ValueError):
        raise ParamError(f"$.{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParamError(f"$.{name}: expected a finite number, got {value!r}")
    return v


def walls_with_value(walls: WallParams, name: str, value: object) -> WallParams:
    """The walls with the wall parameter ``name`` set, checked as the cell spec's walls are; also what
    the recorder's and the live view's 3D scene apply when a change is published."""
    group, i, field = locate(name)
    if group == "limits":
        raise ParamError(f"{name!r} is not a wall parameter")
    v = as_number(name, value)
    data = msgspec.to_builtins(walls)
    data[group][i][field] = v
    try:
        return msgspec.convert(data, WallParams)
    except msgspec.ValidationError as exc:
        raise ParamError(rooted(str(exc), "$.walls")) from None


def rooted(text: str, root: str) -> str:
    """msgspec's message with its path from the cell spec's root (``$.position[0]`` -> ``$.walls...``)."""
    if "`$" in text:
        return text.replace("`$", f"`{root}")
    return f"{root}: {text}"
