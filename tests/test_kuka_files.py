"""``hrc kuka-files``: the robot-side files say what robot_gw is configured with, robot_gw's own RSI
config parser reads them back to the same reply, the KUKA stand-in runs from them (its own reader,
sim/rsi_config.py), and bad inputs are refused with the field's path.

The end-to-end test runs robot_gw as a process with the generated RSI_EthernetConfig.xml and the stand-in
from the same file, over loopback UDP, with a test supervisor that approves a small step every cycle.
"""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import msgspec
import pytest
import yaml
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.cell import CELL_FILE, load_service
from common.messages import Keys
from common.procs import free_port
from hrc.cell import kuka_files
from hrc.cli import main as hrc_main
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.rsi import parse_rsi_config
from services.robot_gw.shell import make_encoder
from sim.rsi_config import RsiConfigError, read_rsi_config
from tests import procs
from tests.conftest import REPO
from tests.test_robot_gw_e2e import DELTA_RSI_X_MM, FakeSupervisor, assert_cycle_ran, wait_token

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
    assert read_rsi_config(kuka_files.render_ethernet_config(side)).timeout == 50


def test_the_stand_ins_reader_and_robot_gws_parser_read_the_same_file_alike(tmp_path: Path) -> None:
    path = config_dir(tmp_path, {"sen_type": "HrcTest", "correction_tag": "Korr", "extras": EXTRAS})
    text = kuka_files.render_ethernet_config(side_of(load_service(path, RobotGwConfig), timeout_cycles=42))
    ours, theirs = read_rsi_config(text), parse_rsi_config(text)
    assert (ours.ip, ours.port, ours.sen_type, ours.correction_tag, ours.send_tags) == \
        (theirs.ip, theirs.port, theirs.sen_type, theirs.correction_tag, theirs.send_tags)
    assert ours.correction_holdon is False and ours.timeout == 42
    opts = ours.kuka_options()
    assert opts["gateway"] == ("192.168.10.25", 49152) and opts["send_rsol"] and not opts["send_aipos"]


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


# -- the stand-in's reader: property tests ---------------------------------------------------------
SHIPPED = load_service(DEPLOY_CONFIG / "robot_gw.yaml", RobotGwConfig)


def _generated(sen_type: str = "ImFree", port: int = 49152, timeout: int = 100) -> str:
    cfg = msgspec.structs.replace(SHIPPED, sen_type=sen_type)
    return kuka_files.render_ethernet_config(side_of(cfg, f"10.1.2.3:{port}", timeout_cycles=timeout))


GOOD = _generated().encode()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_a_mutated_file_is_read_or_refused_with_a_reason_never_an_exception(data: st.DataObject) -> None:
    raw = bytearray(GOOD)
    for _ in range(data.draw(st.integers(1, 6))):
        op = data.draw(st.sampled_from(["flip", "cut", "insert", "delete"]))
        i = data.draw(st.integers(0, max(0, len(raw) - 1)))
        if op == "flip" and raw:
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "cut":
            del raw[i:]
        elif op == "insert":
            raw[i:i] = data.draw(st.sampled_from([b"<", b">", b"&", b"<!DOCTYPE x>", b"<![CDATA[x]]>", b"--",
                                                  b'"', b"<ELEMENT/>", b"\xff", b"</ROOT>", b"&lt;", b" "]))
        elif raw:
            del raw[i:i + data.draw(st.integers(1, 40))]
    try:
        rc = read_rsi_config(bytes(raw))
    except RsiConfigError as exc:
        assert str(exc)  # a reason, never an empty message
    else:
        assert rc.correction_tag and 0 < rc.port < 65536 and rc.sen_type


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=400))
def test_any_text_is_read_or_refused_with_a_reason(text: str) -> None:
    try:
        rc = read_rsi_config(text)
    except RsiConfigError as exc:
        assert str(exc)
    else:
        assert rc.correction_tag and 0 < rc.port < 65536


@settings(max_examples=100, deadline=None)
@given(st.from_regex(r"[A-Za-z0-9_\-]{1,20}", fullmatch=True), st.integers(1, 65535), st.integers(1, 10000))
def test_what_kuka_files_writes_the_stand_in_reads_back(sen_type: str, port: int, timeout: int) -> None:
    rc = read_rsi_config(_generated(sen_type, port, timeout))
    assert (rc.sen_type, rc.port, rc.timeout, rc.ip, rc.correction_tag) == \
        (sen_type, port, timeout, "10.1.2.3", "RKorr")
    assert not rc.correction_holdon


def test_the_stand_ins_reader_refuses_what_a_robot_would_not_run() -> None:
    text = GOOD.decode()
    cases = {
        "<!DOCTYPE r [<!ENTITY x 'y'>]>" + text: "DTD",
        text.replace("<SENTYPE>ImFree</SENTYPE>", "<SENTYPE></SENTYPE>"): "SENTYPE is empty",
        text.replace("<PORT>49152</PORT>", "<PORT>70000</PORT>"): "PORT",
        text.replace("<IP_NUMBER>10.1.2.3</IP_NUMBER>", "<IP_NUMBER>robot</IP_NUMBER>"): "IP_NUMBER",
        text.replace("<ONLYSEND>FALSE", "<ONLYSEND>TRUE"): "ONLYSEND",
        text.replace('TAG="RKorr.C"', 'TAG="RKorr.Q"'): "X Y Z A B C",
        text.replace('INDX="1" HOLDON="0"', 'INDX="1" HOLDON="2"'): "HOLDON",
        text.replace("</ROOT>", ""): "never closed",
        text.replace("ImFree", "Im&bogus;"): "entity",
    }
    for bad, words in cases.items():
        with pytest.raises(RsiConfigError, match=words):
            read_rsi_config(bad)
    holding = read_rsi_config(text.replace('"RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="0"',
                                           '"RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1"'))
    assert holding.correction_holdon and holding.kuka_options()["holdon"] is True


# -- end to end: robot_gw and the stand-in, both from the generated files ----------------------------
RUN_S = 1.5
STARTUP_TIMEOUT_S = 60.0


@pytest.mark.slow
def test_robot_gw_and_the_stand_in_run_from_the_generated_files(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session, tmp_path: Path) -> None:
    port = free_port(socket.SOCK_DGRAM)
    cfg = config_dir(tmp_path / "cfg", {"sen_type": "HrcTest", "extras": EXTRAS,
                                        "rsi_bind": f"127.0.0.1:{port}", "realtime": False}, {"name": cell})
    out = tmp_path / "robot"
    res = procs.run("hrc", "kuka-files", "--out", str(out), "--robot-gw-config", str(cfg), "--cell", cell,
                    timeout=120)
    assert res.returncode == 0, res.stderr
    xml = out / "RSI_EthernetConfig.xml"
    gw = procs.start("services.robot_gw", "--cell", cell, "--connect", zenoh_endpoint, "--config", str(cfg),
                     "--rsi-config", str(xml))
    sup = None
    try:
        wait_token(zenoh_hub, Keys(cell).alive("robot_gw"), timeout=STARTUP_TIMEOUT_S)
        sup = FakeSupervisor(zenoh_hub, cell, "answer")
        time.sleep(0.3)
        report = tmp_path / "kuka.json"
        robot = procs.run("sim.kuka", "--rsi-config", str(xml), "--duration", str(RUN_S), "--no-realtime",
                          "--poscorr-mm", "500", "--report", str(report), timeout=RUN_S + 60)
        rep = json.loads(report.read_text())
    finally:
        if sup is not None:
            sup.close()
        code, _gw_out, gw_err = procs.stop(gw)
    text = robot.stdout + robot.stderr
    print(text)
    assert code == 0, gw_err[-2000:]
    assert '"sen_type": "HrcTest"' in gw_err  # robot_gw's ready line: SENTYPE taken from the file
    assert_cycle_ran(robot.returncode, rep, text, RUN_S)  # no wrong Sen Type, no malformed reply, no timeout
    assert rep["replies_ok"] >= 0.25 * RUN_S / 0.004, text
    # the approved 0.02 mm steps reached the robot through the file's correction element
    assert rep["nonzero_corrections"] > 0, text
    assert rep["total_correction"][0] == pytest.approx(rep["nonzero_corrections"] * DELTA_RSI_X_MM, abs=1e-6)


def test_the_stand_in_takes_the_timeout_from_the_file(tmp_path: Path) -> None:
    port = free_port(socket.SOCK_DGRAM)  # nobody listens: every cycle is late
    cfg = config_dir(tmp_path / "cfg", {"rsi_bind": f"127.0.0.1:{port}"})
    code, _out, err = generate(tmp_path / "robot", "--robot-gw-config", str(cfg), "--timeout", "9")
    assert code == 0, err
    report = tmp_path / "kuka.json"
    res = procs.run("sim.kuka", "--rsi-config", str(tmp_path / "robot" / "RSI_EthernetConfig.xml"),
                    "--duration", "10", "--no-realtime", "--report", str(report), timeout=60)
    rep = json.loads(report.read_text())
    assert res.returncode == 3, res.stdout + res.stderr  # RSI timeout
    assert rep["max_consecutive_late"] == 9 and "9 late cycles in a row" in rep["error"]
