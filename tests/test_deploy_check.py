"""scripts/compose-check.sh and its drill, where they need no Docker engine: a bad command line is
refused with the reason, and a recording counts only if the mcap library reads it to its end."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

from mcap.writer import Writer

from tests.procs import REPO

CHECK = REPO / "scripts" / "compose-check.sh"


def check(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(CHECK), *args], capture_output=True, text=True, timeout=30)


def test_a_bad_command_line_is_refused_with_the_reason() -> None:
    for args, reason in (((), "--out DIR is required"), (("--out",), "--out needs a directory"),
                         (("--out", "/tmp/x", "--bogus"), "unknown argument: --bogus"),
                         (("--out", "/tmp/x", "--base-image"), "--base-image auto, pull or debian"),
                         (("--out", "/tmp/x", "--base-image", "alpine"),
                          "--base-image auto, pull or debian")):
        res = check(*args)
        assert res.returncode == 2, (args, res.stderr)
        assert reason in res.stderr, (args, res.stderr)


def test_the_base_image_script_refuses_an_unknown_argument_and_says_what_it_makes() -> None:
    script = REPO / "scripts" / "base-image.sh"
    res = subprocess.run(["bash", str(script), "--bogus"], capture_output=True, text=True, timeout=30)
    assert res.returncode == 1 and "unknown argument: --bogus" in res.stderr, res.stderr
    res = subprocess.run(["bash", str(script), "--help"], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0 and "mmdebstrap (minbase) of Debian bookworm" in res.stdout, res.stdout


def drill():
    spec = importlib.util.spec_from_file_location("compose_drill", REPO / "scripts" / "compose_drill.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_recording_reads_to_its_end_only_when_whole(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    with whole.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="hrc/cell1/robot/state", message_encoding="json", schema_id=sid)
        for i in range(50):
            w.add_message(channel_id=cid, log_time=i, publish_time=i, data=b'{"i": %d}' % i)
        w.finish()
    got = drill().read_mcap(whole)
    assert got["read_to_end"] and got["messages"] == 50 and got["robot_state"], got
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    got = drill().read_mcap(cut)
    assert not got["read_to_end"] and got["error"], got


class _Snaps:
    """The drill's Monitor as far as its braking judgement reads it: snapshots in a time window."""

    def __init__(self, snaps: list[dict]) -> None:
        self.snaps = snaps

    def between(self, t0: float, t1: float) -> list[dict]:
        return [s for s in self.snaps if t0 <= s["t_unix"] <= t1]


def _cell(service: str, t_kill: float, *, stops_at: float | None, braking: bool, back_at: float,
          step: float = 0.25) -> list[dict]:
    """Monitor snapshots every ``step`` s around a kill of ``service`` at ``t_kill``: the robot at
    0.05 m/s until ``stops_at`` (None: it never stops), robot/state at 250 Hz, every state braking
    after the kill if ``braking``, the service's liveliness token gone from the kill to ``back_at``."""
    snaps, states, brakes = [], 0, 0
    t = t_kill - 2.0
    while t < back_at + 3.0:
        states += round(250 * step)
        if braking and t > t_kill:
            brakes += round(250 * step)
        still = stops_at is not None and t >= stops_at
        snaps.append({"t_unix": t, "alive": {service: not (t_kill < t < back_at)},
                      "robot": {"speed_mps": 0.0 if still else 0.05, "age_s": 0.01, "states": states,
                                "braking_states": brakes},
                      "safety": {"ok": True}})
        t += step
    return snaps


def _judge(service: str, snaps: list[dict], t_kill: float, t_healthy: float,
           sim_log: str = "") -> tuple[dict, list[str]]:
    mod = drill()
    d = object.__new__(mod.Drill)
    d.monitor = _Snaps(snaps)
    d.sim_log_since = lambda t: sim_log
    d.result = {"failures": []}
    rec: dict = {}
    d.braking(service, rec, t_kill, t_healthy)
    return rec, d.result["failures"]


def test_the_drill_counts_a_stop_only_if_the_robot_came_to_rest_and_held_still_braking() -> None:
    t_kill = 1000.0
    rec, failures = _judge("controller", _cell("controller", t_kill, stops_at=t_kill + 0.3, braking=True,
                                                back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braked"] and not failures, (rec, failures)
    assert 0 < rec["at_rest_within_s"] <= 1.0, rec
    # still moving while the controller was gone: not braked, and a failure that says so
    rec, failures = _judge("controller", _cell("controller", t_kill, stops_at=None, braking=True,
                                                back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braked"] is False and failures and "braked False, expected True" in failures[0], failures
    # at rest but late (2 s after the kill, the goal is 1 s): not braked
    rec, failures = _judge("safety_walls", _cell("safety_walls", t_kill, stops_at=t_kill + 2.0, braking=True,
                                                  back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braked"] is False and failures, rec
    # at rest with no braking state and no supervisor holding: not a stop by the cell
    rec, failures = _judge("sensor_gw", _cell("sensor_gw", t_kill, stops_at=t_kill + 0.3, braking=False,
                                               back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braked"] is False and failures, rec


def test_the_drill_expects_no_stop_when_the_recorder_dies() -> None:
    t_kill = 1000.0
    rec, failures = _judge("recorder", _cell("recorder", t_kill, stops_at=None, braking=False,
                                              back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braking_expected"] is False and rec["braked"] is False and not failures, (rec, failures)
    rec, failures = _judge("recorder", _cell("recorder", t_kill, stops_at=t_kill + 0.3, braking=True,
                                              back_at=t_kill + 6), t_kill, t_kill + 8)
    assert rec["braked"] is True and failures and "expected False" in failures[0], (rec, failures)


def _robot_stops(snaps: list[dict], at: float) -> list[dict]:
    """The same snapshots with the robot's states ending at ``at`` (RSITimeout: no more states, the
    monitor's age of the last one growing)."""
    last = next(s["robot"]["states"] for s in reversed(snaps) if s["t_unix"] <= at)
    for s in snaps:
        if s["t_unix"] > at:
            s["robot"].update(states=last, age_s=round(s["t_unix"] - at, 3))
    return snaps


def test_a_robot_gw_back_within_half_a_second_still_counts_the_robots_own_stop() -> None:
    # robot_gw came back 0.07-0.4 s after its SIGKILL here: shorter than the 0.5 s age that shows the
    # robot's states ended, so the stop is judged from the kill until healthy, not until the token
    t_kill = 1000.0
    stopped = _robot_stops(_cell("robot_gw", t_kill, stops_at=t_kill, braking=False, back_at=t_kill + 0.4),
                           t_kill + 0.01)
    rec, failures = _judge("robot_gw", stopped, t_kill, t_kill + 6, sim_log="RSITimeout: no reply")
    assert rec["braked"] is True and not failures, (rec, failures)
    # states went on (a robot that kept moving without its gateway): not a stop, whatever the log says
    going = _cell("robot_gw", t_kill, stops_at=None, braking=False, back_at=t_kill + 0.4)
    rec, failures = _judge("robot_gw", going, t_kill, t_kill + 6, sim_log="RSITimeout: no reply")
    assert rec["braked"] is False and failures, (rec, failures)
    # the states ended but the robot never timed out: not the stop expected either
    rec, failures = _judge("robot_gw", stopped, t_kill, t_kill + 6, sim_log="")
    assert rec["braked"] is False and failures, (rec, failures)


def test_a_low_rate_failure_says_whether_the_robot_itself_fell_behind_and_how_the_host_ran() -> None:
    d = drill()
    host = {"loop_s_before": 0.031, "loop_s_after": 0.078, "steal_share": 0.012}
    lost = d.rate_failure(188.7, 250.0, host)
    assert "188.7 Hz from outside" in lost and "own cycles 250.0 Hz" in lost, lost
    assert "steal 1.2%" in lost and "0.031 s before and 0.078 s after" in lost, lost
    assert "own cycles 201.3 Hz" in d.rate_failure(199.0, 201.3, host)


def test_the_hosts_steal_and_all_jiffies_only_grow() -> None:
    d = drill()
    _, all0, steal0 = d.cpu_totals()
    d.host_loop_s()  # some CPU time passes (three 1M-add loops)
    _, all1, steal1 = d.cpu_totals()
    assert 0 <= steal0 <= steal1 and 0 < all0 < all1 and steal1 <= all1, (steal0, all0, steal1, all1)
