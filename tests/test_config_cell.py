"""The cell spec (common/cell.py): every shipped config agrees with one spec, and a cell-wide fact written
in a service's YAML is refused with the place it lives now.

"Every shipped config": deploy/config/*.yaml, the files the compose files hand to each process, and
what ``hrc up`` writes for a simulated run (hrc/cell/plan.py sim_config_data, through hrc/cell/up.py's
write_configs), for every model.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
import yaml

from common.cell import CELL_FILE, CellConfig, CellSpec, load_cell, load_service
from common.config import ConfigError
from common.messages import SERVICES
from core.params import MODEL_NAMES
from hrc.cell import plan, up
from hrc.cli import build_parser
from recording import scene_for
from services.controller.config import ControllerConfig
from services.controller.shell import core_params
from services.recorder.config import RecorderConfig
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.shell import gate_params
from services.safety_walls.config import SafetyConfig
from services.safety_walls.supervisor import supervisor_params
from services.sensor_gw.config import SensorGwConfig
from tests.conftest import REPO
from tests.test_deploy import MOUNTS, our_commands

CONFIG = REPO / "deploy" / "config"
TYPES: dict[str, type] = {"controller": ControllerConfig, "safety_walls": SafetyConfig,
                          "robot_gw": RobotGwConfig, "sensor_gw": SensorGwConfig, "recorder": RecorderConfig}
CELL_HOLDERS = ("controller", "safety_walls", "robot_gw")


def load_folder(folder: Path, cell: str) -> tuple[CellSpec, dict[str, object]]:
    """The folder's cell spec and every service's config loaded the way the service loads it."""
    cfgs = {s: load_service(folder / f"{s}.yaml", TYPES[s], cell) for s in SERVICES}
    return load_cell(folder / CELL_FILE), cfgs


def assert_agree(spec: CellSpec, cfgs: dict[str, object], folder: Path) -> None:
    """Each service holds this spec, and the values its code uses are the spec's."""
    for s in CELL_HOLDERS:
        assert cfgs[s].cell == spec, s  # type: ignore[attr-defined]
    gw = gate_params(cfgs["robot_gw"])  # type: ignore[arg-type]
    sw = supervisor_params(cfgs["safety_walls"])  # type: ignore[arg-type]
    ctl = core_params(cfgs["controller"])  # type: ignore[arg-type]
    cycle, limits = spec.cycle, spec.limits
    assert gw.cycle_s == sw.cycle_s == ctl.model.cycle_s == cycle.cycle_s
    assert gw.ipoc_per_cycle == cycle.ipoc_per_cycle
    assert gw.a_max == sw.a_max == limits.a_max
    assert gw.rot_a_max == sw.rot_a_max == limits.rot_a_max
    assert sw.speed == limits.speed and sw.horizon_cycles == limits.horizon_cycles
    assert sw.payload == ctl.payload == spec.payload and spec.payload is not None
    assert sw.mount == spec.mount and sw.walls == spec.walls and ctl.mount_abc == spec.mount.abc
    scene, warning = scene_for(cfgs["recorder"].scene_from, folder / "recorder.yaml")  # type: ignore[attr-defined]
    assert warning == "" and scene.walls == spec.walls and scene.payload == spec.payload
    assert scene.mount_abc == spec.mount.abc


def test_the_shipped_configs_agree_with_one_cell_spec() -> None:
    spec, cfgs = load_folder(CONFIG, "cell1")
    assert_agree(spec, cfgs, CONFIG)
    assert spec.cycle.cycle_s == 0.004 and spec.cycle.ipoc_per_cycle == 4  # RSI IPO_FAST, the ms clock


def test_the_compose_files_hand_every_process_the_shipped_spec() -> None:
    """Every --config and --scene a compose command names is under the one config folder, which holds
    the spec; each cell-holding service's spec is that file, and every --cell is its name's default."""
    spec = load_cell(CONFIG / CELL_FILE)
    seen = set()
    for where, argv in our_commands():
        for flag in ("--config", "--scene"):
            if flag not in argv:
                continue
            arg = argv[argv.index(flag) + 1]
            if not arg.startswith("/etc/hrc/config/"):
                continue
            local = MOUNTS["/etc/hrc/config"] / arg.removeprefix("/etc/hrc/config/")
            name = local.stem
            if name == "cell":
                assert load_cell(local) == spec, where
            elif name in CELL_HOLDERS:
                assert load_service(local, TYPES[name], spec.name).cell == spec, where  # type: ignore[attr-defined]
            seen.add(name)
        if "--cell" in argv:
            assert "cell1" in argv[argv.index("--cell") + 1], where  # ${HRC_CELL:-cell1}: the spec's name
    assert set(CELL_HOLDERS) <= seen


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_what_hrc_up_generates_agrees_with_one_cell_spec_and_paces_the_robot_with_it(
        model: str, tmp_path: Path) -> None:
    configs = up.write_configs(tmp_path, plan.sim_config_data(tmp_path, model, "cellx"))
    spec, cfgs = load_folder(tmp_path, "cellx")
    assert_agree(spec, cfgs, tmp_path)
    assert cfgs["controller"].model.model == model  # type: ignore[attr-defined]
    shipped = load_cell(CONFIG / CELL_FILE)
    assert msgspec.structs.replace(spec, name=shipped.name) == shipped  # the shipped spec is the sim cell's
    args = build_parser().parse_args(["up", "--cell", "cellx", "--model", model])
    p = plan.make_plan(args, tmp_path, {i: tmp_path / "z.json5" for i in (*SERVICES, "router")},
                       plan.Ports(1, 2, 3, 4), configs)
    sim = next(x for x in p.procs if x.name == "sim").argv  # the robot stand-in: the same number
    assert float(sim[sim.index("--cycle-ms") + 1]) == spec.cycle.cycle_ms
    assert int(sim[sim.index("--ipoc-step") + 1]) == spec.cycle.ipoc_per_cycle
    assert p.spec == spec


# -- refusals --------------------------------------------------------------------------------------
def folder_with(tmp_path: Path, service: str, own: dict, cell: dict | None = None) -> Path:
    """A config folder: the shipped spec (or ``cell``) and ``own`` as the service's YAML."""
    spec = yaml.safe_load((CONFIG / CELL_FILE).read_text()) if cell is None else cell
    (tmp_path / CELL_FILE).write_text(yaml.safe_dump(spec))
    path = tmp_path / f"{service}.yaml"
    path.write_text(yaml.safe_dump(own))
    return path


MOVED = [(s, k, where) for s in CELL_HOLDERS for k, where in TYPES[s].MOVED.items()]  # type: ignore[attr-defined]


@pytest.mark.parametrize(("service", "key", "where"), MOVED)
def test_a_cell_wide_field_in_a_service_yaml_is_refused_with_where_it_lives(
        service: str, key: str, where: str, tmp_path: Path) -> None:
    head, _, rest = key.partition(".")
    own = {head: {rest: 0.004}} if rest else {head: 0.004}
    path = folder_with(tmp_path, service, own)
    with pytest.raises(ConfigError) as err:
        load_service(path, TYPES[service], "cell1")
    text = str(err.value)
    assert str(path) in text and f"$.{key}" in text and f"{CELL_FILE}: {where}" in text, text


def test_the_moved_fields_are_exactly_the_spec_facts_each_service_used_to_hold() -> None:
    assert set(RobotGwConfig.MOVED) == {"cycle_s", "ipoc_per_cycle", "a_max", "rot_a_max"}
    assert set(SafetyConfig.MOVED) == {"walls", "payload", "mount", "ts", "speed_cap", "rot_speed_cap",
                                       "accel_cap", "rot_accel_cap", "horizon_cycles"}
    assert set(ControllerConfig.MOVED) == {"payload", "mount", "model.ts"}
    for kind in (RobotGwConfig, SafetyConfig, ControllerConfig):
        fields = set(kind.__struct_fields__)
        assert not {k.partition(".")[0] for k in kind.MOVED} - {"model"} & fields  # none is still a field


def test_a_spec_for_another_cell_is_refused(tmp_path: Path) -> None:
    path = folder_with(tmp_path, "robot_gw", {})
    assert load_service(path, RobotGwConfig, "cell1").cell.cycle.cycle_s == 0.004
    with pytest.raises(ConfigError, match=r"for cell 'cell1'.*--cell 'cell2'"):
        load_service(path, RobotGwConfig, "cell2")


@pytest.mark.parametrize(("service", "missing", "fragment"), [
    ("safety_walls", "walls", "no walls"), ("safety_walls", "payload", "no payload"),
    ("controller", "payload", "no payload")])
def test_a_spec_without_what_a_service_guards_is_refused(service: str, missing: str, fragment: str,
                                                         tmp_path: Path) -> None:
    spec = yaml.safe_load((CONFIG / CELL_FILE).read_text())
    del spec[missing]
    path = folder_with(tmp_path, service, {}, spec)
    with pytest.raises(ConfigError, match=fragment):
        load_service(path, TYPES[service], "cell1")


@pytest.mark.parametrize(("cell", "own", "fragment"), [
    ({"name": "cell1", "cycle": {"cycle_s": 0.5}}, {}, "$.cycle.cycle_s"),
    ({"name": "cell1", "limits": {"a_max": ".nan"}}, {}, "$.limits.a_max"),
    ({"name": "cell1", "cycles": {}}, {}, "cycles"),
    ({"name": "cell1"}, {"cell": 3}, "$.cell: expected the path"),
    ({"name": "cell1"}, {"cell": "elsewhere.yaml"}, "cannot read"),
])
def test_a_bad_spec_or_reference_is_refused_with_the_file_and_field(cell: dict, own: dict, fragment: str,
                                                                    tmp_path: Path) -> None:
    if cell.get("limits", {}).get("a_max") == ".nan":
        (tmp_path / CELL_FILE).write_text("name: cell1\nlimits: {a_max: .nan}\n")
        path = tmp_path / "robot_gw.yaml"
        path.write_text(yaml.safe_dump(own))
    else:
        path = folder_with(tmp_path, "robot_gw", own, cell)
    with pytest.raises(ConfigError) as err:
        load_service(path, RobotGwConfig, "cell1")
    assert fragment in str(err.value), str(err.value)
    if "cell" not in own:
        assert str(tmp_path / CELL_FILE) in str(err.value)


def test_without_a_file_a_service_gets_the_spec_defaults_and_the_cycle_is_written_once() -> None:
    gw = load_service(None, RobotGwConfig)
    assert gw.cell == CellSpec() and gw.cell.cycle.cycle_s == CellSpec().cycle.cycle_s
    with pytest.raises(ConfigError, match="no walls"):
        load_service(None, SafetyConfig)
    assert issubclass(RobotGwConfig, CellConfig) and not issubclass(SensorGwConfig, CellConfig)
