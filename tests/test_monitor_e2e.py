"""`hrc monitor` from "another host": a read-only client that sees the running cell's state."""

from __future__ import annotations

import json
import math
import re
import subprocess
import time
from pathlib import Path

import pytest

from common.messages import SERVICES, Intention
from common.procs import free_port
from core.vectors import AXES
from hrc.tools import monitor as hrc_monitor
from tests.procs import alive, children, run, start, stop, until_exists

pytestmark = pytest.mark.slow

# A start-up floor a loaded 2-core machine meets: with eight parallel workloads, importing `hrc`
# alone took 14-24 s here (matplotlib is imported when the parser is built) and a cell ~60 s
START_FLOOR_S = 180.0


def test_monitor_once_json_sees_every_service_and_the_cycle_rate(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    tls = endpoint.replace("tcp/", "tls/")
    out = tmp_path / "run"
    # a long soak (push, release, reverse rounds), stopped by the test once the monitors are done: a
    # monitor that starts slowly on a loaded machine still finds the cell running
    cell = start("hrc", "up", "--scenario", "soak", "--duration", "300", "--out", str(out),
                 "--router-listen", endpoint, "--quiet", "--no-plot")
    monitor = str(out / "zenoh" / "monitor.json5")
    wrong_pw = tmp_path / "wrong-password.json5"
    try:
        deadline = time.time() + START_FLOOR_S
        while not (out / "go").exists() and time.time() < deadline and cell.poll() is None:
            time.sleep(0.1)
        assert (out / "go").exists(), "the cell never started the robot"
        time.sleep(1.5)
        # the cell's links are TLS with passwords: the monitor uses its own identity (read-only)
        res = run("hrc", "monitor", "--connect", tls, "--cell", "cell1", "--zenoh", monitor,
                  "--once", "--json", "--window", "2", timeout=START_FLOOR_S)
        wrong_cell = run("hrc", "monitor", "--connect", tls, "--cell", "nosuchcell", "--zenoh", monitor,
                         "--once", "--json", "--window", "1", timeout=START_FLOOR_S)
        text = Path(monitor).read_text()
        assert '"password"' in text
        wrong_pw.write_text(re.sub(r'"password":\s*"[^"]*"', '"password": "not-the-password"', text))
        refused = {
            "plain tcp": run("hrc", "monitor", "--connect", endpoint, "--zenoh", monitor, "--once",
                             "--window", "1", timeout=START_FLOOR_S),
            "no credentials": run("hrc", "monitor", "--connect", tls, "--once", "--window", "1",
                                  timeout=START_FLOOR_S),
            "wrong password": run("hrc", "monitor", "--connect", tls, "--zenoh", str(wrong_pw), "--once",
                                  "--window", "1", timeout=START_FLOOR_S),
        }
    finally:
        stop(cell, timeout=START_FLOOR_S)
    snap = json.loads(res.stdout)
    # the exit code is the snapshot's verdict: 0 all five alive and ok, 1 when one is not ok or did
    # not answer its health query in time (which a loaded machine can cause), never 2 or 3 here
    code, line = hrc_monitor.verdict(snap)
    assert res.returncode == code and line in res.stderr, res.stderr
    assert code in (hrc_monitor.EXIT_OK, hrc_monitor.EXIT_UNHEALTHY), res.stderr
    assert snap["alive"] == {s: True for s in ("sensor_gw", "controller", "safety_walls", "robot_gw",
                                               "recorder")}, snap["alive"]
    # rates: the streams flow (250 Hz at 4 ms, the 50 Hz heartbeat); how steadily is a benchmark's
    # question, not this test's: the floors are ones a loaded 2-core machine meets
    assert 50 <= snap["rates_hz"]["robot/state"] <= 300, snap["rates_hz"]
    assert 50 <= snap["rates_hz"]["safety/approved"] <= 300, snap["rates_hz"]
    assert 5 <= snap["rates_hz"]["safety/status"] <= 70, snap["rates_hz"]
    assert snap["safety"] is not None and not snap["safety"]["latched"], snap["safety"]
    # the newest command's intention and velocity per axis (which phase of the soak it caught
    # depends on when the window ended)
    assert set(snap["intention"]) == set(AXES) and set(snap["velocity"]) == set(AXES), snap
    assert set(snap["intention"].values()) <= {i.name.lower() for i in Intention}, snap["intention"]
    assert all(math.isfinite(v) for v in snap["velocity"].values()), snap["velocity"]
    # latency from the messages' own stamps: it leaves out the hop to the monitor, so it is never
    # more than the sample's age when it reached the monitor
    e2e, age = snap["e2e_latency_ms"], snap["arrival_age_ms"]
    assert e2e["n"] > 20 and "stamp_ns" in snap["e2e_latency_source"], snap
    assert 0 < e2e["p50"] <= age["p50"], (e2e, age)
    assert snap["health"] and set(snap["health"]) <= set(SERVICES), snap["health"]
    # a wrong cell name is not a healthy cell
    assert wrong_cell.returncode == 3, wrong_cell.stdout + wrong_cell.stderr
    assert "nosuchcell" in wrong_cell.stderr and "--cell" in wrong_cell.stderr
    for what, r in refused.items():
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2, (what, r.stderr)
        assert len(lines) == 1 and lines[0].startswith("hrc monitor: cannot reach"), (what, r.stderr)
        assert "Traceback" not in r.stderr and r.stdout == "", (what, r.stdout)


def _cell_at_rsi_on(out: Path) -> tuple[subprocess.Popen, list[int]]:
    """hrc up's drag scenario, once the robot runs: the process and its seven children (router, sim
    and the five services); stopped if it gets no further."""
    cell = start("hrc", "up", "--scenario", "drag", "--out", str(out), "--quiet", "--no-plot")
    try:
        assert until_exists(out / "go", cell, START_FLOOR_S), "the cell never started the robot"
        kids = children(cell.pid)
        assert len(kids) == 7, kids
    except AssertionError:
        stop(cell, timeout=START_FLOOR_S)
        raise
    return cell, kids


def test_hrc_up_stopped_by_sigterm_leaves_no_process_behind(tmp_path: Path) -> None:
    cell, kids = _cell_at_rsi_on(tmp_path / "run")
    code, _out, err = stop(cell, timeout=START_FLOOR_S)
    assert code == 143, err[-2000:]  # 128 + SIGTERM, after a clean stop (docs/UP.md)
    time.sleep(0.5)
    left = alive(kids)
    assert left == [], left


def test_hrc_up_killed_by_sigkill_leaves_no_process_behind(tmp_path: Path) -> None:
    """Even without its clean-up, a dead hrc up takes its children with it (PR_SET_PDEATHSIG)."""
    cell, kids = _cell_at_rsi_on(tmp_path / "run")
    cell.kill()
    cell.communicate()
    deadline = time.time() + 15
    while (left := alive(kids)) and time.time() < deadline:
        time.sleep(0.2)
    assert left == [], left


