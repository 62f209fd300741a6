"""The cell as Foxglove's 3D panel sees it, derived from the cell's own messages (pure, no Zenoh).

Frames: ``world`` -> ``base`` (the robot's base, at the world origin) -> ``flange`` (the frame the
robot reports, RIst: the robot pose) -> ``tool`` (the sensor and load frame: the fixed sensor mount
rotation of the cell spec). Entities: the inner and outer position walls as translucent
boxes in ``base`` (outer box amber, red while an axis is beyond its outer wall), the payload as a
box at its centre of mass in ``tool``, and two arrows at the flange in ``base``: the measured force
minus the payload's weight (core.payload, when the payload is known; else the raw reading) and
the commanded velocity. Raw messages are untouched: these are extra channels under
``hrc/<cell>/foxglove/``, which :mod:`hrc.tools.replay` never puts back on the bus.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from common.config import ConfigError, load
from common.messages import MotionCommand, ParamChange, RobotState, SafetyStatus, Vec3, Wrench, Zone
from core.frames import abc_to_matrix
from core.live_walls import ParamError, walls_with_value  # pure: the supervisor's own rule
from core.payload import PayloadParams, external_wrench
from core.units import NS_PER_S
from core.walls import WallParams

WORLD, BASE, FLANGE, TOOL = "world", "base", "flange", "tool"
TF, WALLS, SCENE = "foxglove/tf", "foxglove/walls", "foxglove/scene"
PARAMETERS = "foxglove/parameters"  # each live parameter change as a foxglove.Log line
"""Derived channels, relative to the cell prefix."""
LOG_SCHEMA = "foxglove.Log"
LOG_WARNING = 3  # foxglove.LogLevel: a change of a safety limit is worth noticing
SAFETY_WALLS = "safety_walls"
TF_SCHEMA, SCENE_SCHEMA = "foxglove.FrameTransforms", "foxglove.SceneUpdate"

SCENE_PERIOD_S = 0.05  # payload and arrows at 20 Hz: the panel's eye needs no more
WALLS_PERIOD_S = 1.0  # the walls again every second, for a viewer that joins late
FORCE_ARROW_M_PER_N = 0.005  # 20 N draws as 10 cm
VELOCITY_ARROW_S = 1.0  # the velocity arrow is the distance covered in this time (0.1 m/s: 10 cm)
ARROW_SHAFT_M, ARROW_HEAD_M = 0.01, 0.03  # diameters; the head is as long as it is wide
MIN_ARROW_M = 1e-4  # shorter arrows are not drawn
PAYLOAD_BOX_M = (0.6, 0.2, 0.05)  # the airfoil drawn as a flat box about its centre of mass

Rgba = tuple[float, float, float, float]
INNER_RGBA: Rgba = (0.2, 0.8, 0.3, 0.12)
OUTER_RGBA: Rgba = (1.0, 0.65, 0.0, 0.08)
BEYOND_RGBA: Rgba = (1.0, 0.1, 0.1, 0.25)
PAYLOAD_RGBA: Rgba = (0.3, 0.5, 0.9, 0.8)
FORCE_RGBA: Rgba = (0.9, 0.2, 0.9, 1.0)
VELOCITY_RGBA: Rgba = (0.1, 0.8, 0.9, 1.0)


class SceneParams(msgspec.Struct, frozen=True, kw_only=True):
    """What the scene needs besides the messages: the cell spec's walls, payload and sensor mount."""

    walls: WallParams | None = None
    payload: PayloadParams | None = None
    mount_abc: Vec3 = (0.0, 0.0, 0.0)
    source: str = ""  # the file they came from ("" none)


class _SupervisorView(msgspec.Struct, frozen=True):
    """The fields of the cell spec (cell.yaml) that the scene uses (the rest is ignored here)."""

    walls: WallParams
    payload: PayloadParams
    mount: dict[str, Any] = {}


def load_scene(path: str | Path | None) -> tuple[SceneParams, str]:
    """Scene parameters from the cell spec file, and a warning ("" if none): a scene
    without walls is still a scene, so a missing or bad file never stops a recording."""
    if not path:
        return SceneParams(), ""
    try:
        view = load(path, _SupervisorView)
    except ConfigError as exc:
        return SceneParams(), f"no walls in the 3D scene: {exc}"
    abc = view.mount.get("abc", (0.0, 0.0, 0.0))
    return SceneParams(walls=view.walls, payload=view.payload, mount_abc=tuple(abc), source=str(path)), ""


def scene_for(scene_from: str, config_path: str | Path | None) -> tuple[SceneParams, str]:
    """:func:`load_scene` of the recorder config's ``scene_from``, relative to that config's folder."""
    if not scene_from:
        return SceneParams(), ""
    path = Path(scene_from)
    if not path.is_absolute():
        path = (Path(config_path).parent if config_path else Path.cwd()) / path
    if not path.exists():
        return SceneParams(), f"no walls in the 3D scene: {path} does not exist"
    return load_scene(path)


def stamp(ns: int) -> dict[str, int]:
    """Foxglove's time: ``{sec, nsec}``."""
    return {"sec": ns // NS_PER_S, "nsec": ns % NS_PER_S}


def quaternion_from_abc(a: float, b: float, c: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of KUKA A B C, ``R = Rz(A) Ry(B) Rx(C)``: the product qz(A) qy(B) qx(C)."""
    ca, sa = math.cos(a / 2), math.sin(a / 2)
    cb, sb = math.cos(b / 2), math.sin(b / 2)
    cc, sc = math.cos(c / 2), math.sin(c / 2)
    return (
        sc * cb * ca - cc * sb * sa,
        cc * sb * ca + sc * cb * sa,
        cc * cb * sa - sc * sb * ca,
        cc * cb * ca + sc * sb * sa,
    )


def quaternion_x_to(v: Sequence[float]) -> tuple[float, float, float, float]:
    """The shortest rotation taking +x onto the direction of ``v`` (arrows point along +x)."""
    n = math.sqrt(sum(x * x for x in v))
    x, y, z = (c / n for c in v)
    # q = (e_x cross u, 1 + e_x . u), normalised; 1 + x = (y^2 + z^2) / (1 - x) keeps its digits
    # when u is nearly opposite to x (1 + x itself would cancel)
    s2 = y * y + z * z
    qw = 1.0 + x if x >= 0.0 else s2 / (1.0 - x)
    m = math.hypot(y, z, qw)  # scaled: y^2 + z^2 can underflow (z = 1.6e-160 lost 1.5e-5 of the norm)
    if m == 0.0:  # exactly opposite: half a turn about z
        return (0.0, 0.0, 1.0, 0.0)
    return (0.0, -z / m, y / m, qw / m)


def _v3(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _q(q: Sequence[float]) -> dict[str, float]:
    return {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}


def _rgba(c: Rgba) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)


def transform(ns: int, parent: str, child: str, t: Sequence[float], q: Sequence[float]) -> dict[str, Any]:
    """One foxglove.FrameTransform."""
    return {"timestamp": stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _v3(t), "rotation": _q(q)}


def entity(ns: int, frame: str, ident: str, *, cubes: list | None = None, arrows: list | None = None,
           metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """One foxglove.SceneEntity (lifetime 0: until replaced)."""
    return {"timestamp": stamp(ns), "frame_id": frame, "id": ident, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": frame != BASE,
            "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
            "arrows": arrows or [], "cubes": cubes or [], "spheres": [], "cylinders": [], "lines": [],
            "triangles": [], "texts": [], "models": []}


def cube(centre: Sequence[float], size: Sequence[float], rgba: Rgba,
         q: Sequence[float] = IDENTITY_Q) -> dict[str, Any]:
    """One foxglove.CubePrimitive."""
    return {"pose": {"position": _v3(centre), "orientation": _q(q)}, "size": _v3(size), "color": _rgba(rgba)}


def arrow(origin: Sequence[float], vector: Sequence[float], rgba: Rgba) -> dict[str, Any] | None:
    """One foxglove.ArrowPrimitive from ``origin`` along ``vector`` (None if too short to draw)."""
    vector = [float(x) for x in vector]
    length = math.sqrt(sum(x * x for x in vector))
    if not math.isfinite(length) or length < MIN_ARROW_M:
        return None
    head = min(ARROW_HEAD_M, 0.5 * length)
    return {"pose": {"position": _v3(origin), "orientation": _q(quaternion_x_to(vector))},
            "shaft_length": length - head, "shaft_diameter": ARROW_SHAFT_M,
            "head_length": head, "head_diameter": ARROW_HEAD_M, "color": _rgba(rgba)}


def walls_update(ns: int, walls: WallParams, beyond: bool) -> dict[str, Any]:
    """The inner and outer position walls as two translucent boxes in ``base``."""
    inner_c = [(a.lo + a.hi) / 2 for a in walls.position]
    inner_s = [a.hi - a.lo for a in walls.position]
    outer_s = [a.hi - a.lo + 2 * a.margin for a in walls.position]
    return {"deletions": [], "entities": [
        entity(ns, BASE, "walls/inner", cubes=[cube(inner_c, inner_s, INNER_RGBA)],
               metadata={"what": "inner wall: steps pass unchanged inside (eq. 11)"}),
        entity(ns, BASE, "walls/outer", cubes=[cube(inner_c, outer_s, BEYOND_RGBA if beyond else OUTER_RGBA)],
               metadata={"what": "outer wall: no step beyond it (eq. 12)"}),
    ]}


@dataclass
class Derived:
    """One derived record: channel (relative to the cell prefix), schema name, message."""

    channel: str
    schema: str
    message: dict[str, Any]
    stamp_ns: int


class SceneDeriver:
    """Turns the cell's messages into Foxglove transforms and scene updates, one call per message."""

    def __init__(self, params: SceneParams, scene_period_s: float = SCENE_PERIOD_S,
                 walls_period_s: float = WALLS_PERIOD_S) -> None:
        self.params = params
        self.scene_period_ns = round(scene_period_s * NS_PER_S)
        self.walls_period_ns = round(walls_period_s * NS_PER_S)
        self._r_mount = abc_to_matrix(params.mount_abc)
        self._q_mount = quaternion_from_abc(*params.mount_abc)
        self._wrench: Wrench | None = None
        self._velocity: Vec3 | None = None
        self._beyond = False
        self._last_scene: int | None = None
        self._last_walls: int | None = None
        self._spec_walls = params.walls  # where a restarted supervisor puts the walls back
        self._supervisor_epoch = 0  # the supervisor run whose live wall changes are drawn

    def reset(self) -> None:
        """Forget when the walls went out (a new file must carry them from its start)."""
        self._last_walls = None
        self._last_scene = None

    def on(self, msg: msgspec.Struct) -> list[Derived]:
        """The records this message gives (most give none: only robot states drive the scene)."""
        if isinstance(msg, Wrench):
            if msg.valid:
                self._wrench = msg
            return []
        if isinstance(msg, MotionCommand):
            self._velocity = (msg.velocity[0], msg.velocity[1], msg.velocity[2])
            return []
        if isinstance(msg, SafetyStatus):
            if msg.epoch != self._supervisor_epoch:  # a new supervisor run: the cell spec's walls again
                if self._supervisor_epoch and self.params.walls != self._spec_walls:
                    self.params = msgspec.structs.replace(self.params, walls=self._spec_walls)
                    self._last_walls = None
                self._supervisor_epoch = msg.epoch
            beyond = any(z == Zone.BEYOND for z in msg.zones[0:3])
            if beyond != self._beyond:
                self._beyond = beyond
                self._last_walls = None  # redraw now
            return []
        if isinstance(msg, RobotState):
            return self._on_state(msg)
        if isinstance(msg, ParamChange):
            return self._on_param(msg)
        return []

    def _on_param(self, msg: ParamChange) -> list[Derived]:
        """A live change as a log line (who, what, old, new); a wall change also redraws the walls
        as the supervisor now enforces them (the cell spec's walls are only where they started; a
        heartbeat of a new supervisor run, which reads the cell spec again, puts them back)."""
        how = f"blended over {msg.blend_s:g} s" if msg.blend_s else "at once"
        line = (f"{msg.service} {msg.name}: {msg.old:.10g} -> {msg.new:.10g} by {msg.by or 'unnamed'} "
                f"({how})")
        stamp = msg.stamp_ns
        log = {"timestamp": {"sec": stamp // NS_PER_S, "nsec": stamp % NS_PER_S}, "level": LOG_WARNING,
               "message": line, "name": msg.service, "file": "", "line": 0}
        walls = self.params.walls
        if msg.service == SAFETY_WALLS and msg.name.startswith("walls.") and walls is not None:
            try:
                new = walls_with_value(walls, msg.name, msg.new)
            except ParamError:
                log["message"] = line + " (not drawn: not a valid wall change of these walls)"
            else:
                self.params = msgspec.structs.replace(self.params, walls=new)
                self._last_walls = None  # redrawn with the next robot state
        return [Derived(PARAMETERS, LOG_SCHEMA, log, stamp)]

    def _on_state(self, s: RobotState) -> list[Derived]:
        ns = s.stamp_ns
        x, y, z, a, b, c = s.pose
        if not all(math.isfinite(v) for v in s.pose):
            return []
        out = [Derived(TF, TF_SCHEMA, {"transforms": [
            transform(ns, WORLD, BASE, (0.0, 0.0, 0.0), IDENTITY_Q),
            transform(ns, BASE, FLANGE, (x, y, z), quaternion_from_abc(a, b, c)),
            transform(ns, FLANGE, TOOL, (0.0, 0.0, 0.0), self._q_mount),
        ]}, ns)]
        walls = self.params.walls
        if walls is not None and (self._last_walls is None or ns - self._last_walls >= self.walls_period_ns):
            self._last_walls = ns
            out.append(Derived(WALLS, SCENE_SCHEMA, walls_update(ns, walls, self._beyond), ns))
        if self._last_scene is None or ns - self._last_scene >= self.scene_period_ns:
            self._last_scene = ns
            out.append(Derived(SCENE, SCENE_SCHEMA, self._scene(ns, (x, y, z), (a, b, c)), ns))
        return out

    def _scene(self, ns: int, position: Vec3, abc: Vec3) -> dict[str, Any]:
        entities = []
        payload = self.params.payload
        if payload is not None:
            box = cube(payload.com, PAYLOAD_BOX_M, PAYLOAD_RGBA)
            meta = {"mass_kg": f"{payload.mass:g}"}
            entities.append(entity(ns, TOOL, "payload", cubes=[box], metadata=meta))
        arrows = []
        w = self._wrench
        if w is not None:
            r = abc_to_matrix(abc) @ self._r_mount
            if payload is not None:
                force, _ = external_wrench(w.force, w.torque, r, payload)
            else:
                force = tuple(np.asarray(r) @ np.asarray(w.force))
            drawn = arrow(position, [FORCE_ARROW_M_PER_N * f for f in force], FORCE_RGBA)
            if drawn is not None:
                arrows.append(drawn)
        if self._velocity is not None:
            drawn = arrow(position, [VELOCITY_ARROW_S * v for v in self._velocity], VELOCITY_RGBA)
            if drawn is not None:
                arrows.append(drawn)
        what = "force" + (" minus the payload's weight" if payload is not None else " (raw)")
        entities.append(entity(ns, BASE, "arrows", arrows=arrows, metadata={
            "magenta": f"{what}, {FORCE_ARROW_M_PER_N * 1000:g} mm per N",
            "cyan": f"commanded velocity, {VELOCITY_ARROW_S:g} s of travel"}))
        return {"deletions": [], "entities": entities}
