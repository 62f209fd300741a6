"""`hrc up` judges every argument before anything starts: exit 2, one line naming the argument and
what it allows, no traceback, no run directory (issue 19); and a run directory is the run's own."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrc.cell import up
from tests.procs import run

START_FLOOR_S = 180.0  # importing hrc on a loaded 2-core machine (tests/test_up_cli.py)

BAD = [  # (arguments, what the one line must name)
    (["--arm-stiffness", "-100"], "--arm-stiffness: want a number in (0, 100000] N/m"),
    (["--arm-stiffness", "inf"], "--arm-stiffness"),
    (["--duration", "-5"], "--duration: want a number in (0, inf) s"),
    (["--duration", "nan"], "--duration"),
    (["--kill", "controller@500", "--duration", "3"], "--kill: controller@500 is due 500 s after RSI_ON"),
    (["--kill", "controller@-1"], "--kill"),
    (["--at", "99=true"], "the 'default' scenario's length"),
    (["--sensor-fault", "silent@40", "--scenario", "push"], "--sensor-fault"),
    (["--summary", "/nonexistent/dir/s.json"], "--summary: /nonexistent/dir/s.json: its directory"),
    (["--foxglove", "99999"], "--foxglove: want an integer in [1, 65535], got 99999"),
    (["--foxglove", "x"], "--foxglove"),
    (["--cell", "a/b"], "--cell"),
    (["--zenoh", "/nonexistent.json5"], "--zenoh: /nonexistent.json5: no such file"),
    (["--config-dir", "/nonexistent"], "--config-dir"),
    (["--router", "tls/127.0.0.1:70000"], "--router"),
]


@pytest.mark.parametrize(("args", "named"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_a_bad_argument_is_refused_in_one_line_before_anything_starts(tmp_path: Path, args: list[str],
                                                                       named: str) -> None:
    out = tmp_path / "run"
    res = run("hrc", "up", "--out", str(out), *args, timeout=START_FLOOR_S)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert named in lines[0], lines[0]
    assert not out.exists()  # nothing was made, nothing started


def test_a_summary_inside_the_run_directory_is_allowed_before_it_exists() -> None:
    args = up.argparse.Namespace(summary="/tmp/nothing-here/run/s.json", out="/tmp/nothing-here/run")
    assert up.summary_refusal(args) is None
    args = up.argparse.Namespace(summary="/tmp/nothing-here/s.json", out="/tmp/nothing-here/run")
    assert "does not exist" in (up.summary_refusal(args) or "")


def test_a_run_directory_an_hrc_up_still_runs_in_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    # a live process that is, by its command line, an `hrc up`
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", "hrc", "up"])
    try:
        (out / up.RUN_FILE).write_text(json.dumps({"pid": other.pid}))
        (out / "go").touch()
        res = run("hrc", "up", "--out", str(out), "--no-plot", timeout=START_FLOOR_S)
    finally:
        other.kill()
        other.wait()
    assert res.returncode == 2 and f"pid {other.pid}" in res.stderr and "another --out" in res.stderr
    assert (out / "go").exists()  # the running one's files are left alone
    assert up.live_pid(out) is None  # it has ended: the directory may be used again


@pytest.mark.slow
def test_a_reused_run_directory_is_cleared_of_the_last_runs_go_file_and_logs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "logs").mkdir(parents=True)
    (out / "go").touch()  # a go file left by the last run starts the robot at once
    (out / "logs" / "sim.log").write_text("OLD RUN\n")
    (out / "sim-report.json").write_text(json.dumps({"kuka": {"cycles": 1}}))
    t0 = time.time()
    res = run("hrc", "up", "--out", str(out), "--scenario", "push", "--duration", "2", "--no-plot",
              "--summary", str(out / "s.json"), timeout=START_FLOOR_S + 60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "held an earlier run: removed its go, sim-report.json, logs/" in res.stdout
    assert "OLD RUN" not in (out / "logs" / "sim.log").read_text()
    assert (out / "go").stat().st_mtime >= t0  # this run's own RSI_ON
    s = json.loads((out / "s.json").read_text())
    assert s["cycles"] > 100 and "restart" not in s["problems_by_kind"], s["problems"]
    info = json.loads((out / up.RUN_FILE).read_text())
    assert info["cell"] == "cell1" and info["endpoint"].startswith("tls/127.0.0.1:")


OTHER_BAD = [  # the other documented commands: (argv, what the one line must name)
    (["foxglove", "--port", "99999"], "--port: want an integer in [1, 65535]"),
    (["monitor", "--connect-timeout", "-1"], "--connect-timeout"),
    (["monitor", "--zenoh", "/nonexistent.json5"], "--zenoh: /nonexistent.json5: no such file"),
    (["monitor", "--run", "/nonexistent"], "--run: /nonexistent: not an hrc up run directory"),
    (["topic", "list", "--window", "-1"], "--window"),
    (["topic", "echo", "robot/state", "-n", "-3"], "--count"),
    (["topic", "hz", "robot/state", "--window", "0"], "--window"),
    (["replay", "x.mcap", "--rate", "0"], "--rate"),
    (["health", "robot_gw", "--timeout", "-1"], "--timeout"),
    (["experiment", "robustness", "--out", "/tmp/x", "--k-h", "-5"], "--k-h: want a number in [0, inf)"),
    (["experiment", "robustness", "--out", "/tmp/x", "--move-s", "0"], "--move-s"),
    (["experiment", "paper", "--out", "/tmp/x", "--peak-force", "nan"], "--peak-force"),
]


@pytest.mark.parametrize(("argv", "named"), OTHER_BAD, ids=[" ".join(a) for a, _ in OTHER_BAD])
def test_every_documented_command_refuses_a_bad_argument_in_one_line(argv: list[str], named: str) -> None:
    res = run("hrc", *argv, timeout=START_FLOOR_S)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert named in lines[0], lines[0]
