"""The recorder's MCAP writer alone: every type back out of the file, schemas, chunks, rotation."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import jsonschema
import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from common.messages import (
    TYPE_BY_TOPIC,
    ApprovedCommand,
    Intention,
    Keys,
    MotionCommand,
    SafetyStatus,
    Wrench,
    Zone,
    encode,
)
from common.samples import messages_of_every_type
from recording import RecordingWriter, salvage, schemas
from services.recorder.config import RecorderConfig
from tests.recorder_util import assert_valid_mcap

CELL = "wcell"
KEYS = Keys(CELL)
TYPE_BY_NAME = {schemas.schema_name(k): k for k in schemas.MESSAGE_TYPES}


class FakeClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def make_writer(tmp_path: Path, clock: FakeClock | None = None, **cfg: object) -> RecordingWriter:
    config = RecorderConfig(output_dir=str(tmp_path / "rec"), **cfg)
    return RecordingWriter(config, CELL, clock=clock or time.monotonic)


@pytest.mark.parametrize("kind", schemas.MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_generated_schema_is_valid_json_schema_with_object_top(kind: type) -> None:
    schema = schemas.struct_schema(kind)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["type"] == "object"
    assert "$ref" not in schema  # Foxglove wants the object itself at the top
    assert set(schema["required"]) >= {"type"}  # the msgspec tag is written and required
    text = json.dumps(schema)
    for name in ("Intention", "Zone"):
        if f"#/$defs/{name}" in text:
            assert schema["$defs"][name]["type"] == "integer"  # enums recorded as integers


def test_every_type_written_and_read_back(tmp_path: Path) -> None:
    w = make_writer(tmp_path)
    sent: dict[str, list[msgspec.Struct]] = {}
    t0 = time.time_ns()
    for seq in range(1, 21):
        for key, msg in messages_of_every_type(KEYS, seq, t0 + seq):
            w.write(key, encode(msg), t0 + seq)
            sent.setdefault(key, []).append(msg)
    log_line = {"t": 1.25, "service": "controller", "level": "warn", "event": "late", "ipoc": 7}
    w.write(KEYS.log("controller"), json.dumps(log_line).encode(), t0)
    w.write(KEYS.log("controller"), b"\xff not json", t0)
    w.write_liveliness(KEYS.alive("controller"), True, t0)
    w.write_liveliness(KEYS.alive("controller"), False, t0 + 5)
    w.write(KEYS.wrench, b"\x93\x01\x02", t0)  # a msgpack array, not a Wrench
    w.close()

    assert len(w.stats.files) == 1
    path = Path(w.stats.files[0])
    got = assert_valid_mcap(path)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    derived = {f"{KEYS.prefix}/foxglove/tf", f"{KEYS.prefix}/foxglove/scene"}  # no walls: no scene config
    assert topics == {*sent, KEYS.log("controller"), KEYS.alive("controller"), w.undecodable_topic, *derived}
    assert len(topics) == len(summary.channels)  # one channel per key
    schema_by_name = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    for _topic, name, obj, _ in got:
        jsonschema.validate(obj, schema_by_name[name], cls=jsonschema.Draft202012Validator)
        assert isinstance(obj, dict)

    for key, msgs in sent.items():
        back = [o for t, n, o, _ in got if t == key and n != "hrc.Undecodable"]
        kind = type(msgs[0])
        assert [msgspec.convert(o, kind) for o in back] == msgs, key
        if key.endswith(tuple(TYPE_BY_TOPIC)):
            assert {n for t, n, _, _ in got if t == key} == {schemas.schema_name(kind)}

    logs = [o for t, _, o, _ in got if t == KEYS.log("controller")]
    assert logs[0]["level"] == schemas.LOG_LEVELS["warn"] and logs[0]["name"] == "controller"
    assert logs[0]["timestamp"] == {"sec": 1, "nsec": 250_000_000}
    assert logs[0]["message"].startswith("late") and '"ipoc":7' in logs[0]["message"]
    assert logs[1]["level"] == 0 and "not json" in logs[1]["message"]
    alive = [o["alive"] for t, _, o, _ in got if t == KEYS.alive("controller")]
    assert alive == [True, False]
    (raw,) = [o for t, _, o, _ in got if t == w.undecodable_topic]
    assert raw["key"] == KEYS.wrench and raw["size"] == 3
    assert w.stats.undecodable == 1 and w.stats.log_unparsed == 1
    assert w.stats.messages == len(got)


def test_undecodable_dropped_when_configured(tmp_path: Path) -> None:
    w = make_writer(tmp_path, keep_undecodable=False)
    w.write(KEYS.command, b"nonsense", 1)
    w.write(KEYS.wrench, encode(messages_of_every_type(KEYS, 1, 1)[0][1]), 2)
    w.close()
    got = assert_valid_mcap(Path(w.stats.files[0]))
    assert [t for t, *_ in got] == [KEYS.wrench]
    assert w.stats.undecodable == 1


def test_chunk_closed_by_time_so_an_open_file_is_salvageable(tmp_path: Path) -> None:
    clock = FakeClock()
    w = make_writer(tmp_path, clock, chunk_max_s=0.2)
    stamp = time.time_ns()
    for seq in range(1, 11):
        w.write(KEYS.wrench, encode(messages_of_every_type(KEYS, seq, stamp)[0][1]), stamp)
    path = w.current_path
    assert path is not None
    size_before = path.stat().st_size
    clock.t += 0.19
    w.tick()
    assert path.stat().st_size == size_before  # younger than chunk_max_s: still open
    clock.t += 0.02
    w.tick()
    assert path.stat().st_size > size_before  # closed by age and flushed to the OS
    copy = tmp_path / "killed.mcap"
    shutil.copy(path, copy)  # what a kill -9 would leave now: no summary, no footer
    result = salvage(copy, tmp_path / "fixed.mcap")
    assert not result.complete and result.messages == 10
    assert len(assert_valid_mcap(tmp_path / "fixed.mcap")) == 10
    w.close()


def _seqs(files: list[str]) -> list[int]:
    out = []
    for f in files:
        out += [o["seq"] for t, _, o, _ in assert_valid_mcap(Path(f)) if t == KEYS.command]
    return out


def test_rotation_by_size_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    w = make_writer(tmp_path, chunk_bytes=8192, rotate_bytes=40_000, compression="lz4")
    n = 3000
    for seq in range(1, n + 1):
        w.write(KEYS.command, encode(messages_of_every_type(KEYS, seq, seq)[2][1]), seq)
    w.close()
    assert len(w.stats.files) >= 3
    for f in w.stats.files[:-1]:
        assert Path(f).stat().st_size < 40_000 + 8192 + 4096  # at most one chunk and a summary over
    assert _seqs(w.stats.files) == list(range(1, n + 1))


def test_rotation_by_duration_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    clock = FakeClock()
    w = make_writer(tmp_path, clock, rotate_s=1.0)
    n = 100
    for seq in range(1, n + 1):
        w.write(KEYS.command, encode(messages_of_every_type(KEYS, seq, seq)[2][1]), seq)
        clock.t += 0.05
        w.tick()
    w.close()
    assert len(w.stats.files) == 5  # 100 x 0.05 s in files of 1 s
    assert _seqs(w.stats.files) == list(range(1, n + 1))
    assert len(set(w.stats.files)) == len(w.stats.files)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec3 = st.tuples(finite, finite, finite)
vec6 = st.tuples(finite, finite, finite, finite, finite, finite)
i64 = st.integers(0, 2**63 - 1)
words = st.text(max_size=20)

any_message = st.one_of(
    st.builds(Wrench, seq=i64, stamp_ns=i64, force=vec3, torque=vec3, valid=st.booleans(),
              status=st.integers(0, 2**32 - 1), biased=st.booleans()),
    st.builds(MotionCommand, seq=i64, stamp_ns=i64, ipoc=i64, delta=vec6, velocity=vec6,
              intention=st.lists(st.sampled_from(Intention), max_size=6).map(tuple), b_v=vec6,
              m_v=vec6, tank_energy=vec6, model=words),
    st.builds(ApprovedCommand, seq=i64, stamp_ns=i64, ipoc=i64, delta=vec6,
              zones=st.lists(st.sampled_from(Zone), max_size=6).map(tuple), scaled=st.booleans()),
    st.builds(SafetyStatus, seq=i64, stamp_ns=i64, ok=st.booleans(), latched=st.booleans(),
              reasons=st.lists(words, max_size=3).map(tuple)),
)


@settings(max_examples=150, deadline=None)
@given(msg=any_message)
def test_json_of_any_message_fits_its_schema_and_round_trips(msg: msgspec.Struct) -> None:
    schema = schemas.struct_schema(type(msg))
    data = msgspec.json.encode(msg)
    obj = json.loads(data)
    jsonschema.validate(obj, schema, cls=jsonschema.Draft202012Validator)
    assert msgspec.json.decode(data, type=type(msg)) == msg


def test_non_finite_floats_are_recorded_as_null(tmp_path: Path) -> None:
    w = make_writer(tmp_path)
    bad = Wrench(seq=1, stamp_ns=1, force=(float("nan"), 0.0, float("inf")), torque=(0.0,) * 3,
                 valid=False)
    w.write(KEYS.wrench, encode(bad), 1)
    w.close()
    ((_, _, obj, _),) = assert_valid_mcap(Path(w.stats.files[0]))
    assert obj["force"] == [None, 0.0, None]


FULL_DISK_SCRIPT = r"""
import json, resource, signal, sys, time
from pathlib import Path
from common.messages import Keys, encode
from common.samples import messages_of_every_type
from services.recorder.config import RecorderConfig
from recording import RecordingWriter
out, limit, n = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # past the limit a write fails (EFBIG), as ENOSPC would
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
t = [1000.0]
w = RecordingWriter(RecorderConfig(output_dir=str(out), chunk_bytes=4096, compression="none"), "wcell",
                    clock=lambda: t[0])
keys, sent, failed_seen = Keys("wcell"), 0, ""
for seq in range(1, n + 1):
    for key, msg in messages_of_every_type(keys, seq, 10 ** 18 + seq):
        w.write(key, encode(msg), 10 ** 18 + seq)
        sent += 1
    t[0] += 0.01
    w.tick()
    failed_seen = failed_seen or w.failed
w.close()
s = w.stats
print(json.dumps({"sent": sent, "messages": s.messages, "lost": s.lost, "write_errors": s.write_errors,
                  "failed": failed_seen, "files": s.files}))
"""


def test_a_full_disk_keeps_the_file_up_to_its_last_whole_chunk_and_counts_the_rest(tmp_path: Path) -> None:
    """A write that the kernel refuses (here the file-size limit, EFBIG; a full disk gives ENOSPC the
    same way): no exception leaves the writer, the file is cut back to its last whole chunk, what
    could not be written is counted, and a salvage gets back exactly what was counted as written."""
    import subprocess
    import sys

    limit = 120_000
    res = subprocess.run([sys.executable, "-c", FULL_DISK_SCRIPT, str(tmp_path / "rec"), str(limit), "400"],
                         capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1], timeout=60)
    assert res.returncode == 0, res.stderr[-3000:]
    r = json.loads(res.stdout.strip().splitlines()[-1])
    assert r["write_errors"] >= 1 and "large" in r["failed"].lower(), r  # EFBIG: "File too large"
    assert r["lost"] > 0 and r["messages"] > 0
    files = [Path(f) for f in r["files"] if Path(f).exists()]
    assert files and all(f.stat().st_size <= limit for f in files)
    kept = 0
    for f in files:
        dst = tmp_path / (f.stem + ".salvaged.mcap")
        kept += salvage(f, dst).messages
        assert_valid_mcap(dst)
    assert kept == r["messages"], r  # what it counted written is what the file holds


def test_memory_holds_the_open_chunk_not_an_index_per_chunk_of_the_file(tmp_path: Path) -> None:
    """Each closed chunk's index goes to an unnamed temporary file until the summary is written: the
    writer's memory does not grow with the length of the file (it did by about 1 KB a chunk of this
    traffic, more with more channels, at 5 chunks a second), and the finished file's summary holds
    every chunk index."""
    import gc
    import tracemalloc

    clock = FakeClock()
    w = make_writer(tmp_path, clock, compression="none")
    t0 = time.time_ns()

    def chunks(n: int, start: int) -> None:
        for i in range(start, start + n):
            for key, msg in messages_of_every_type(KEYS, i, t0 + i):
                w.write(key, encode(msg), t0 + i)
            clock.t += 0.25  # past chunk_max_s: every round is its own chunk
            w.tick()

    chunks(200, 1)  # warm-up: every channel, schema and route exists
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    chunks(3000, 201)
    gc.collect()
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(before, "filename"))
    tracemalloc.stop()
    assert grown < 300_000, f"{grown} bytes for 3000 chunks"  # kept in memory: 2.8 MB
    w.close()
    with open(w.stats.files[0], "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) == 3200 == w.stats.chunks
    assert sum(1 for _ in assert_valid_mcap(Path(w.stats.files[0]))) == w.stats.messages
