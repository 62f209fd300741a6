"""JSON Schemas of the two Foxglove well-known types the recording derives: FrameTransforms and
SceneUpdate (Foxglove's own field names; times and durations as ``{sec, nsec}``, enums as integers,
bytes as base64), so that the 3D panel shows the cell. tests/test_foxglove_scene.py builds every
message written against these from foxglove-sdk's typed classes, which refuse an unknown field.
"""

from __future__ import annotations

from typing import Any

DRAFT = "https://json-schema.org/draft/2020-12/schema"
NUMBER = {"type": "number"}
STRING = {"type": "string"}
BOOLEAN = {"type": "boolean"}


def _obj(title: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "title": title, "properties": props, "required": list(props)}


def _ref(name: str) -> dict[str, str]:
    return {"$ref": f"#/$defs/{name}"}


def _list(name: str) -> dict[str, Any]:
    return {"type": "array", "items": _ref(name)}


_TIME = {"sec": {"type": "integer", "minimum": 0},
         "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}
_XYZ = {"x": NUMBER, "y": NUMBER, "z": NUMBER}
_PRIMITIVE_BASE = {"pose": _ref("Pose")}

DEFS: dict[str, dict[str, Any]] = {
    "Time": _obj("time", _TIME),
    "Duration": _obj("duration", {"sec": {"type": "integer"}, "nsec": _TIME["nsec"]}),
    "Vector3": _obj("foxglove.Vector3", _XYZ),
    "Point3": _obj("foxglove.Point3", _XYZ),
    "Quaternion": _obj("foxglove.Quaternion", {**_XYZ, "w": NUMBER}),
    "Pose": _obj("foxglove.Pose", {"position": _ref("Vector3"), "orientation": _ref("Quaternion")}),
    "Color": _obj("foxglove.Color", {"r": NUMBER, "g": NUMBER, "b": NUMBER, "a": NUMBER}),
    "KeyValuePair": _obj("foxglove.KeyValuePair", {"key": STRING, "value": STRING}),
    "FrameTransform": _obj("foxglove.FrameTransform", {
        "timestamp": _ref("Time"), "parent_frame_id": STRING, "child_frame_id": STRING,
        "translation": _ref("Vector3"), "rotation": _ref("Quaternion")}),
    "ArrowPrimitive": _obj("foxglove.ArrowPrimitive", {
        **_PRIMITIVE_BASE, "shaft_length": NUMBER, "shaft_diameter": NUMBER, "head_length": NUMBER,
        "head_diameter": NUMBER, "color": _ref("Color")}),
    "CubePrimitive": _obj("foxglove.CubePrimitive", {
        **_PRIMITIVE_BASE, "size": _ref("Vector3"), "color": _ref("Color")}),
    "SpherePrimitive": _obj("foxglove.SpherePrimitive", {
        **_PRIMITIVE_BASE, "size": _ref("Vector3"), "color": _ref("Color")}),
    "CylinderPrimitive": _obj("foxglove.CylinderPrimitive", {
        **_PRIMITIVE_BASE, "size": _ref("Vector3"), "bottom_scale": NUMBER, "top_scale": NUMBER,
        "color": _ref("Color")}),
    "LinePrimitive": _obj("foxglove.LinePrimitive", {
        "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                 "minimum": 0, "maximum": 2},
        **_PRIMITIVE_BASE, "thickness": NUMBER, "scale_invariant": BOOLEAN, "points": _list("Point3"),
        "color": _ref("Color"), "colors": _list("Color"),
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}}),
    "TriangleListPrimitive": _obj("foxglove.TriangleListPrimitive", {
        **_PRIMITIVE_BASE, "points": _list("Point3"), "color": _ref("Color"), "colors": _list("Color"),
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}}),
    "TextPrimitive": _obj("foxglove.TextPrimitive", {
        **_PRIMITIVE_BASE, "billboard": BOOLEAN, "font_size": NUMBER, "scale_invariant": BOOLEAN,
        "color": _ref("Color"), "text": STRING}),
    "ModelPrimitive": _obj("foxglove.ModelPrimitive", {
        **_PRIMITIVE_BASE, "scale": _ref("Vector3"), "color": _ref("Color"), "override_color": BOOLEAN,
        "url": STRING, "media_type": STRING, "data": {"type": "string", "contentEncoding": "base64"}}),
    "SceneEntityDeletion": _obj("foxglove.SceneEntityDeletion", {
        "timestamp": _ref("Time"),
        "type": {"type": "integer", "description": "0 MATCHING_ID, 1 ALL", "minimum": 0, "maximum": 1},
        "id": STRING}),
    "SceneEntity": _obj("foxglove.SceneEntity", {
        "timestamp": _ref("Time"), "frame_id": STRING, "id": STRING, "lifetime": _ref("Duration"),
        "frame_locked": BOOLEAN, "metadata": _list("KeyValuePair"), "arrows": _list("ArrowPrimitive"),
        "cubes": _list("CubePrimitive"), "spheres": _list("SpherePrimitive"),
        "cylinders": _list("CylinderPrimitive"), "lines": _list("LinePrimitive"),
        "triangles": _list("TriangleListPrimitive"), "texts": _list("TextPrimitive"),
        "models": _list("ModelPrimitive")}),
}


def object_schema(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    """A channel's top-level JSON Schema: an object of these properties, every one required."""
    return {"$schema": DRAFT, **_obj(title, props), "description": description}


def _top(title: str, description: str, props: dict[str, Any], used: list[str]) -> dict[str, Any]:
    return {**object_schema(title, description, props), "$defs": {k: DEFS[k] for k in used}}


FRAME_TRANSFORMS_SCHEMA = _top(
    "foxglove.FrameTransforms", "Transforms between coordinate frames (Foxglove's well-known schema)",
    {"transforms": _list("FrameTransform")}, ["Time", "Vector3", "Quaternion", "FrameTransform"])

SCENE_UPDATE_SCHEMA = _top(
    "foxglove.SceneUpdate", "Entities of a 3D scene to add, replace or delete (Foxglove's well-known schema)",
    {"deletions": _list("SceneEntityDeletion"), "entities": _list("SceneEntity")}, list(DEFS))

FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    s["title"]: s for s in (FRAME_TRANSFORMS_SCHEMA, SCENE_UPDATE_SCHEMA)
}
"""The derived channels' schemas, by MCAP schema name."""
