"""The cell spec: the facts every service of one cell must agree on, written once (cell.yaml).

The cell's name, its RSI cycle, the payload on the sensor, the sensor mount, the virtual walls and
the speed and acceleration limits. Each service's own YAML names this file (``cell:``, a path
relative to that YAML's folder, ``cell.yaml`` beside it by default) and keeps only its own
settings; :func:`load_service` reads both, refuses a cell-wide field written in a service's YAML
(naming where it lives now) and hands the service one frozen config with the spec inside.
Pure: files in, Structs out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar

import msgspec

from common.config import ConfigError, SensorMount, from_mapping, load, read_mapping
from common.messages import DEFAULT_CELL
from core.limits import A_MAX_MPS2, HORIZON_CYCLES, ROT_A_MAX_RADPS2
from core.payload import PayloadParams
from core.walls import WallParams

T = TypeVar("T")

CELL_FILE = "cell.yaml"
"""The cell spec's file name, beside the services' YAML files (deploy/config/cell.yaml)."""
MS_PER_S = 1000.0


def _doc(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class Cycle(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The robot's clock: one RSI packet per cycle, its IPOC growing by ``ipoc_per_cycle``."""

    cycle_s: Annotated[float, _doc(
        "RSI cycle, s: 0.004 with #IPO_FAST, 0.012 with #IPO. Every service derives its period from it.",
        ge=0.001, le=0.1)] = 0.004
    ipoc_per_cycle: Annotated[int, _doc(
        "IPOC units per cycle (a KUKA counts ms: 4 at 4 ms; simulators often count 1).",
        ge=1, le=1000)] = 4

    @property
    def cycle_ms(self) -> float:
        """The cycle in ms (the KUKA stand-in's --cycle-ms)."""
        return self.cycle_s * MS_PER_S


class Limits(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Speed and acceleration limits of the commanded TCP motion (safety_walls enforces them,
    robot_gw brakes along the same ramp and refuses an approval computed with another)."""

    speed: Annotated[float, _doc("TCP hand-guiding speed cap, m/s.", gt=0, le=1.0)] = 0.25
    rot_speed: Annotated[float, _doc("Rotation speed cap about any axis, rad/s.", gt=0, le=3.0)] = 0.5
    a_max: Annotated[float, _doc(
        "Largest change of the commanded TCP velocity, m/s^2: no step differs from the previous "
        "by more than a_max * cycle_s^2, and braking follows that ramp (core.limits).",
        gt=0, le=5.0)] = A_MAX_MPS2
    rot_a_max: Annotated[float, _doc("The same for the rotation rate, rad/s^2.", gt=0, le=10.0)] = \
        ROT_A_MAX_RADPS2
    horizon_cycles: Annotated[int, _doc(
        "Cycles an approval covers (its own IPOC and the next ones), checked with the braking "
        "distance after it; robot_gw executes none beyond its own max_age_cycles.",
        ge=1, le=10)] = HORIZON_CYCLES


class CellSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """One cell's shared facts. ``payload`` and ``walls`` have no defaults on purpose: a service
    that needs them (controller, safety_walls) refuses a spec without them."""

    name: Annotated[str, _doc(
        "Cell name: keys live under hrc/<name>/; every service's --cell must equal it.",
        pattern=r"^[A-Za-z0-9_\-]+$", min_length=1, max_length=64)] = DEFAULT_CELL
    cycle: Annotated[Cycle, _doc("The RSI cycle (cycle.cycle_s, cycle.ipoc_per_cycle).")] = Cycle()
    limits: Annotated[Limits, _doc("Speed and acceleration limits, and the approval horizon.")] = Limits()
    payload: Annotated[PayloadParams | None, _doc(
        "The load on the sensor (mass, com, offsets, gravity; core.payload). Identify it for the "
        "real load (hrc experiment calibrate): an unknown 40 kg load reads as a 390 N push.")] = None
    mount: Annotated[SensorMount, _doc(
        "How the F/T sensor sits on the frame the robot reports (abc: KUKA A B C, rad).")] = SensorMount()
    walls: Annotated[WallParams | None, _doc(
        "The virtual walls (eq. 11-12; core.walls): position, orientation, centre_abc.")] = None


class CellConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Base of a service config that holds the cell spec (``cell``) beside its own settings.

    ``MOVED`` maps a field that used to be written in the service's YAML to where it lives in the
    cell spec now; such a field in the YAML is refused with that path.
    """

    MOVED: ClassVar[dict[str, str]] = {}

    cell: Annotated[CellSpec, msgspec.Meta(description=(
        "Path of the cell spec (cycle, payload, mount, walls, limits), relative to this file's "
        "folder. Default: cell.yaml beside this file; without any file, the spec's defaults."))] = CellSpec()

    @classmethod
    def from_file(cls, data: dict[str, Any], spec: CellSpec) -> dict[str, Any]:
        """The YAML mapping as this Struct takes it (a hook for file forms, e.g. derived fields)."""
        return data


def load_cell(path: str | Path) -> CellSpec:
    """Read a cell spec file; raises ConfigError naming the file, the field and the reason."""
    return from_mapping(read_mapping(path), CellSpec, str(path))


def cell_path(config_path: str | Path, value: object) -> Path:
    """Where a service YAML's ``cell:`` points: relative paths from that YAML's folder."""
    p = Path(str(value))
    return p if p.is_absolute() else Path(config_path).parent / p


def load_service(path: str | Path | None, kind: type[T], cell_name: str | None = None) -> T:
    """A service config (``kind``, a :class:`CellConfig`) from its YAML and the cell spec it names.

    No path: the defaults, with the spec's defaults inside (services that need walls or a payload
    refuse that). ``cell_name``, the service's --cell, must equal the spec's name when given.
    Raises ConfigError with the file, the field path and the reason. A config that holds no cell
    spec (sensor_gw, recorder) is loaded as it is.
    """
    if not (isinstance(kind, type) and issubclass(kind, CellConfig)):
        return load(path, kind)
    if path is None:
        data: dict[str, Any] = {}
        spec = CellSpec()
        source = "<defaults>"
    else:
        source = str(path)
        data = read_mapping(path)
        for key, where in kind.MOVED.items():
            head, _, rest = key.partition(".")
            sub = data.get(head)
            if (not rest and head in data) or (rest and isinstance(sub, dict) and rest in sub):
                raise ConfigError(f"{source}: $.{key}: a cell-wide fact, not this service's: it lives in "
                                  f"the cell spec now ({CELL_FILE}: {where}); remove it here")
        ref = data.pop("cell", CELL_FILE)
        if not isinstance(ref, str) or not ref:
            raise ConfigError(f"{source}: $.cell: expected the path of the cell spec ({CELL_FILE}), "
                              f"got {type(ref).__name__}")
        spec = load_cell(cell_path(path, ref))
        source = f"{source} (with {cell_path(path, ref)})"
    if cell_name is not None and path is not None and cell_name != spec.name:
        raise ConfigError(f"{source}: $.cell.name: the cell spec is for cell {spec.name!r}, this service "
                          f"was started for --cell {cell_name!r}; they must be the same cell")
    try:
        prepared = kind.from_file(dict(data), spec)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    prepared["cell"] = msgspec.to_builtins(spec)
    return from_mapping(prepared, kind, source)
