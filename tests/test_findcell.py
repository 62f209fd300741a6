"""The tools find the cell (issue 19): ``--run DIR`` gives them an hrc up run's cell, router and
credentials; with no options the newest live run under ./out is used, and the tool says which."""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common import procs
from common.procs import free_port
from hrc import findcell
from tests.procs import env

START_FLOOR_S = 180.0


def _fake_up(run_dir: Path, started: float) -> subprocess.Popen:
    """A live process that is, by its command line, an ``hrc up``; its run.json in ``run_dir``."""
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", "hrc", "up"])
    cmdline = Path(f"/proc/{p.pid}/cmdline")
    deadline = time.monotonic() + 30  # until the child has exec'ed (before, it shows pytest's command line)
    while b"hrc\0up" not in cmdline.read_bytes() and time.monotonic() < deadline:
        time.sleep(0.01)
    run_dir.mkdir(parents=True)
    (run_dir / "run.json").write_text(json.dumps({"pid": p.pid, "cell": run_dir.name, "zenoh": "z.json5",
                                                  "endpoint": "tls/127.0.0.1:1", "started_unix": started}))
    return p


def test_the_newest_live_run_is_found_and_an_ended_one_is_not(tmp_path: Path) -> None:
    old, new = _fake_up(tmp_path / "a", 100.0), _fake_up(tmp_path / "b", 200.0)
    try:
        assert findcell.newest_live_run(tmp_path) == tmp_path / "b"
        new.kill()
        new.wait()
        assert findcell.newest_live_run(tmp_path) == tmp_path / "a"
        args = argparse.Namespace(run=str(tmp_path / "a"), cell=None, zenoh=None, connect=[], mode=None)
        assert findcell.apply(args, "hrc x") == str(tmp_path / "a")
        assert (args.cell, args.connect, args.mode) == ("a", ["tls/127.0.0.1:1"], "client")
        assert args.zenoh == str(tmp_path / "a" / "z.json5")
    finally:
        old.kill()
        old.wait()
    assert findcell.newest_live_run(tmp_path) is None
    with pytest.raises(argparse.ArgumentTypeError, match="not an hrc up run directory"):
        findcell.run_dir_arg(str(tmp_path))


@pytest.mark.slow
def test_monitor_and_topic_reach_a_live_run_by_its_directory_or_with_no_options(tmp_path: Path) -> None:
    run_dir = tmp_path / "out" / "run-a"
    up = procs.start("hrc", "up", "--scenario", "drag", "--duration", "120", "--out", str(run_dir), "--quiet",
                     "--no-plot",
                     cwd=tmp_path, env=env())
    try:
        deadline = time.monotonic() + START_FLOOR_S
        while not (run_dir / "go").exists() and time.monotonic() < deadline and up.poll() is None:
            time.sleep(0.2)
        assert (run_dir / "go").exists(), "the cell never started"
        # no options, from the directory that holds ./out: the newest live run, and it says so
        mon = procs.run("hrc", "monitor", "--once", "--json", "--window", "1", cwd=tmp_path, env=env(),
                        timeout=START_FLOOR_S)
        echo = procs.run("hrc", "topic", "echo", "robot/state", "-n", "1", "--json", "--run", str(run_dir),
                         env=env(), timeout=START_FLOOR_S)
        port = free_port()
        fox = procs.start("hrc", "foxglove", "--run", str(run_dir), "--port", str(port), env=env())
        try:
            topics = asyncio.run(asyncio.wait_for(_advertised(port, "cell1/foxglove/walls"), START_FLOOR_S))
        finally:
            procs.stop(fox)
    finally:
        up.send_signal(signal.SIGINT)
        up.communicate(timeout=START_FLOOR_S)
    assert mon.returncode == 0, mon.stdout + mon.stderr
    assert "using the live hrc up run in out/run-a" in mon.stderr, mon.stderr
    assert set(json.loads(mon.stdout)["alive"]) >= {"robot_gw", "controller"}
    assert echo.returncode == 0, echo.stderr
    msg = json.loads(echo.stdout)
    assert msg["type"] == "RobotState" and msg["message"]["pose"][0] > 1000.0  # mm: 1.2 m and on
    # hrc foxglove --run: the run's walls (its cell.yaml) without --scene
    assert "hrc/cell1/foxglove/walls" in topics and "hrc/cell1/robot/state" in topics, sorted(topics)


async def _advertised(port: int, until: str) -> set[str]:
    """The topics a Foxglove client is offered on ``port``, once one ending in ``until`` is."""
    import websockets

    deadline = time.monotonic() + START_FLOOR_S
    while True:  # the server starts after hrc's import and the session: retry until it listens
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                          max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.5)
    topics: set[str] = set()
    async with ws:
        while not any(t.endswith(until) for t in topics):
            frame = await ws.recv()
            if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                topics |= {c["topic"] for c in json.loads(frame)["channels"]}
    return topics
