"""Foxglove's well-known types derived from the cell's messages: the KUKA A B C quaternion against
rotations computed independently, the frame chain, the walls, payload and arrows, each message valid
against its JSON Schema and accepted by foxglove-sdk's own typed classes (which refuse unknown
fields), and the raw messages recorded unchanged beside them.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any

import foxglove.messages as fm
import jsonschema
import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.messages import Keys, MotionCommand, ParamChange, RobotState, SafetyStatus, Wrench, Zone, encode
from core.frames import abc_to_matrix
from recording import RecordingWriter, scene
from recording.foxglove_schemas import DEFS, FOXGLOVE_SCHEMAS
from services.recorder.config import RecorderConfig
from tests.conftest import REPO
from tests.recorder_util import assert_valid_mcap

KEYS = Keys("fcell")
SUPERVISOR_CONFIG = REPO / "deploy" / "config" / "cell.yaml"  # the cell spec: walls, payload, mount
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)


def matrix_of_quaternion(q: tuple[float, float, float, float]) -> np.ndarray:
    """The textbook rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def same_rotation(q: tuple[float, ...], expected: tuple[float, ...]) -> bool:
    """q and -q are the same rotation."""
    return bool(np.allclose(q, expected, atol=1e-12) or np.allclose(q, [-v for v in expected], atol=1e-12))


def test_quaternion_of_known_rotations() -> None:
    h = math.sqrt(0.5)
    assert same_rotation(scene.quaternion_from_abc(math.pi / 2, 0, 0), (0, 0, h, h))  # A: about z
    assert same_rotation(scene.quaternion_from_abc(0, math.pi / 2, 0), (0, h, 0, h))  # B: about y
    assert same_rotation(scene.quaternion_from_abc(0, 0, math.pi), (1, 0, 0, 0))  # C: about x
    # Rz(90) Ry(90): (cos45 + k sin45)(cos45 + j sin45) = (1 - i + j + k) / 2, worked by hand;
    # it maps x to -z, y to -x and z to y.
    q = scene.quaternion_from_abc(math.pi / 2, math.pi / 2, 0)
    assert same_rotation(q, (-0.5, 0.5, 0.5, 0.5))
    r = matrix_of_quaternion(q)
    assert np.allclose(r @ [1, 0, 0], [0, 0, -1]) and np.allclose(r @ [0, 1, 0], [-1, 0, 0])
    assert np.allclose(r @ [0, 0, 1], [0, 1, 0])


@given(angles, angles, angles)
def test_quaternion_is_the_rotation_of_kuka_abc(a: float, b: float, c: float) -> None:
    q = scene.quaternion_from_abc(a, b, c)
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    assert np.allclose(matrix_of_quaternion(q), abc_to_matrix((a, b, c)), atol=1e-12)


@given(st.tuples(*[st.floats(-10, 10, allow_nan=False)] * 3).filter(lambda v: sum(x * x for x in v) > 1e-6))
@example((-1.0, 0.0, 1.6467990441394893e-160))  # y^2 + z^2 underflowed: a quaternion 1.5e-5 off unit
def test_arrow_orientation_takes_x_onto_the_vector(v: tuple[float, float, float]) -> None:
    r = matrix_of_quaternion(scene.quaternion_x_to(v))
    assert np.allclose(r @ [1, 0, 0], np.asarray(v) / np.linalg.norm(v), atol=1e-9)


SDK_ENUMS = {("LinePrimitive", "type"): fm.LinePrimitiveLineType,
             ("SceneEntityDeletion", "type"): fm.SceneEntityDeletionType}
SDK_NAMES = {"Time": fm.Timestamp, "Duration": fm.Duration}


def to_sdk(def_name: str, obj: dict[str, Any], defs: dict[str, Any]) -> Any:
    """Build foxglove-sdk's typed message from our JSON, led by our schema: an unknown or missing
    field name, or a wrong type, raises."""
    schema = defs[def_name] if def_name in defs else FOXGLOVE_SCHEMAS[def_name]
    kwargs = {}
    assert set(obj) == set(schema["properties"]), def_name
    for k, v in obj.items():
        prop = schema["properties"][k]
        if "$ref" in prop:
            kwargs[k] = to_sdk(prop["$ref"].rsplit("/", 1)[1], v, defs)
        elif prop.get("type") == "array" and "$ref" in prop["items"]:
            kwargs[k] = [to_sdk(prop["items"]["$ref"].rsplit("/", 1)[1], x, defs) for x in v]
        elif (def_name, k) in SDK_ENUMS:
            kwargs[k] = list(SDK_ENUMS[(def_name, k)])[v]
        elif prop.get("contentEncoding") == "base64":
            kwargs[k] = base64.b64decode(v)
        else:
            kwargs[k] = v
    cls = SDK_NAMES.get(def_name) or getattr(fm, def_name.split(".")[-1])
    return cls(**kwargs)


def test_every_schema_property_is_a_field_of_the_sdks_class() -> None:
    """Empty values for every property our schemas name: the SDK's constructors take them all."""
    for name, d in DEFS.items():
        if name in SDK_NAMES:
            continue
        cls = getattr(fm, name)
        cls(**{k: None for k, p in d["properties"].items() if "$ref" in p or p.get("type") == "array"})


def write_cell(tmp_path: Path, params: scene.SceneParams, n: int = 100) -> list[tuple[str, str, dict, int]]:
    w = RecordingWriter(RecorderConfig(output_dir=str(tmp_path)), KEYS.cell, scene=params)
    t0 = 1_700_000_000_000_000_000
    dt = 4_000_000
    for i in range(1, n + 1):
        ns = t0 + i * dt
        w.write(KEYS.wrench, encode(Wrench(seq=i, stamp_ns=ns, force=(0.0, 0.0, 392.266), torque=(0.0,) * 3,
                                           valid=True)), ns)
        pose = (1.2 + 0.001 * i, 0.0, 1.2, 0.0, 0.0, math.pi)
        w.write(KEYS.robot_state, encode(RobotState(seq=i, stamp_ns=ns, ipoc=i * 4, pose=pose)), ns)
        w.write(KEYS.command, encode(MotionCommand(seq=i, stamp_ns=ns, ipoc=i * 4, delta=(0.0,) * 6,
                                                   velocity=(0.1, 0.0, 0.0, 0.0, 0.0, 0.0))), ns)
        zones = (Zone.BEYOND if i > n // 2 else Zone.INSIDE,) + (Zone.INSIDE,) * 5
        w.write(KEYS.safety_status, encode(SafetyStatus(seq=i, stamp_ns=ns, ok=True, latched=False,
                                                        zones=zones)), ns)
    w.close()
    return assert_valid_mcap(Path(w.stats.files[0]))


def test_recording_carries_transforms_walls_payload_and_arrows(tmp_path: Path) -> None:
    params, warning = scene.load_scene(SUPERVISOR_CONFIG)
    assert warning == "" and params.walls is not None and params.payload is not None
    got = write_cell(tmp_path, params)
    by_topic: dict[str, list] = {}
    for topic, schema, obj, log_ns in got:
        by_topic.setdefault(topic, []).append((schema, obj, log_ns))
    for topic, schema in ((f"{KEYS.prefix}/foxglove/tf", "foxglove.FrameTransforms"),
                          (f"{KEYS.prefix}/foxglove/walls", "foxglove.SceneUpdate"),
                          (f"{KEYS.prefix}/foxglove/scene", "foxglove.SceneUpdate")):
        assert {s for s, _, _ in by_topic[topic]} == {schema}
        for _, obj, _ in by_topic[topic]:
            jsonschema.validate(obj, FOXGLOVE_SCHEMAS[schema], cls=jsonschema.Draft202012Validator)
            to_sdk(schema, obj, FOXGLOVE_SCHEMAS[schema]["$defs"]).encode()  # the SDK takes it whole
    # raw messages unchanged, one transform message per robot state
    assert len(by_topic[KEYS.robot_state]) == len(by_topic[f"{KEYS.prefix}/foxglove/tf"]) == 100
    assert all(s == "hrc.RobotState" for s, _, _ in by_topic[KEYS.robot_state])

    first_state = by_topic[KEYS.robot_state][0][1]
    tf = by_topic[f"{KEYS.prefix}/foxglove/tf"][0][1]["transforms"]
    assert [(t["parent_frame_id"], t["child_frame_id"]) for t in tf] == [
        ("world", "base"), ("base", "flange"), ("flange", "tool")]
    flange = tf[1]
    assert [flange["translation"][k] for k in "xyz"] == pytest.approx(first_state["pose"][0:3])
    q = tuple(flange["rotation"][k] for k in "xyzw")
    assert np.allclose(matrix_of_quaternion(q), abc_to_matrix(first_state["pose"][3:6]), atol=1e-12)
    ns = first_state["stamp_ns"]
    assert flange["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}

    walls = by_topic[f"{KEYS.prefix}/foxglove/walls"]
    ents = {e["id"]: e for e in walls[0][1]["entities"]}
    inner, outer = ents["walls/inner"]["cubes"][0], ents["walls/outer"]["cubes"][0]
    px = params.walls.position[0]
    assert inner["pose"]["position"]["x"] == pytest.approx((px.lo + px.hi) / 2)
    assert inner["size"]["x"] == pytest.approx(px.hi - px.lo)
    assert outer["size"]["x"] == pytest.approx(px.hi - px.lo + 2 * px.margin)
    assert 0 < inner["color"]["a"] < 1 and 0 < outer["color"]["a"] < 1  # translucent
    assert ents["walls/inner"]["frame_id"] == "base"
    # redrawn red once an axis is beyond its outer wall
    last_outer = next(e for e in walls[-1][1]["entities"] if e["id"] == "walls/outer")["cubes"][0]
    assert last_outer["color"] == scene._rgba(scene.BEYOND_RGBA)

    scenes = by_topic[f"{KEYS.prefix}/foxglove/scene"]
    assert 100 * 4e-3 / scene.SCENE_PERIOD_S <= len(scenes) <= 100 * 4e-3 / scene.SCENE_PERIOD_S + 1
    ents = {e["id"]: e for e in scenes[-1][1]["entities"]}
    assert ents["payload"]["frame_id"] == "tool"
    com = params.payload.com
    assert [ents["payload"]["cubes"][0]["pose"]["position"][k] for k in "xyz"] == pytest.approx(com)
    arrows = ents["arrows"]["arrows"]
    # the load hangs still (its own 392.27 N weight, tool pointing down): no external force arrow,
    # only the commanded velocity's: 0.1 m/s along +x, drawn 0.1 m long
    assert len(arrows) == 1
    a = arrows[0]
    assert a["shaft_length"] + a["head_length"] == pytest.approx(0.1 * scene.VELOCITY_ARROW_S)
    assert same_rotation(tuple(a["pose"]["orientation"][k] for k in "xyzw"), (0, 0, 0, 1))


def test_force_arrow_is_the_external_force(tmp_path: Path) -> None:
    params, _ = scene.load_scene(SUPERVISOR_CONFIG)
    d = scene.SceneDeriver(params)
    # tool down (C = 180 deg): sensor z is base -z. The load's 392.3 N weight reads +z in the sensor
    # frame; 20 N more pulled along sensor +z is 20 N pushed down in the base frame.
    weight = params.payload.mass * 9.80665
    d.on(Wrench(seq=1, stamp_ns=1, force=(0.0, 0.0, weight + 20.0), torque=(0.0, 0.0, 0.0), valid=True))
    out = d.on(RobotState(seq=1, stamp_ns=2, ipoc=4, pose=(1.2, 0.0, 1.2, 0.0, 0.0, math.pi)))
    (arrows,) = [e for r in out if r.channel == scene.SCENE
                 for e in r.message["entities"] if e["id"] == "arrows"]
    (a,) = arrows["arrows"]
    r = matrix_of_quaternion(tuple(a["pose"]["orientation"][k] for k in "xyzw"))
    assert np.allclose(r @ [1, 0, 0], [0, 0, -1], atol=1e-9)
    assert a["shaft_length"] + a["head_length"] == pytest.approx(20.0 * scene.FORCE_ARROW_M_PER_N, rel=1e-6)


def test_a_missing_or_bad_supervisor_config_gives_a_scene_without_walls(tmp_path: Path) -> None:
    params, warning = scene.scene_for("nowhere.yaml", tmp_path / "recorder.yaml")
    assert params.walls is None and "does not exist" in warning
    bad = tmp_path / "cell.yaml"
    bad.write_text("walls: {position: 3}\n")
    params, warning = scene.scene_for("cell.yaml", tmp_path / "recorder.yaml")
    assert params.walls is None and "walls" in warning
    got = write_cell(tmp_path / "rec", params, n=10)
    topics = {t for t, _, _, _ in got}
    assert f"{KEYS.prefix}/foxglove/tf" in topics and f"{KEYS.prefix}/foxglove/walls" not in topics


def test_non_finite_pose_gives_no_transform() -> None:
    d = scene.SceneDeriver(scene.SceneParams())
    assert d.on(RobotState(seq=1, stamp_ns=1, ipoc=4, pose=(math.nan, 0.0, 0.0, 0.0, 0.0, 0.0))) == []


def test_foxglove_off_records_only_the_cells_messages(tmp_path: Path) -> None:
    w = RecordingWriter(RecorderConfig(output_dir=str(tmp_path), foxglove=False), KEYS.cell)
    w.write(KEYS.robot_state, encode(RobotState(seq=1, stamp_ns=1, ipoc=4, pose=(0.0,) * 6)), 1)
    w.close()
    assert [t for t, _, _, _ in assert_valid_mcap(Path(w.stats.files[0]))] == [KEYS.robot_state]
    json.dumps(FOXGLOVE_SCHEMAS)  # plain JSON, as stored in the file


def test_a_wall_change_is_logged_and_redrawn_where_the_supervisor_now_enforces_it(tmp_path: Path) -> None:
    """Through the recording writer (the live view's transcoder): a supervisor's ParamChange gives a
    foxglove.Log line naming who, what, old and new, and the next walls update has the new wall; a
    change that is no valid wall change of these walls is logged as such and draws nothing new."""
    params, _ = scene.load_scene(SUPERVISOR_CONFIG)
    assert params.walls is not None
    old = params.walls.position[2]
    w = RecordingWriter(RecorderConfig(output_dir=str(tmp_path)), KEYS.cell, scene=params)
    t0 = 1_700_000_000_000_000_000
    pose = (1.2, 0.0, 1.2, 0.0, 0.0, math.pi)
    w.write(KEYS.robot_state, encode(RobotState(seq=1, stamp_ns=t0, ipoc=4, pose=pose)), t0)
    for i, (name, new) in enumerate((("walls.z.margin", old.margin / 2), ("walls.z.hi", old.lo - 1.0)), 1):
        ns = t0 + i * 10_000_000
        change = ParamChange(name=name, old=getattr(old, name.rsplit(".", 1)[1]), new=new, stamp_ns=ns,
                             blend_s=0.0, by="operator", service="safety_walls")
        w.write(KEYS.safety_param_change, encode(change), ns)
        w.write(KEYS.robot_state, encode(RobotState(seq=1 + i, stamp_ns=ns + 1, ipoc=4, pose=pose)), ns + 1)
    w.close()
    got = assert_valid_mcap(Path(w.stats.files[0]))
    logs = [obj for topic, schema, obj, _ in got if topic == f"{KEYS.prefix}/{scene.PARAMETERS}"]
    assert [schema for topic, schema, _, _ in got if topic.endswith(scene.PARAMETERS)] == ["foxglove.Log"] * 2
    assert "safety_walls walls.z.margin:" in logs[0]["message"] and "by operator" in logs[0]["message"]
    assert "not drawn" in logs[1]["message"]
    walls = [obj for topic, _, obj, _ in got if topic == f"{KEYS.prefix}/foxglove/walls"]
    outer = next(e for e in walls[-1]["entities"] if e["id"] == "walls/outer")["cubes"][0]["size"]["z"]
    assert outer == pytest.approx(old.hi - old.lo + old.margin)  # 2 x the halved margin
    first = next(e for e in walls[0]["entities"] if e["id"] == "walls/outer")["cubes"][0]["size"]["z"]
    assert first == pytest.approx(old.hi - old.lo + 2 * old.margin)


def test_a_restarted_supervisor_puts_the_drawn_walls_back_to_the_cell_specs() -> None:
    """A live wall change lasts only as long as the supervisor run that accepted it: the heartbeat of
    a new epoch (a restart reads the cell spec again) draws the cell spec's walls again."""
    params, _ = scene.load_scene(SUPERVISOR_CONFIG)
    assert params.walls is not None
    d = scene.SceneDeriver(params)
    pose = (1.2, 0.0, 1.2, 0.0, 0.0, math.pi)

    def outer_z(ns: int) -> float:
        out = d.on(RobotState(seq=1, stamp_ns=ns, ipoc=4, pose=pose))
        (walls,) = [r for r in out if r.channel == scene.WALLS]  # redrawn now, not a second later
        return next(e for e in walls.message["entities"] if e["id"] == "walls/outer")["cubes"][0]["size"]["z"]

    z = params.walls.position[2]
    spec = z.hi - z.lo + 2 * z.margin
    d.on(SafetyStatus(seq=1, stamp_ns=1, ok=True, latched=False, epoch=11))
    d.on(ParamChange(name="walls.z.margin", old=z.margin, new=z.margin / 2, stamp_ns=2, blend_s=0.0,
                     service="safety_walls"))
    assert outer_z(3) == pytest.approx(spec - z.margin)
    d.on(SafetyStatus(seq=2, stamp_ns=4, ok=True, latched=False, epoch=11))  # the same run: kept
    d.on(SafetyStatus(seq=1, stamp_ns=5, ok=True, latched=False, epoch=12))  # restarted
    assert outer_z(6) == pytest.approx(spec)
