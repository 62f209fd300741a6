"""The compose sim profile's scenario: `continuous` runs until stopped (the operator arm drags along
x and back again and again) and, after an RSITimeout, waits for RSI_ON again (the go file) and
resumes with the robot's IPOC clock run on, as a KUKA restarted by its operator would."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from common.procs import free_port
from sim import cell as simcell
from sim.cell import read_trace
from sim.operator import CellArm
from tests.procs import REPO, env


def test_continuous_is_a_scenario_and_its_operator_drag_repeats() -> None:
    assert "continuous" in simcell.SCENARIOS
    arm = CellArm(simcell.CONTINUOUS_ARM_N_PER_M, loop=True)
    period = arm.duration_s
    for t in (0.3, 1.7, 2.9, 4.4, 6.1):
        for k in (1, 5, 100):
            np.testing.assert_allclose(arm.goal(t + k * period)[0], arm.goal(t)[0], atol=1e-9)
    assert max(abs(arm.goal(t)[0][0]) for t in np.linspace(0, period, 200)) > 0.19  # it does drag
    once = CellArm(simcell.CONTINUOUS_ARM_N_PER_M)
    assert once.goal(period + 2.0)[0][0] == 0.0  # without loop: one drag, then still


def test_the_arm_after_a_pause_of_the_robot_is_the_arm_stepped_every_cycle() -> None:
    """No cycle for 12 s (RSI off): the hand went on against the robot at rest; one long step of
    the stiff grip would blow up (the supervisor then latched on out-of-range samples)."""
    gap, stepped = CellArm(300.0, loop=True), CellArm(300.0, loop=True)
    gap.force(0.0, 1.2)
    stepped.force(0.0, 1.2)
    for i in range(1, 3001):
        expected = stepped.force(i * 0.004, 1.2)
    assert gap.force(12.0, 1.2) == __import__("pytest").approx(expected, rel=1e-9)
    assert abs(expected) < 100.0


def test_continuous_waits_for_rsi_on_again_after_a_timeout_and_its_ipoc_runs_on(tmp_path: Path) -> None:
    go = tmp_path / "go"
    trace = tmp_path / "trace.csv"
    go.touch()
    nobody = free_port(socket.SOCK_DGRAM)  # no robot_gw: every cycle is late, RSITimeout after 100
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cell", "--scenario", "continuous", "--gateway", f"127.0.0.1:{nobody}",
         "--ati-port", str(free_port(socket.SOCK_DGRAM)), "--http-port", str(free_port()),
         "--go-file", str(go), "--trace", str(trace)],
        cwd=REPO, env=env(), stderr=subprocess.PIPE, text=True)
    lines: list[tuple[float, str]] = []
    threading.Thread(target=lambda: [lines.append((time.monotonic(), ln)) for ln in proc.stderr],
                     daemon=True).start()

    def wait_line(text: str, after: int, timeout: float = 20.0) -> int:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for i, (_, ln) in enumerate(lines[after:], after):
                if text in ln:
                    return i
            time.sleep(0.02)
        raise AssertionError(f"no line with {text!r} within {timeout} s: {[ln for _, ln in lines]}")

    try:
        first = wait_line("RSITimeout; waiting for RSI_ON again", 0)
        first = wait_line("sim cell: RSI_ON again", first + 1)  # the go file is still there: a new run
        go.unlink()
        first = wait_line("RSITimeout; waiting for RSI_ON again", first + 1)  # now it waits
        time.sleep(1.0)
        assert not any("RSI_ON again" in ln and "waiting" not in ln for _, ln in lines[first + 1:]), \
            "it must wait for the go file"
        off_from = time.monotonic()
        go.touch()
        again = wait_line("sim cell: RSI_ON again", first + 1)
        assert lines[again][0] - off_from < 1.0
        wait_line("RSITimeout; waiting for RSI_ON again", again + 1)  # still nobody answers
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(20)
    # 0 if SIGTERM stopped an RSI run, 3 (timed out) if it came while waiting for the go file
    assert rc in (0, 3), rc
    rows = read_trace(trace)
    ipoc = rows[:, 1]
    jumps = np.flatnonzero(np.diff(ipoc) != 4)
    assert len(jumps) >= 2 and (np.diff(ipoc) > 0).all(), "the IPOC only grows, also across RSI runs"
    big = max(np.diff(ipoc))
    assert big >= 1000, f"the off time ({big} ms of IPOC) is on the robot's clock"
