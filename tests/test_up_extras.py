"""What hrc up shows besides its summary: the exact watch commands (they parse with hrc's own
parser and name the run's read-only credentials) and a progress line that exists only on a
terminal (a real pseudo-terminal here) and reads a real robot-state stream."""

from __future__ import annotations

import io
import json
import math
import os
import pty
import select
import shlex
import threading
import time
from pathlib import Path

import pytest
import zenoh

from common.messages import Health, Keys, RobotState, encode
from hrc.cell import progress
from hrc.cli import build_parser
from sim import cell as simcell


def test_watch_commands_are_exact_hrc_commands(tmp_path: Path) -> None:
    conf = tmp_path / "zenoh" / "monitor.json5"
    conf.parent.mkdir()
    conf.write_text("{}")  # the parser checks that the credentials file exists
    cmds = progress.watch_commands("cellz", "tls/127.0.0.1:7447", str(conf))
    parser = build_parser()
    for cmd in cmds:
        argv = shlex.split(cmd)
        assert argv[0] == "hrc"
        args = parser.parse_args(argv[1:])
        assert args.cell == "cellz" and args.zenoh == str(conf)
        assert args.connect == ["tls/127.0.0.1:7447"]
    assert [shlex.split(c)[1] for c in cmds] == ["monitor", "foxglove"]
    # with the run directory: --run DIR, which names all of that (hrc/findcell.py)
    (tmp_path / "run.json").write_text(json.dumps({"pid": 1, "cell": "cellz", "zenoh": str(conf),
                                                   "endpoint": "tls/127.0.0.1:7447"}))
    for cmd in progress.watch_commands("cellz", "tls/127.0.0.1:7447", str(conf), tmp_path):
        args = parser.parse_args(shlex.split(cmd)[1:])
        assert args.run == str(tmp_path)


def test_no_progress_line_when_output_is_not_a_terminal(zenoh_client: zenoh.Session, cell: str) -> None:
    out = io.StringIO()
    assert progress.start(zenoh_client, Keys(cell), None, out=out) is None
    assert out.getvalue() == ""


def test_progress_line_on_a_terminal(zenoh_hub: zenoh.Session, zenoh_client: zenoh.Session,
                                     cell: str) -> None:
    keys = Keys(cell)
    health = Health(service="robot_gw", seq=1, stamp_ns=1, uptime_s=1.0,
                    counters={"packets": 400, "applied_same_ipoc": 390, "holds": 10})
    q = zenoh_hub.declare_queryable(keys.health("robot_gw"),
                                    lambda query: query.reply(keys.health("robot_gw"), encode(health)))
    stop = threading.Event()

    def publish() -> None:  # 0.1 m/s along x at 250 Hz
        i = 0
        while not stop.wait(0.004):
            i += 1
            pose = (1.2 + 0.0004 * i, 0.0, 1.2, 0.0, 0.0, math.pi)
            zenoh_hub.put(keys.robot_state, encode(RobotState(
                seq=i, stamp_ns=time.time_ns(), ipoc=4 * i, pose=pose, last_step=(0.0004, 0, 0, 0, 0, 0),
                last_step_ipoc=4 * (i - 1))))

    master, slave = pty.openpty()
    out = os.fdopen(slave, "w")
    t = threading.Thread(target=publish, daemon=True)
    t.start()
    p = progress.start(zenoh_client, keys, simcell.scenario("push"), out=out)
    try:
        assert p is not None
        deadline = time.monotonic() + 30
        text = ""
        while time.monotonic() < deadline and "fresh  97.5 %" not in text:
            if select.select([master], [], [], 1.0)[0]:  # never block past the deadline
                text += os.read(master, 4096).decode(errors="replace")
    finally:
        if p is not None:
            p.close()
        stop.set()
        t.join(2)
        q.undeclare()
        out.close()
        os.close(master)
    last = text.split("\r")[-1]
    assert "cycles    400" in last and "fresh  97.5 %" in last and "holds 10" in last, text[-400:]
    assert "phase" in last and "speed  100.0 mm/s" in last, last  # the robot's steps, not arrival times


def test_the_progress_speed_is_the_robots_steps_over_its_cycles_however_the_states_arrive() -> None:
    speed = progress.StepSpeed(cycle_s=0.004, window=25)
    assert speed.mps() is None
    for ipoc in range(0, 400, 4):  # 100 states at once (a bunched delivery): 0.4 mm per 4 ms cycle
        speed.add(ipoc, (0.0003, 0.0004, 0.0))  # 0.5 mm per cycle
    assert speed.mps() == pytest.approx(0.125)  # 125 mm/s, not 100 states over no time
    speed.add(396, (0.0, 0.0, 0.0))  # the same cycle again counts once
    assert speed.mps() == pytest.approx(0.125 * 24 / 25)
    assert len(speed.steps) == 25
