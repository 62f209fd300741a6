"""``hrc kuka-files``: the robot-side files say what robot_gw is configured with, robot_gw's own RSI
config parser reads them back to the same reply, and bad inputs are refused with the field's path.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
import yaml

from common.cell import CELL_FILE, load_service
from hrc import kuka_files
from hrc.cli import main as hrc_main
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.rsi import parse_rsi_config
from services.robot_gw.shell import make_encoder
from tests.conftest import REPO

DEPLOY_CONFIG = REPO / "deploy" / "config"
EXTRAS = [{"tag": "Stop", "text": "0"}, {"tag": "DiO", "attributes": {"A1": "0", "A2": "0"}}]


def config_dir(tmp: Path, own: dict, cell: dict | None = None) -> Path:
    """A robot_gw.yaml (``own``, naming cell.yaml beside it) and the shipped cell spec (or ``cell``)."""
    tmp.mkdir(parents=True, exist_ok=True)
    spec = yaml.safe_load((DEPLOY_CONFIG / CELL_FILE).read_text())
    spec.update(cell or {})
    (tmp / CELL_FILE).write_text(yaml.safe_dump(spec))
    path = tmp / "robot_gw.yaml"
    path.write_text(yaml.safe_dump({"cell": CELL_FILE, **own}))
    return path


def side_of(cfg: RobotGwConfig, bind: str = "192.168.10.25:49152", **kw: object) -> kuka_files.RobotSide:
    return kuka_files.robot_side(cfg, rsi_bind=bind, bind_source="--rsi-bind", spec_source="cell.yaml",
                                 config_source="robot_gw.yaml", **kw)  # type: ignore[arg-type]


def generate(out: Path, *args: str) -> tuple[int, str, str]:
    """``hrc kuka-files --out OUT ARGS`` in this process: (exit code, stdout, stderr)."""
    import contextlib
    import io

    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        code = hrc_main(["kuka-files", "--out", str(out), *args])
    return code, o.getvalue(), e.getvalue()


# -- what the files say ---------------------------------------------------------------------------
def test_the_shipped_config_gives_files_robot_gw_reads_back_as_its_own_settings(tmp_path: Path) -> None:
    code, _out, err = generate(tmp_path, "--robot-gw-config", str(DEPLOY_CONFIG / "robot_gw.yaml"),
                               "--rsi-bind", "192.168.10.25:49152")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == \
        ["README.md", "RSI_EthernetConfig.xml", "hrc_handguide.src"]
    cfg = load_service(DEPLOY_CONFIG / "robot_gw.yaml", RobotGwConfig)
    rc = parse_rsi_config((tmp_path / "RSI_EthernetConfig.xml").read_bytes())  # refuses HOLDON other than 0
    assert (rc.sen_type, rc.correction_tag, rc.extras) == (cfg.sen_type, cfg.correction_tag, ())
    assert (rc.ip, rc.port, rc.holdon) == ("192.168.10.25", 49152, ())
    assert rc.send_tags == ("DEF_RIst", "DEF_RSol", "DEF_Delay")
    krl = (tmp_path / "hrc_handguide.src").read_text()
    assert "RSI_ON(#RELATIVE, #IPO_FAST)" in krl and "RSI_MOVECORR()" in krl
    assert 'RSI_CREATE("hrc_handguide.rsix", CONTID, TRUE)' in krl
    assert "X 800.0 .. 1600.0 mm" in krl  # the spec's outer x walls: 0.9 - 0.1 .. 1.5 + 0.1 m
    readme = (tmp_path / "README.md").read_text()
    assert "192.168.10.25:49152" in readme and r"C:\KRC\ROBOTER\Config\User\Common\SensorInterface" in readme


def test_with_extras_robot_gw_replies_the_same_with_the_file_as_without_it(tmp_path: Path) -> None:
    path = config_dir(tmp_path / "cfg", {"sen_type": "HrcTest", "extras": EXTRAS})
    code, _out, err = generate(tmp_path / "out", "--robot-gw-config", str(path),
                               "--rsi-bind", "10.0.0.5:50000")
    assert code == 0, err
    xml = tmp_path / "out" / "RSI_EthernetConfig.xml"
    rc = parse_rsi_config(xml.read_bytes())
    assert rc.holdon == () and rc.sen_type == "HrcTest" and rc.correction_tag == "RKorr"
    assert rc.extras == ("<Stop>0</Stop>", '<DiO A1="0" A2="0"/>')
    cfg = load_service(path, RobotGwConfig)
    own = make_encoder(cfg)  # from its config's sen_type, correction_tag, extras
    from_file = make_encoder(msgspec.structs.replace(cfg, rsi_config=str(xml), sen_type="Other", extras=()))
    assert from_file.hold("123") == own.hold("123")
    assert from_file.encode((0.01, 0, 0, 0, 0, -0.002), "7") == own.encode((0.01, 0, 0, 0, 0, -0.002), "7")
    assert b"<Stop>0</Stop>" in own.hold("1")
    assert "STOP" in (tmp_path / "out" / "hrc_handguide.src").read_text()


@pytest.mark.parametrize(("cycle_s", "mode"), [(0.004, "#IPO_FAST"), (0.012, "#IPO")])
def test_the_program_runs_rsi_at_the_spec_cycle(cycle_s: float, mode: str, tmp_path: Path) -> None:
    ms = round(cycle_s * 1000)
    path = config_dir(tmp_path, {}, {"cycle": {"cycle_s": cycle_s, "ipoc_per_cycle": ms}})
    side = side_of(load_service(path, RobotGwConfig), timeout_cycles=50)
    krl = kuka_files.render_krl(side)
    assert f"ret = RSI_ON(#RELATIVE, {mode})" in krl
    assert f"Timeout 50 ({50 * cycle_s:.2f} s at {ms} ms)" in krl
    assert "Timeout 50:" in kuka_files.render_ethernet_config(side)


# -- refusals -------------------------------------------------------------------------------------
REFUSED = {
    "cycle_not_rsi": ({}, {"cycle": {"cycle_s": 0.005, "ipoc_per_cycle": 5}}, [], "$.cycle.cycle_s"),
    "simulator_ipoc": ({}, {"cycle": {"cycle_s": 0.004, "ipoc_per_cycle": 1}}, [], "$.cycle.ipoc_per_cycle"),
    "bad_type": ({"decimals": "four"}, None, [], "$.decimals"),
    "unknown_field": ({"sen_typ": "X"}, None, [], "unknown field `sen_typ`"),
    "moved_field": ({"cycle_s": 0.004}, None, [], "$.cycle_s"),
    "extra_not_zero": ({"extras": [{"tag": "Stop", "text": "1"}]}, None, [], "$.extras[0].text"),
    "extra_string": ({"extras": [{"tag": "Msg", "text": "hello"}]}, None, [], "$.extras[0].text"),
    "bind_every_address": ({"rsi_bind": "0.0.0.0:49152"}, None, [], "$.rsi_bind"),
    "bind_host_name": ({}, None, ["--rsi-bind", "robot-gw.local:49152"], "--rsi-bind"),
    "other_cell": ({}, {"name": "cell2"}, ["--cell", "cell1"], "$.cell.name"),
    "bad_timeout": ({}, None, ["--timeout", "0"], "--timeout"),
    "bad_program": ({}, None, ["--program", "1st"], "--program"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_bad_inputs_are_refused_with_the_field_path(case: str, tmp_path: Path) -> None:
    own, cell, args, path_in_message = REFUSED[case]
    cfg = config_dir(tmp_path / "cfg", own, cell)
    code, out, err = generate(tmp_path / "out", "--robot-gw-config", str(cfg), *args)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hrc kuka-files: refusing to start: "), err
    assert path_in_message in lines[0], err
    assert not (tmp_path / "out" / "RSI_EthernetConfig.xml").exists()


def test_a_missing_file_or_no_input_is_refused_in_one_line(tmp_path: Path) -> None:
    for args, words in ((["--robot-gw-config", str(tmp_path / "nope.yaml")], "nope.yaml: cannot read"),
                        ([], "give --robot-gw-config"),
                        (["--cell-spec", str(tmp_path / "nope.yaml")], "nope.yaml: cannot read")):
        code, _out, err = generate(tmp_path / "out", *args)
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_a_cell_spec_other_than_the_one_robot_gw_names_is_refused(tmp_path: Path) -> None:
    cfg = config_dir(tmp_path / "a", {})
    config_dir(tmp_path / "b", {}, {"limits": {"a_max": 1.0}})
    code, _out, err = generate(tmp_path / "out", "--robot-gw-config", str(cfg),
                               "--cell-spec", str(tmp_path / "b" / CELL_FILE))
    assert code == 2 and "--cell-spec" in err and "not the cell spec robot_gw's config names" in err


