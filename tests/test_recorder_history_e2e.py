"""Late joiners, with real processes on real Zenoh sessions: a recorder started after a service still
gets the service's start-up log lines and its last seconds, and a recorder killed with kill -9 and
started again loses nothing the publishers' history caches still hold."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
import zenoh

from common.bus import query_one
from common.messages import Health, Keys, decode
from tests.cellspec import METRE_WALLS, NO_PAYLOAD, service_config
from tests.procs import run, start, stop
from tests.recorder_util import DataflowPublisher, assert_valid_mcap, recorded, start_recorder, wait_health

pytestmark = pytest.mark.slow

RATE_HZ = 250  # per dataflow type, the RSI cycle's rate
TEST_HISTORY_S = 60.0  # the test publisher's cache: longer than any restart on a loaded machine


def test_a_late_recorder_gets_the_start_up_log_lines_and_the_last_seconds(
    cell: str, zenoh_endpoint: str, zenoh_client: zenoh.Session, tmp_path: Path
) -> None:
    keys = Keys(cell)
    conf = service_config(tmp_path, "safety_walls", cell, walls=METRE_WALLS, payload=NO_PAYLOAD)
    service = start("services.safety_walls", "--cell", cell, "--connect", zenoh_endpoint,
                    "--config", str(conf))
    rec = None
    try:
        wait_health(zenoh_client, keys, "safety_walls", service)
        time.sleep(1.0)  # its start-up lines and a second of heartbeats go out with no recorder
        before_ns = time.time_ns()  # stamped before this, a sample cannot have reached it live
        rec = start_recorder(cell, zenoh_endpoint, tmp_path / "rec")
        wait_health(zenoh_client, keys, "recorder", rec)
        time.sleep(1.0)
        health = decode(query_one(zenoh_client, keys.health("recorder")) or b"", Health)
        code, _, err = stop(rec)
        assert code == 0, err
    finally:
        if rec is not None and rec.poll() is None:
            stop(rec)
        _, _, service_err = stop(service)
    (path,) = (tmp_path / "rec").glob("*.mcap")
    assert_valid_mcap(path)
    got = recorded(path)
    events = [json.loads(line)["event"] for line in service_err.splitlines() if line.startswith("{")]
    assert events[0] == "started"
    logged = [m["message"].split(" ", 1)[0] for m in got[keys.log("safety_walls")]]
    assert logged[0] == "started"  # published before the recorder existed
    assert logged == events[: len(logged)]  # every line, in order, none twice
    status = got[keys.safety_status]
    early = [m for m in status if m["stamp_ns"] < before_ns]
    assert len(early) >= 10  # heartbeats from well before the recorder was up (50 Hz), from the cache
    assert health.counters["history_recovered"] >= len(early) + 1  # and the start-up log line
    seqs = sorted(m["seq"] for m in status)  # in the file by arrival: cache replies and live interleave
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # history then live: no gap, no repeat


def test_a_recorder_restarted_after_kill_9_loses_nothing_the_caches_hold(
    cell: str, zenoh_endpoint: str, zenoh_client: zenoh.Session, tmp_path: Path
) -> None:
    keys = Keys(cell)
    first = start_recorder(cell, zenoh_endpoint, tmp_path / "a")
    second = None
    pub = DataflowPublisher(zenoh_client, keys, RATE_HZ, history_s=TEST_HISTORY_S)
    try:
        wait_health(zenoh_client, keys, "recorder", first)
        pub.run(2.0)
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        kill_ns = time.time_ns()
        pub.run(0.5)  # the cell goes on while no recorder runs
        second = start_recorder(cell, zenoh_endpoint, tmp_path / "b")
        pub.run(1.0, until=lambda: query_one(zenoh_client, keys.health("recorder"), timeout=0.2) is not None)
        up_ns = time.time_ns()
        pub.run(1.0)
        time.sleep(0.5)
        code, _, err = stop(second)
        assert code == 0, err
    finally:
        pub.close()
        for p in (first, second):
            if p is not None and p.poll() is None:
                stop(p)
    (killed,) = (tmp_path / "a").glob("*.mcap")
    fixed = tmp_path / "a-fixed.mcap"
    salvage = run("services.recorder", "salvage", str(killed), "--out", str(fixed), timeout=60)
    assert salvage.returncode == 0, salvage.stderr
    (restarted,) = (tmp_path / "b").glob("*.mcap")
    assert_valid_mcap(restarted)
    before, after = recorded(fixed), recorded(restarted)
    for key, sent in pub.sent.items():
        a = sorted(m["seq"] for m in before.get(key, []))
        b = sorted(m["seq"] for m in after.get(key, []))  # by arrival in the file: cache and live mix
        assert b == list(range(b[0], b[-1] + 1)), f"{key}: a gap or a repeat in the second file"
        assert b[-1] == sent[-1][0], f"{key}: the end is missing"
        missing = sorted({s for s, _ in sent} - set(a) - set(b))
        assert not missing, f"{key}: {len(missing)} samples in neither file, from seq {missing[0]}"
        assert b[0] <= a[-1] + 1  # the second file starts where the first was cut, or before
        stamps = dict(sent)
        assert stamps[b[0]] < kill_ns < up_ns  # it holds what went out while no recorder ran
    print(f"restart: down {(up_ns - kill_ns) / 1e9:.2f} s, nothing lost "
          f"(overlap {a[-1] - b[0] + 1} samples per key)")
