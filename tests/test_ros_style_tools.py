"""The ROS-style tools on real processes and real Zenoh sessions: ``hrc replay`` into ``hrc monitor``
(the monitor sees the recorded cell without hardware), replay's refusals (a cell with live services;
never the approval key into a cell), ``hrc topic echo/hz/list`` and ``hrc info`` on whole and cut
files, ``hrc --version``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from common.messages import (
    SERVICES,
    ApprovedCommand,
    Health,
    Intention,
    Keys,
    MotionCommand,
    RobotState,
    SafetyStatus,
    Wrench,
    Zone,
    encode,
)
from common.procs import free_port
from recording import RecordingWriter
from services.recorder.config import RecorderConfig
from tests.conftest import REPO
from tests.procs import env

SRC = Keys("recorded")
CYCLE_NS = 4_000_000
TIMEOUT_S = 240  # per command: a 2-core machine shared with others can take a minute to import


def make_recording(out: Path, seconds: float = 2.0, age_s: float = 0.0) -> Path:
    """A recording of a cell named 'recorded', made ``age_s`` ago: every service alive, 250 Hz
    states, commands and approvals (each 2 ms after its force sample), 50 Hz status, 1 Hz health, a
    log line."""
    w = RecordingWriter(RecorderConfig(output_dir=str(out), chunk_bytes=16384), SRC.cell)  # many chunks
    t0 = time.time_ns() - int(age_s * 1e9)
    for s in SERVICES:
        w.write_liveliness(SRC.alive(s), True, t0)
    w.write(SRC.log("controller"), json.dumps({"t": t0 / 1e9, "service": "controller", "level": "info",
                                               "event": "ready"}).encode(), t0)
    for i in range(1, int(seconds / 0.004) + 1):
        ns = t0 + i * CYCLE_NS
        pose = (1.2 + 1e-4 * i, 0.0, 1.2, 0.0, 0.0, 3.14159)
        w.write(SRC.robot_state, encode(RobotState(seq=i, stamp_ns=ns, ipoc=4 * i, pose=pose)), ns)
        w.write(SRC.wrench, encode(Wrench(seq=i, stamp_ns=ns, force=(10.0, 0.0, 392.0), torque=(0.0,) * 3,
                                          valid=True)), ns)
        w.write(SRC.command, encode(MotionCommand(seq=i, stamp_ns=ns, ipoc=4 * i, delta=(1e-4,) + (0.0,) * 5,
                                                  velocity=(0.025,) + (0.0,) * 5,
                                                  intention=(Intention.ACCELERATION,) * 6)), ns)
        step = (1e-4,) + (0.0,) * 5
        w.write(SRC.approved, encode(ApprovedCommand(seq=i, stamp_ns=ns, ipoc=4 * i, delta=step,
                                                     command_seq=i, wrench_recv_ns=ns - 2_000_000)), ns)
        if i % 5 == 0:
            w.write(SRC.safety_status, encode(SafetyStatus(seq=i // 5, stamp_ns=ns, ok=True, latched=False,
                                                           zones=(Zone.INSIDE,) * 6)), ns)
        if i % 250 == 1:
            for s in SERVICES:
                w.write(SRC.health(s), encode(Health(service=s, seq=i, stamp_ns=ns, uptime_s=i * 0.004,
                                                     counters={"packets": i})), ns)
    w.close()
    return Path(w.stats.files[0])


def hrc(*args: str, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hrc", *args], cwd=REPO, env=env(), capture_output=True,
                          text=True, timeout=timeout)


def start_replay(*args: str) -> tuple[subprocess.Popen, list[str]]:
    """The replay as a process, once it says it listens (its stderr lines collected meanwhile)."""
    p = subprocess.Popen([sys.executable, "-m", "hrc", "replay", *args], cwd=REPO, env=env(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in p.stderr:  # type: ignore[union-attr]
            lines.append(line)
            if "watch it" in line:
                ready.set()
        ready.set()

    threading.Thread(target=read, daemon=True).start()
    assert ready.wait(TIMEOUT_S) and p.poll() is None, "".join(lines)
    return p, lines


def stop(p: subprocess.Popen, lines: list[str]) -> tuple[int, str]:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    time.sleep(0.2)
    return p.returncode, "".join(lines)


def test_replay_into_a_monitor(tmp_path: Path) -> None:
    rec = make_recording(tmp_path / "rec", age_s=3600.0)  # an hour old: its stamps are no live age
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    replay, lines = start_replay(str(rec), "--cell", "played", "--listen", endpoint, "--loop", "--wait", "0")
    try:
        res = hrc("monitor", "--once", "--json", "--connect", endpoint, "--mode", "client",
                  "--cell", "played", "--window", "2")
        assert res.returncode == 0, res.stderr
        snap = json.loads(res.stdout)
        echo = hrc("topic", "echo", "robot/state", "-n", "3", "--json", "--connect", endpoint,
                   "--cell", "played")
        hz = hrc("topic", "hz", "robot/state", "-n", "2", "--json", "--connect", endpoint, "--cell", "played")
        listed = hrc("topic", "list", "--json", "--window", "3", "--connect", endpoint, "--cell", "played")
        field = hrc("topic", "echo", "robot/state", "-n", "1", "--field", "pose", "--connect", endpoint,
                    "--cell", "played")
        missing = hrc("topic", "echo", "robot/stat", "--timeout", "2", "--connect", endpoint,
                      "--cell", "played")
        nobody = hrc("topic", "list", "--window", "1", "--connect", endpoint, "--cell", "nobody")
    finally:
        code, err = stop(replay, lines)
    assert code == 0, err
    assert "watch it: hrc monitor --cell played --connect " + endpoint in err
    assert all(snap["alive"].values()), snap["alive"]  # the recorded tokens, declared again
    assert snap["rates_hz"]["robot/state"] > 50  # 250 Hz recorded; a loaded machine still shows it
    assert snap["rates_hz"]["safety/status"] > 10
    assert set(snap["health"]) == set(SERVICES)  # the replay answers health with the recorded Health
    assert snap["safety"]["ok"] is True and snap["intention"]["x"] == "acceleration"
    # the stamps' own latency is the recording's; the age at the monitor would be the recording's
    # age (an hour), which no live cell has: left out and counted, not shown as a latency
    assert snap["e2e_latency_ms"]["p50"] == pytest.approx(2.0, abs=1e-6), snap["e2e_latency_ms"]
    assert snap["arrival_age_ms"]["n"] == 0 and snap["arrival_age_left_out"] > 50, snap

    lines = echo.stdout.splitlines()
    assert echo.returncode == 0 and len(lines) == 3, echo.stderr
    for line in lines:
        obj = json.loads(line)
        assert obj["key"] == "hrc/played/robot/state" and obj["type"] == "RobotState"
        # the cell's units, as the summary's: mm and deg (3.14159 rad recorded), and the units said
        assert obj["message"]["pose"][1:] == pytest.approx([0.0, 1200.0, 0.0, 0.0, 179.99985], abs=1e-4)
        assert obj["units"]["pose"] == "mm, deg"
    assert field.returncode == 0 and field.stdout.startswith("robot/state: RobotState ["), field.stdout
    assert field.stdout.rstrip().endswith("[pose: mm, deg]") and "1200.0" in field.stdout, field.stdout
    # nothing on a key: said, with what was heard instead, not a silent wait
    assert missing.returncode == 3, missing.stderr
    assert "nothing published on hrc/played/robot/stat within 2 s" in missing.stderr
    assert "heard meanwhile:" in missing.stderr and "robot/state" in missing.stderr, missing.stderr
    assert nobody.returncode == 3 and "nothing of cell 'nobody' heard" in nobody.stderr, nobody.stderr
    reports = [json.loads(x) for x in hz.stdout.splitlines()]
    assert hz.returncode == 0 and len(reports) == 2, hz.stderr
    assert reports[-1]["rate_hz"] > 50
    topics = {t["key"]: t for t in json.loads(listed.stdout)["topics"]}
    assert topics["hrc/played/robot/state"]["type"] == "RobotState"
    assert set(json.loads(listed.stdout)["alive"]) == set(SERVICES)
    assert not any("foxglove/" in k for k in topics)  # derived channels are never played
    assert set(json.loads(listed.stdout)["queryables"]) == {Keys("played").health(s) for s in SERVICES}


def test_replay_refuses_a_cell_with_live_services_and_never_approves_into_a_cell(
        tmp_path: Path, zenoh_hub: zenoh.Session, zenoh_endpoint: str, cell: str) -> None:
    rec = make_recording(tmp_path / "rec", seconds=0.5)
    conf = tmp_path / "client.json5"
    conf.write_text("{}\n")
    keys = Keys(cell)
    heard: list[str] = []
    sub = zenoh_hub.declare_subscriber(keys.all, lambda s: heard.append(str(s.key_expr)))
    tokens: list[str] = []
    tsub = zenoh_hub.liveliness().declare_subscriber(keys.alive_all, lambda s: tokens.append(str(s.key_expr)))
    # an empty cell: played, but never its approvals nor the supervisor's or robot_gw's liveliness
    res = hrc("replay", str(rec), "--cell", cell, "--connect", zenoh_endpoint, "--zenoh", str(conf),
              "--wait", "0.5")
    assert res.returncode == 0, res.stderr
    time.sleep(0.5)
    assert keys.robot_state in heard and keys.approved not in heard
    assert tokens and not [t for t in tokens if t.endswith(("/robot_gw", "/safety_walls"))]
    # a cell with a live service: refused before anything is put
    heard.clear()
    token = zenoh_hub.liveliness().declare_token(keys.alive("controller"))
    try:
        res = hrc("replay", str(rec), "--cell", cell, "--connect", zenoh_endpoint, "--zenoh", str(conf),
                  "--wait", "0")
    finally:
        token.undeclare()
    sub.undeclare()
    tsub.undeclare()
    assert res.returncode == 3 and "has live services" in res.stderr, res.stderr
    assert heard == []


def test_replay_own_router_is_loopback_only(tmp_path: Path) -> None:
    rec = make_recording(tmp_path / "rec", seconds=0.1)
    res = hrc("replay", str(rec), "--listen", "tcp/0.0.0.0:7460")
    assert res.returncode == 2 and "loopback only" in res.stderr


def test_info_on_a_whole_and_a_cut_recording(tmp_path: Path) -> None:
    rec = make_recording(tmp_path / "rec", seconds=1.0)
    res = hrc("info", "--json", str(rec))
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["whole"] is True and info["salvaged"] is False
    ch = {c["topic"]: c for c in info["channels"]}
    assert ch[SRC.robot_state]["count"] == 250 and ch[SRC.robot_state]["schema"] == "hrc.RobotState"
    assert abs(ch[SRC.robot_state]["rate_hz"] - 250.0) < 0.5  # from the recorded log times
    assert ch[f"{SRC.prefix}/foxglove/tf"]["count"] == 250
    assert 0.99 < info["duration_s"] < 1.01
    assert info["messages"] == sum(c["count"] for c in info["channels"])
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(rec.read_bytes()[: rec.stat().st_size // 2])
    res = hrc("info", "--json", str(cut))
    info2 = json.loads(res.stdout)
    assert res.returncode == 0 and info2["whole"] is False and "stopped at byte" in info2["stopped"]
    assert 0 < info2["messages"] < info["messages"]
    text = hrc("info", str(cut)).stdout
    assert "NOT whole" in text and "hrc-recorder salvage" in text
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert hrc("info", str(bad)).returncode == 1


def test_version() -> None:
    res = hrc("--version")
    assert res.returncode == 0 and res.stdout.strip().startswith("hrc 0.")
