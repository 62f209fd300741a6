"""The recorder as a real process on a real Zenoh session: SIGTERM gives a whole file with every
message, kill -9 loses at most about a quarter second, and ``hrc plot`` draws the result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest
import zenoh

from common.bus import HealthState, query_one, service_presence
from common.messages import Health, Keys
from tests.procs import run, stop
from tests.recorder_util import DataflowPublisher, assert_valid_mcap, recorded, start_recorder, wait_health

pytestmark = pytest.mark.slow

RATE_HZ = 300  # per message type: five types, 1500 messages/s in all
KILL_LOSS_MAX_S = 0.25  # chunk_max_s 0.2 plus the writer's wake-up and delivery


@pytest.fixture
def recorder(cell: str, zenoh_endpoint: str, zenoh_client: zenoh.Session,
             tmp_path: Path) -> Iterator[subprocess.Popen]:
    """A recorder writing under ``tmp_path/rec``, up (it answers its health query); a test stops it
    itself to judge how it ended, and one it left running is stopped here."""
    proc = start_recorder(cell, zenoh_endpoint, tmp_path / "rec")
    try:
        wait_health(zenoh_client, Keys(cell), "recorder", proc)
        yield proc
    finally:
        if proc.poll() is None:
            stop(recorder)


@pytest.fixture
def pub(cell: str, zenoh_client: zenoh.Session) -> Iterator[DataflowPublisher]:
    """The five dataflow types at RATE_HZ from the test's client session; closed at the end."""
    publisher = DataflowPublisher(zenoh_client, Keys(cell), RATE_HZ)
    try:
        yield publisher
    finally:
        publisher.close()


def test_sigterm_gives_a_whole_file_with_every_message(
    cell: str, recorder: subprocess.Popen, pub: DataflowPublisher, zenoh_client: zenoh.Session, tmp_path: Path
) -> None:
    keys = Keys(cell)
    try:
        with service_presence(zenoh_client, keys, "testpub", HealthState("testpub")) as log:
            log("info", "publishing", rate_hz=RATE_HZ)
            pub.run(2.5)
        pub.close()
        time.sleep(0.5)  # the last samples and the token's disappearance reach the recorder
    finally:
        code, out, err = stop(recorder)
    assert code == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["event"] == "summary" and summary["drops"] == 0
    expected_nice = min(19, os.nice(0) + 10)  # default config: 10 above whatever we run at
    assert f'"nice": {expected_nice}' in err  # it says it runs at lower priority
    (path,) = (tmp_path / "rec").glob("*.mcap")
    assert_valid_mcap(path)
    got = recorded(path)
    for key, sent in pub.sent.items():
        seqs = [m["seq"] for m in got.get(key, [])]
        assert seqs == [s for s, _ in sent], f"{key}: {len(seqs)} recorded of {len(sent)} sent"
    assert any("publishing" in m["message"] for m in got[keys.log("testpub")])
    assert [m["alive"] for m in got[keys.alive("testpub")]] == [True, False]
    assert got[keys.alive("recorder")][0]["alive"] is True
    assert all(m["service"] == "testpub" for m in got[keys.health("testpub")])
    assert len(got[keys.health("testpub")]) >= 2  # queried about every second while it was up

    png = tmp_path / "fig.png"
    plot = run("hrc", "plot", str(path), "--out", str(png), timeout=120)
    assert plot.returncode == 0, plot.stderr
    assert str(png) in plot.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kill_9_then_salvage_loses_at_most_a_quarter_second(
    recorder: subprocess.Popen, pub: DataflowPublisher, tmp_path: Path
) -> None:
    try:
        pub.run(2.0)
        kill_ns = time.time_ns()
        recorder.send_signal(signal.SIGKILL)
        pub.run(0.2)  # the cell goes on; nothing of this can be in the file
        pub.close()
    finally:
        code, _, _ = stop(recorder)
    assert code == -signal.SIGKILL
    (path,) = (tmp_path / "rec").glob("*.mcap")
    fixed = tmp_path / "fixed.mcap"
    proc_s = run("services.recorder", "salvage", str(path), "--out", str(fixed), timeout=60)
    assert proc_s.returncode == 0, proc_s.stderr
    got = recorded(fixed)
    total = sum(len(v) for v in got.values())
    assert f"recovered {total} messages" in proc_s.stdout
    assert_valid_mcap(fixed)

    worst_s = 0.0
    for key, sent in pub.sent.items():
        seqs = [m["seq"] for m in got.get(key, [])]
        assert seqs == [s for s, _ in sent[: len(seqs)]], f"{key}: not a gap-free prefix"
        lost_before_kill = [stamp for _, stamp in sent[len(seqs):] if stamp < kill_ns]
        if lost_before_kill:
            worst_s = max(worst_s, (kill_ns - lost_before_kill[0]) / 1e9)
        assert len(seqs) > RATE_HZ  # more than a second of it is there
    print(f"kill -9: lost the last {worst_s * 1000:.0f} ms before the kill")
    assert worst_s <= KILL_LOSS_MAX_S

    png = tmp_path / "killed.png"  # the plot reads the unsalvaged file too, up to the cut
    plot = run("hrc", "plot", str(path), "--out", str(png), timeout=120)
    assert plot.returncode == 0, plot.stderr
    assert png.stat().st_size > 0


def test_bad_config_is_refused_with_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "rec.yaml"
    bad.write_text("chunk_max_s: -1\n")
    proc = run("services.recorder", "--config", str(bad), timeout=60)
    assert proc.returncode == 2
    assert "chunk_max_s" in proc.stderr
    unknown = tmp_path / "rec2.yaml"
    unknown.write_text("compresion: zstd\n")
    proc = run("services.recorder", "--config", str(unknown), timeout=60)
    assert proc.returncode == 2 and "compresion" in proc.stderr


def test_health_counts_messages(cell: str, recorder: subprocess.Popen, pub: DataflowPublisher,
                                zenoh_client: zenoh.Session) -> None:
    keys = Keys(cell)
    try:
        pub.run(0.5)
        pub.close()
        time.sleep(0.3)
        h = msgspec.msgpack.decode(query_one(zenoh_client, keys.health("recorder")), type=Health)
    finally:
        stop(recorder)
    assert h.counters["messages"] >= 5 * pub.seq
    assert h.counters["drops"] == 0 and h.counters["files"] == 1 and h.ok
    assert h.counters["payload_bytes"] > 0
