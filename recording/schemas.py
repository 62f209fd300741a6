"""JSON Schemas of the recorded channels, for MCAP files that Foxglove opens.

Every cell message type gets a ``jsonschema`` schema generated from its msgspec Struct (so the
schema cannot drift from common/messages.py), with the message encoded as JSON by msgspec. Foxglove
wants a schema whose top level is an object, allows internal ``$ref`` into ``$defs``; msgspec's
output is ``{"$ref": ..., "$defs": ...}``, so the Struct's own definition is lifted to the top.
Two further rewrites keep simple JSON-Schema consumers happy, and are still exact:

- a fixed-length tuple of one element type (``Vec6``) is written ``items`` + ``minItems`` =
  ``maxItems`` rather than ``prefixItems``;
- an enum without ``type`` (IntEnum such as Intention, the tag field) gets its JSON type: enums
  are recorded as their integer values (Intention: 0 quiescence, 1 acceleration, 2 deceleration,
  3 stopping), the tag as its string.

JSON has no NaN or infinity: msgspec writes a non-finite float as ``null``, so such a value shows
up in a recording as ``null`` where the schema says ``number``. The recorder does not hide it.
"""

from __future__ import annotations

import copy
import json
from typing import Any

import msgspec

from common.messages import (
    ApprovedCommand,
    Health,
    MotionCommand,
    ParamChange,
    Reply,
    RobotState,
    SafetyStatus,
    Wrench,
)
from core.identify_report import IdentifyReport
from recording.foxglove_schemas import DRAFT, FOXGLOVE_SCHEMAS, object_schema

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
SCHEMA_PREFIX = "hrc."

MESSAGE_TYPES: tuple[type[msgspec.Struct], ...] = (
    Wrench, RobotState, MotionCommand, ApprovedCommand, SafetyStatus, Health, Reply, ParamChange,
    IdentifyReport,
)
"""Every Struct the recorder can meet on the cell's key space."""


def schema_name(kind: type[msgspec.Struct]) -> str:
    """The MCAP schema name of a message type, e.g. ``hrc.MotionCommand``."""
    return SCHEMA_PREFIX + kind.__name__


def _json_type_of(values: list[Any]) -> str | None:
    if all(isinstance(v, bool) for v in values):
        return "boolean"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "integer"
    if all(isinstance(v, str) for v in values):
        return "string"
    return None


def _normalise(node: Any) -> Any:
    """Rewrite one schema node in place (see the module docstring), recursively."""
    if isinstance(node, list):
        return [_normalise(n) for n in node]
    if not isinstance(node, dict):
        return node
    out = {k: _normalise(v) for k, v in node.items()}
    prefix = out.get("prefixItems")
    if (
        isinstance(prefix, list) and prefix and out.get("items") is False
        and all(p == prefix[0] for p in prefix)
        and out.get("minItems") == out.get("maxItems") == len(prefix)
    ):
        del out["prefixItems"]
        out["items"] = prefix[0]
    if "enum" in out and "type" not in out:
        kind = _json_type_of(list(out["enum"]))
        if kind is not None:
            out["type"] = kind
    return out


def struct_schema(kind: type[msgspec.Struct]) -> dict[str, Any]:
    """The JSON Schema of one Struct with an object at the top level and its $defs beside it."""
    raw = msgspec.json.schema(kind)
    defs = raw.get("$defs", {})
    ref = raw.get("$ref", "")
    name = ref.rsplit("/", 1)[-1]
    if name not in defs:
        raise ValueError(f"msgspec gave no definition for {kind.__name__}")
    top = copy.deepcopy(defs[name])
    if top.get("type") != "object":
        raise ValueError(f"{kind.__name__}: top level is {top.get('type')!r}, not an object")
    top = _normalise(top)
    top["title"] = schema_name(kind)
    others = {k: _normalise(v) for k, v in defs.items() if k != name}
    schema: dict[str, Any] = {"$schema": DRAFT, **top}
    if others:
        schema["$defs"] = others
    return schema


LOG_LEVELS: dict[str, int] = {
    "debug": 1, "info": 2, "warn": 3, "warning": 3, "error": 4, "fatal": 5, "critical": 5,
}
"""foxglove.LogLevel per level word of common.bus.Log (0: unknown)."""

FOXGLOVE_LOG_SCHEMA: dict[str, Any] = object_schema(
    "foxglove.Log", "A log message (Foxglove's well-known Log schema)", {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
            },
            "required": ["sec", "nsec"],
        },
        "level": {
            "type": "integer", "title": "foxglove.LogLevel",
            "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
            "minimum": 0, "maximum": 5,
        },
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    })

LIVELINESS_SCHEMA: dict[str, Any] = object_schema(
    "hrc.Liveliness", "A service's liveliness token appeared (alive) or vanished (gone)", {
        "service": {"type": "string"},
        "alive": {"type": "boolean"},
        "stamp_ns": {"type": "integer", "description": "recorder's time.time_ns() at the change"},
    })

UNDECODABLE_SCHEMA: dict[str, Any] = object_schema(
    "hrc.Undecodable", "A payload that is not a valid message for its key, kept raw", {
        "key": {"type": "string"},
        "error": {"type": "string"},
        "size": {"type": "integer", "minimum": 0},
        "data": {"type": "string", "contentEncoding": "base64"},
    })


def all_schemas() -> dict[str, dict[str, Any]]:
    """Every schema the recorder writes, by MCAP schema name (with the derived Foxglove channels')."""
    out = {schema_name(k): struct_schema(k) for k in MESSAGE_TYPES}
    for extra in (FOXGLOVE_LOG_SCHEMA, LIVELINESS_SCHEMA, UNDECODABLE_SCHEMA):
        out[extra["title"]] = extra
    out.update(FOXGLOVE_SCHEMAS)
    return out


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """The schema as the bytes stored in the MCAP Schema record."""
    return json.dumps(schema, separators=(",", ":"), sort_keys=True).encode()
