"""``hrc check DIR``: the shipped deployment and a generated ``hrc up`` run directory pass; broken copies of
deploy/ fail with exit 2 and a line naming the file and the field; no input gives a traceback."""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.messages import SERVICES
from hrc import zenohcfg
from hrc.cell import check as chk
from hrc.cell import up
from hrc.cli import build_parser
from hrc.cli import main as hrc_main
from tests import procs
from tests.conftest import REPO

DEPLOY = REPO / "deploy"


def run_check(path: Path, *args: str) -> tuple[int, str]:
    """``hrc check PATH`` in this process: (exit code, what it printed)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = hrc_main(["check", str(path), *args])
    return code, out.getvalue()


def copy_deploy(tmp: Path) -> Path:
    """A copy of deploy/ (links kept as links), without any PKI a developer made in the checkout."""
    dst = tmp / "deploy"
    shutil.copytree(DEPLOY, dst, symlinks=True, ignore=shutil.ignore_patterns("pki", ".env"))
    return dst


def make_pki(d: Path) -> None:
    """Empty stand-ins for every certificate and key the Zenoh configs name (only existence is checked)."""
    pki = d / "pki"
    pki.mkdir()
    (pki / "ca.pem").write_text("")
    for ident in zenohcfg.IDENTITIES:
        for name in (ident, zenohcfg.server_cn(ident)):  # client and server certificates
            (pki / f"{name}.pem").write_text("")
            (pki / f"{name}.key").write_text("")


def test_the_shipped_deployment_would_start(tmp_path: Path) -> None:
    report = chk.check(copy_deploy(tmp_path))
    assert report.errors == [], "\n".join(f.line() for f in report.errors)
    by_name = {(Path(s.source.split(" ")[0]).name, s.name): dict(s.settings) for s in report.starts}
    for s in SERVICES:
        got = by_name[("docker-compose.yml", s)]
        assert got["runs"] == s and got["identity"] == s and got["cell"] == "cell1", got
        assert got["connect"] == "tls/127.0.0.1:7447" and got["listen"].startswith("tls/127.0.0.1:745"), got
    for s in ("controller", "safety_walls", "robot_gw"):
        got = by_name[("docker-compose.yml", s)]
        assert (got["cycle"], got["payload"], got["walls"]) == ("4 ms (IPOC +4)", "40 kg", "yes"), got
    assert by_name[("docker-compose.yml", "router")]["identity"] == "router"
    assert by_name[("compose.safety-host.yml", "safety_walls")]["identity"] == "safety_walls"
    assert by_name[("compose.monitor-host.yml", "monitor")]["identity"] == "monitor"
    notes = [f.line() for f in report.findings if f.level == "note"]
    assert any("pki: does not exist" in n and "not checked" in n for n in notes), notes  # said, not hidden
    assert any("HRC_ROUTER_HOST is not set" in n for n in notes), notes


def test_the_shipped_deployment_with_its_certificates_and_variables_set(tmp_path: Path) -> None:
    d = copy_deploy(tmp_path)
    make_pki(d)
    env = {"HRC_ROUTER_HOST": "10.0.0.2", "HRC_CELL_IP": "10.0.0.3"}
    report = chk.check(d, env)
    assert report.errors == [] and [f for f in report.findings if f.level == "note"] == [], report.findings
    start = {s.name: dict(s.settings) for s in report.starts if "safety-host" in s.source}
    assert start["safety_walls"]["connect"] == "tls/10.0.0.2:7447"


def test_the_command_prints_what_would_start_and_exits_0() -> None:
    res = procs.run("hrc", "check", str(DEPLOY), timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "robot_gw" in res.stdout and "identity robot_gw" in res.stdout and "no errors" in res.stdout
    assert res.stderr == ""


def test_an_hrc_up_run_directory_would_start(tmp_path: Path) -> None:
    args = build_parser().parse_args(["up", "--out", str(tmp_path / "run"), "--cell", "cellq"])
    prepared = up.prepare(args)  # the run's configs, certificates and Zenoh files; nothing started
    assert not isinstance(prepared, int), "hrc up could not prepare its run directory"
    code, out = run_check(tmp_path / "run")
    assert code == 0, out
    for s in SERVICES:
        assert re.search(rf"^  {s} +runs {s}; cell cellq; .*identity {s};", out, re.MULTILINE), out
    assert re.search(r"^  router +runs zenoh router; identity router", out, re.MULTILINE), out


# -- broken copies --------------------------------------------------------------------------------
def edit_yaml(rel: str, change: Callable[[dict], None]) -> Callable[[Path], None]:
    def apply(d: Path) -> None:
        p = d / rel
        data = yaml.safe_load(p.read_text()) or {}
        change(data)
        p.write_text(yaml.safe_dump(data))
    return apply


def replace(rel: str, old: str, new: str) -> Callable[[Path], None]:
    def apply(d: Path) -> None:
        p = d / rel
        text = p.read_text()
        assert old in text, (rel, old)
        p.write_text(text.replace(old, new, 1))
    return apply


def delete(rel: str) -> Callable[[Path], None]:
    return lambda d: (d / rel).unlink()


def with_pki_but(missing: str) -> Callable[[Path], None]:
    def apply(d: Path) -> None:
        make_pki(d)
        (d / "pki" / missing).unlink()
    return apply


BROKEN: dict[str, tuple[Callable[[Path], None], list[str]]] = {
    "bad_field_type": (edit_yaml("config/robot_gw.yaml", lambda y: y.update(wait_budget="fast")),
                       ["config/robot_gw.yaml", "$.wait_budget"]),
    "unknown_field": (edit_yaml("config/controller.yaml", lambda y: y.update(dampling=3)),
                      ["config/controller.yaml", "unknown field `dampling`"]),
    "cell_wide_field_in_a_service": (edit_yaml("config/safety_walls.yaml", lambda y: y.update(walls={})),
                                     ["config/safety_walls.yaml", "$.walls", "cell spec"]),
    "bad_field_in_the_spec": (edit_yaml("config/cell.yaml", lambda y: y["limits"].update(a_max=-1)),
                              ["config/cell.yaml", "$.limits.a_max"]),
    "missing_cell_spec": (delete("config/cell.yaml"), ["config/cell.yaml: cannot read"]),
    "spec_of_another_cell": (edit_yaml("config/cell.yaml", lambda y: y.update(name="cell2")),
                             ["config/robot_gw.yaml", "$.cell.name", "'cell2'"]),
    "malformed_yaml": (replace("config/robot_gw.yaml", "cell: cell.yaml", "cell: [cell.yaml"),
                       ["config/robot_gw.yaml", "not valid YAML"]),
    "malformed_json5": (replace("zenoh/controller.json5", '"mode": "peer"', '"mode": "peer",,'),
                        ["zenoh/controller.json5", "not a usable Zenoh config: line"]),
    "zenoh_file_of_another_identity": (lambda d: shutil.copy(d / "zenoh/robot_gw.json5",
                                                             d / "zenoh/controller.json5"),
                                       ["zenoh/controller.json5", "user is 'robot_gw', not 'controller'"]),
    "acl_off": (replace("zenoh/robot_gw.json5", '"enabled": true', '"enabled": false'),
                ["zenoh/robot_gw.json5", "access_control.enabled"]),
    "missing_certificate_file": (with_pki_but("robot_gw.key"),
                                 ["zenoh/robot_gw.json5", "connect_private_key",
                                  "pki/robot_gw.key does not exist"]),
    "missing_dictionary": (delete("zenoh/cell-users.txt"),
                           ["zenoh/robot_gw.json5", "dictionary_file", "cell-users.txt does not exist"]),
    "wrong_password_in_a_dictionary": (replace("zenoh/router-users.txt", "robot_gw:dev-robot_gw-not-secret",
                                               "robot_gw:guess"),
                                       ["zenoh/router-users.txt", "the password for robot_gw is not the one",
                                        "zenoh/robot_gw.json5 gives"]),
    "identity_missing_from_a_dictionary": (replace("zenoh/cell-users.txt",
                                                   "controller:dev-controller-not-secret\n", ""),
                                           ["zenoh/cell-users.txt", "no entry for controller"]),
    "compose_names_a_missing_config": (replace("docker-compose.yml", "/etc/hrc/config/recorder.yaml",
                                               "/etc/hrc/config/recorders.yaml"),
                                       ["docker-compose.yml", "services.recorder", "--config",
                                        "config/recorders.yaml does not exist"]),
    "compose_names_an_unmounted_path": (replace("docker-compose.yml", "/etc/hrc/zenoh/controller.json5",
                                                "/opt/controller.json5"),
                                        ["docker-compose.yml", "services.controller",
                                         "--zenoh /opt/controller.json5",
                                         "not under any folder the container mounts"]),
    "malformed_compose": (replace("compose.safety-host.yml", "services:", "services: ["),
                          ["compose.safety-host.yml", "not valid YAML"]),
    "rsi_config_on_another_port": (
        lambda d: ((d / "config" / "rsi.xml").write_text(RSI_ON_OTHER_PORT),
                   edit_yaml("config/robot_gw.yaml",
                             lambda y: y.update(rsi_config="/etc/hrc/config/rsi.xml"))(d)),
        ["services.robot_gw", "rsi_config /etc/hrc/config/rsi.xml", "PORT 50000"]),
}
RSI_ON_OTHER_PORT = """<ROOT><CONFIG><IP_NUMBER>192.168.1.25</IP_NUMBER><PORT>50000</PORT>
<SENTYPE>ImFree</SENTYPE><ONLYSEND>FALSE</ONLYSEND></CONFIG><SEND><ELEMENTS>
<ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL"/></ELEMENTS></SEND><RECEIVE><ELEMENTS>""" + "".join(
    f'<ELEMENT TAG="RKorr.{k}" TYPE="DOUBLE" INDX="{i + 1}" HOLDON="0"/>' for i, k in enumerate("XYZABC")
) + "</ELEMENTS></RECEIVE></ROOT>\n"


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_copy_is_refused_with_the_file_and_field(case: str, tmp_path: Path) -> None:
    d = copy_deploy(tmp_path)
    breakage, words = BROKEN[case]
    breakage(d)
    code, out = run_check(d)
    assert code == 2, out
    errors = [line for line in out.splitlines() if line.startswith("error: ")]
    assert any(all(w in line for w in words) for line in errors), out
    assert out.splitlines()[-1].startswith(f"hrc check: {d}: ") and "would not start" in out.splitlines()[-1]
    assert "Traceback" not in out


def test_every_bad_field_of_a_file_is_named_not_only_the_first(tmp_path: Path) -> None:
    d = copy_deploy(tmp_path)
    edit_yaml("config/robot_gw.yaml", lambda y: y.update(wait_budget="fast", decimals=99, bogus=1,
                                                         cycle_s=0.004))(d)
    edit_yaml("config/cell.yaml", lambda y: (y["limits"].update(speed="quick"), y.update(colour="red")))(d)
    code, out = run_check(d)
    assert code == 2
    gw = [line for line in out.splitlines() if "config/robot_gw.yaml" in line and line.startswith("error")]
    for field in ("$.cycle_s", "$.wait_budget", "$.decimals", "unknown field `bogus`"):
        assert sum(field in line for line in gw) == 1, (field, out)
    spec = [line for line in out.splitlines() if line.startswith("error") and "config/cell.yaml:" in line]
    assert any("$.limits.speed" in line for line in spec) and any("`colour`" in line for line in spec), out


def test_another_spec_for_one_service_is_named(tmp_path: Path) -> None:
    d = copy_deploy(tmp_path)
    other = d / "config" / "cell-b.yaml"
    spec = yaml.safe_load((d / "config" / "cell.yaml").read_text())
    spec["limits"]["speed"] = 0.1
    other.write_text(yaml.safe_dump(spec))
    edit_yaml("config/safety_walls.yaml", lambda y: y.update(cell="cell-b.yaml"))(d)
    code, out = run_check(d)
    assert code == 2 and "runs another cell spec" in out and "differ in limits" in out, out


@pytest.mark.parametrize("what", ["missing", "empty", "a_file"])
def test_no_deployment_gives_one_clear_line(what: str, tmp_path: Path) -> None:
    target = tmp_path / "x"
    if what == "empty":
        target.mkdir()
    elif what == "a_file":
        target.write_text("hello")
    code, out = run_check(target)
    assert code == 2
    lines = out.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"error: {target}: "), out


def test_no_traceback_for_broken_input_as_a_process(tmp_path: Path) -> None:
    d = copy_deploy(tmp_path)
    BROKEN["malformed_json5"][0](d)
    BROKEN["bad_field_type"][0](d)
    (d / "compose.extra.yml").write_text("services: 7\n")
    res = procs.run("hrc", "check", str(d), timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stdout + res.stderr and res.stderr == ""
    assert "compose.extra.yml: services: no services mapping" in res.stdout


MUTABLE = ("config/robot_gw.yaml", "config/cell.yaml", "config/controller.yaml", "config/recorder.yaml",
           "docker-compose.yml", "compose.safety-host.yml", "zenoh/robot_gw.json5", "zenoh/router-users.txt")
INSERTS = [b"[", b"{", b":", b"\n  - ", b"\xff", b"&a ", b"*a", b"!!python/object:x", b'"', b"${X:?", b"$",
           b"\t", b"null", b"1e999", b".nan", b"&x [*x]", b"'"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_mutated_deployment_is_checked_without_an_exception(data: st.DataObject, tmp_path: Path) -> None:
    with tempfile.TemporaryDirectory(dir=tmp_path) as tmp:
        check_mutated(data, Path(tmp) / "deploy")


def check_mutated(data: st.DataObject, d: Path) -> None:
    shutil.copytree(DEPLOY, d, symlinks=True, ignore=shutil.ignore_patterns("pki", ".env"))
    f = d / data.draw(st.sampled_from(MUTABLE))
    raw = bytearray(f.read_bytes())
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, max(0, len(raw) - 1)))
        op = data.draw(st.sampled_from(["flip", "cut", "insert", "delete"]))
        if op == "flip" and raw:
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "cut":
            del raw[i:]
        elif op == "insert":
            raw[i:i] = data.draw(st.sampled_from(INSERTS))
        elif raw:
            del raw[i:i + data.draw(st.integers(1, 40))]
    f.write_bytes(bytes(raw))
    report = chk.check(d)  # never raises: every problem is a finding
    text = chk.render(report)
    assert text.splitlines()[-1].startswith(f"hrc check: {d}: ")
    assert all(f.reason for f in report.findings)


# -- the pure parts ---------------------------------------------------------------------------------
def test_compose_interpolation() -> None:
    missing: dict[str, str] = {}
    env = {"SET": "v", "EMPTY": ""}
    text = "${SET:-d} ${UNSET:-d} ${EMPTY:-d} ${EMPTY-d} $SET $$X"
    assert chk.interpolate(text, env, missing) == "v d d  v $X"
    assert chk.interpolate("tls/${HOST:?set HOST}:7447", env, missing) == "tls/<HOST>:7447"
    assert missing == {"HOST": "set HOST"}


def test_the_top_level_field_of_a_loader_message() -> None:
    assert chk.top_key("f: Expected `float`, got `str` - at `$.limits.speed`") == "limits"
    assert chk.top_key("f: Object contains unknown field `bogus`") == "bogus"
    assert chk.top_key("f: Object contains unknown field `x` - at `$.walls`") == "walls"
    assert chk.top_key("f: $.cycle_s: a cell-wide fact") == "cycle_s"
    assert chk.top_key("f: the cell spec has no payload - at `$`") is None


def test_zenohs_errors_become_one_line(tmp_path: Path) -> None:
    import zenoh

    for text, words in (('{ mode: "peer", bogus: 1 }', "line 1, column"), ("{ mode: ", "line 1, column 9")):
        f = tmp_path / "z.json5"
        f.write_text(text)
        with pytest.raises(zenoh.ZError) as exc:
            zenoh.Config.from_file(str(f))
        line = chk.zenoh_error(exc.value)
        assert words in line and "\n" not in line and ".rs:" not in line, line
