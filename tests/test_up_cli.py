"""`hrc up`'s refusals: it never runs a real robot on the simulated cell's configuration."""

from __future__ import annotations

import json
import signal
import socket
import time
from pathlib import Path

import pytest
import yaml

from common.procs import free_port
from hrc.cell import plan, up
from tests.procs import alive, children, run, signal_and_collect, start, stop, until_exists

# A start-up floor a loaded 2-core machine meets: with eight parallel workloads, importing `hrc`
# alone took 14-24 s here (matplotlib is imported when the parser is built) and a cell ~60 s
START_FLOOR_S = 180.0


@pytest.mark.parametrize("extra", [
    ["--rsi-bind", "127.0.0.1:49152"],
    ["--sensor", "192.0.2.10"],
    ["--rsi-bind", "127.0.0.1:49152", "--sensor", "192.0.2.10", "--duration", "5"],
])
def test_real_hardware_without_its_own_configs_is_refused(tmp_path: Path, extra: list[str]) -> None:
    res = run("hrc", "up", "--out", str(tmp_path / "run"), *extra, timeout=START_FLOOR_S)
    assert res.returncode == 2
    assert "refusing to start" in res.stderr and "--config-dir" in res.stderr
    assert not (tmp_path / "run" / "logs").exists()  # nothing was started


@pytest.mark.parametrize("bad", ["--kill=nobody@3", "--kill=controller", "--at=soon=true", "--netns=x"])
def test_bad_drill_options_are_refused_by_the_parser(tmp_path: Path, bad: str) -> None:
    res = run("hrc", "up", "--out", str(tmp_path / "run"), bad, timeout=START_FLOOR_S)
    assert res.returncode == 2 and "error: argument" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_cell_cleanly_with_a_summary_and_the_documented_code(
        tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run"
    cell = start("hrc", "up", "--scenario", "drag", "--out", str(out), "--summary", str(out / "s.json"),
                 "--no-plot")
    try:
        assert until_exists(out / "go", cell, START_FLOOR_S), "the cell never started the robot"
        time.sleep(2.0)  # the robot cycles for a while
        kids = children(cell.pid)
        assert len(kids) == 7, kids  # router, sim and the five services
    except AssertionError:
        stop(cell)
        raise
    stdout, stderr = signal_and_collect(cell, sig)
    why = stdout + stderr
    assert cell.returncode == up.EXIT_SIGNAL_BASE + sig, why
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, why
    assert "run summary" in stdout and f"by {sig.name}" in stdout, why
    s = json.loads((out / "s.json").read_text())
    assert s["stopped_by"] == sig.name and s["stopped_while"] == "running", why
    assert s["ran_s"] > 1.0 and s["cycles"] > 0 and s["replied_packets"] > 0, s
    assert s["rsi_timeouts"] == 0, s  # robot_gw went first, after the robot stand-in had stopped
    assert s["recording"] is not None and Path(s["recording"]).exists(), s
    assert alive(kids) == []


def _sim_configs(where: Path) -> Path:
    where.mkdir(parents=True)
    for name, data in plan.sim_config_data(where, "proposed").items():
        (where / f"{name}.yaml").write_text(yaml.safe_dump(data))
    return where


@pytest.mark.slow
def test_a_refused_config_is_not_retried_and_its_message_is_shown(tmp_path: Path) -> None:
    conf = _sim_configs(tmp_path / "conf")
    controller = yaml.safe_load((conf / "controller.yaml").read_text())
    controller["payload"] = {"mass": 40.0, "com": [0.0, 0.0, 0.12]}  # an old file: the payload is the cell's
    (conf / "controller.yaml").write_text(yaml.safe_dump(controller))
    out = tmp_path / "run"
    t0 = time.monotonic()
    res = run("hrc", "up", "--scenario", "drag", "--config-dir", str(conf), "--out", str(out),
              "--summary", str(out / "s.json"), "--no-plot", timeout=120)
    elapsed = time.monotonic() - t0
    print(f"hrc up ended {elapsed:.1f} s after it started (exit {res.returncode})")
    why = res.stdout + res.stderr
    assert res.returncode == up.EXIT_REFUSED, why
    # the service's own words, with the field path, on hrc up's stderr
    line = [ln for ln in res.stderr.splitlines() if "controller refused to start" in ln]
    assert line and "$.payload" in line[0] and "controller.yaml" in line[0] and "cell.yaml" in line[0], why
    s = json.loads((out / "s.json").read_text())
    assert "$.payload" in s["refused"]["controller"], s["refused"]
    assert s["restarts"] == {}, s  # tried once, never again
    assert len([e for e in s["events"] if e.startswith("controller")]) == 1, s["events"]
    assert (out / "logs" / "controller.log").read_text().count("refusing to start") == 1
    assert "services not alive" not in why  # it did not wait for the start-up timeout


@pytest.mark.slow
def test_a_real_robot_and_sensor_run_reports_robot_gws_figures_and_finds_the_recording(
        tmp_path: Path) -> None:
    """The "real" robot and sensor are the stand-ins started apart from hrc up, as third parties."""
    rsi, rdt, http = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM), free_port()
    conf = _sim_configs(tmp_path / "conf")
    spec = yaml.safe_load((conf / "cell.yaml").read_text())
    # the sensor stand-in started apart carries no part: its payload is none (a spec that says 40 kg
    # makes the missing weight a 392 N pull, and the supervisor rightly latches on it)
    spec["payload"] = {**spec["payload"], "mass": 0.0}
    (conf / "cell.yaml").write_text(yaml.safe_dump(spec))
    (conf / "sensor_gw.yaml").write_text(yaml.safe_dump({"rdt_port": rdt, "http_port": http}))
    rec_dir = tmp_path / "elsewhere" / "recordings"  # not under the run dir
    (conf / "recorder.yaml").write_text(yaml.safe_dump({"output_dir": str(rec_dir)}))
    sensor = start("sim.ati", "--rdt-port", str(rdt), "--http-port", str(http), "--rate", "1000",
                   "--noise", "0.2", "0.002")  # a real sensor's numbers are never still
    out = tmp_path / "run"
    cell = start("hrc", "up", "--rsi-bind", f"127.0.0.1:{rsi}", "--sensor", "127.0.0.1",
                 "--config-dir", str(conf), "--duration", "8", "--out", str(out),
                 "--summary", str(out / "s.json"), "--no-plot")
    robot = None
    try:
        deadline = time.monotonic() + START_FLOOR_S
        while not (out / "go").exists() and time.monotonic() < deadline and cell.poll() is None:
            time.sleep(0.1)
        assert (out / "go").exists(), "the cell never came up"
        # the robot runs until hrc up ends the run (one that stops sending before the end is a
        # problem of its own, rsi_stopped, and exit 1): then robot_gw is gone and it times out
        robot = start("sim.kuka", "--gateway", f"127.0.0.1:{rsi}", "--duration", "60", "--poscorr-mm", "500")
        stdout, stderr = cell.communicate(timeout=120)
    finally:
        for p in (cell, sensor):
            stop(p)
        robot_out = stop(robot)[1] if robot is not None else ""
    why = stdout + stderr + robot_out
    s = json.loads((out / "s.json").read_text())
    print(s["problems"])
    assert s["cycles_source"] == "robot_gw" and s["cycles"] == s["replied_packets"] > 300, why
    assert s["rsi_timeouts"] is None and s["late_replies"] is None, s  # nothing here measured them
    assert "not measured" in stdout, why
    assert cell.returncode == up.EXIT_OK, why
    assert s["recorder_dir"] == str(rec_dir.resolve()), s
    assert s["recording"] is not None and Path(s["recording"]).parent == rec_dir.resolve(), s


@pytest.mark.slow
def test_ctrl_c_while_the_cell_starts_stops_it_with_a_summary_and_no_process_left(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cell = start("hrc", "up", "--scenario", "drag", "--out", str(out), "--summary", str(out / "s.json"),
                 "--no-plot")
    try:
        assert until_exists(out / "logs" / "robot_gw.log", cell, START_FLOOR_S, every_s=0.02), \
            "hrc up never started the services"
        kids = children(cell.pid)
    except AssertionError:
        stop(cell)
        raise
    stdout, stderr = signal_and_collect(cell, signal.SIGINT)
    why = stdout + stderr
    assert cell.returncode == up.EXIT_SIGNAL_BASE + signal.SIGINT, why
    assert "Traceback" not in stderr, why
    s = json.loads((out / "s.json").read_text())
    assert s["stopped_by"] == "SIGINT" and s["ran_s"] is None, s  # the robot never started
    assert not (out / "go").exists()
    assert alive(kids) == []
