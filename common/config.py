"""Typed YAML configuration: decode into frozen msgspec Structs, refuse a bad file clearly.

Every service's config is a frozen Struct with ``forbid_unknown_fields=True`` and its bounds in
``Annotated[..., Meta(...)]``; :func:`load` turns a file into one, or raises :class:`ConfigError`
naming the file, the path of the bad field (``$.walls.h``) and the reason. SI units throughout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, TypeVar

import msgspec
import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names the file, field and reason."""


def _reject_non_finite(value: object, where: str) -> None:
    """YAML accepts .nan and .inf; a config never may."""
    if (isinstance(value, float) and value != value) or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{where}: not a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _reject_non_finite(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _reject_non_finite(v, f"{where}[{i}]")


def from_mapping(data: object, kind: type[T], source: str = "<config>") -> T:
    """Validate plain data (as YAML gives it) into ``kind``; raises ConfigError with the field path.

    A field ``kind`` once had and no longer has (its ``RETIRED`` ClassVar: name -> what to write
    now) is refused with that migration message, not as a bare unknown field.
    """
    if data is None:
        data = {}
    retired: dict[str, str] = getattr(kind, "RETIRED", {})
    if isinstance(data, dict):
        for key in data:
            if key in retired:
                raise ConfigError(f"{source}: $.{key}: no longer a setting: {retired[key]}")
    try:
        _reject_non_finite(data, "$")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except RecursionError:  # YAML allows an alias inside itself: a: &x [*x]
        raise ConfigError(f"{source}: $: nested too deeply, or an alias that contains itself") from None
    try:
        return msgspec.convert(data, kind, strict=True)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def read_mapping(path: str | Path) -> dict:
    """A YAML file's top-level mapping ({} for an empty file); raises ConfigError if unreadable."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{p}: $: expected a mapping at the top level, got {type(data).__name__}")
    return data or {}


def load(path: str | Path | None, kind: type[T]) -> T:
    """Read a YAML file into ``kind``; no path gives the defaults. Raises ConfigError if bad."""
    if path is None:
        return from_mapping({}, kind, "<defaults>")
    return from_mapping(read_mapping(path), kind, str(path))


def to_yaml(obj: msgspec.Struct) -> str:
    """A config Struct as YAML text (to write a starting file a user can edit)."""
    return yaml.safe_dump(msgspec.to_builtins(obj), sort_keys=False)


Angle3 = tuple[float, float, float]


class SensorMount(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How the F/T sensor sits on the frame the robot reports (RIst): a fixed rotation.

    ``abc`` is KUKA A B C (rad, about z, y, x) of the sensor frame in the RIst frame, so that
    R_base_sensor = R(RIst A B C) @ R(abc). The default: sensor axes aligned with the tool axes.
    """

    abc: Annotated[Angle3, msgspec.Meta(
        description="KUKA A B C (rad, about z, y, x) of the sensor frame in the frame the robot reports")
    ] = (0.0, 0.0, 0.0)
