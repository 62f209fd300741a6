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
