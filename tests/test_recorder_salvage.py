"""Salvage: a file cut anywhere gives back exactly the messages of its whole chunks, as a valid file."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from common.messages import Keys, encode
from common.samples import messages_of_every_type
from recording import NotMcapError, RecordingWriter, default_out, iter_messages, salvage
from services.recorder.config import RecorderConfig
from tests.procs import run
from tests.recorder_util import assert_valid_mcap

KEYS = Keys("scell")
N = 400


@pytest.fixture(scope="module")
def whole_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[int, int, int]]]:
    """A finished recording with many small chunks, and (chunk end offset, messages, start offset)."""
    out = tmp_path_factory.mktemp("salvage")
    w = RecordingWriter(RecorderConfig(output_dir=str(out), chunk_bytes=4096, foxglove=False), KEYS.cell)
    for seq in range(1, N + 1):
        for i, (key, msg) in enumerate(messages_of_every_type(KEYS, seq, seq)[:3]):
            w.write(key, encode(msg), 3 * seq + i)  # distinct log times: chunks do not overlap
    w.close()
    path = Path(w.stats.files[0])
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for idx in summary.chunk_indexes:
            n = sum(1 for _ in reader.iter_messages(starting_at=idx.message_start_time,
                                                   ending_at=idx.message_end_time))
            chunks.append((idx.chunk_start_offset + idx.chunk_length, n, idx.chunk_start_offset))
    assert len(chunks) > 20
    return path, chunks


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0))
def test_cut_anywhere_recovers_exactly_the_whole_chunks(
    whole_file: tuple[Path, list[tuple[int, int, int]]], tmp_path: Path, cut: float
) -> None:
    path, chunks = whole_file
    data = path.read_bytes()
    data_end = chunks[-1][0]
    at = 8 + round(cut * (data_end - 8))
    cut_file = tmp_path / "cut.mcap"
    cut_file.write_bytes(data[:at])
    out = tmp_path / "cut.salvaged.mcap"
    result = salvage(cut_file, out)
    # messages in chunks that end at or before the cut
    expected = sum(n for end, n, _ in chunks if end <= at)
    assert result.messages == expected
    got = assert_valid_mcap(out)
    assert len(got) == expected
    seqs = [o["seq"] for t, _, o, _ in got if t == KEYS.wrench]
    assert seqs == list(range(1, len(seqs) + 1))  # a prefix, in order, nothing doubled


def test_whole_file_salvages_completely(whole_file: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = whole_file
    result = salvage(path, tmp_path / "again.mcap")
    assert result.complete and result.messages == 3 * N
    assert len(assert_valid_mcap(tmp_path / "again.mcap")) == 3 * N
    assert sum(1 for _ in iter_messages(path)) == 3 * N


def test_corrupt_chunk_stops_the_salvage_there(whole_file: tuple[Path, list], tmp_path: Path) -> None:
    path, chunks = whole_file
    data = bytearray(path.read_bytes())
    start, end = chunks[3][2], chunks[3][0]
    data[(start + end) // 2] ^= 0xFF  # inside the fourth chunk's compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    result = salvage(bad, tmp_path / "bad.out.mcap")
    assert result.messages == sum(n for _, n, _ in chunks[:3])
    assert not result.complete and "CHUNK" in result.reason


def test_not_an_mcap_file_is_refused(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not mcap")
    with pytest.raises(NotMcapError):
        salvage(junk, tmp_path / "x.mcap")
    with pytest.raises(ValueError):
        salvage(junk, junk)


def test_salvage_command_prints_the_count(whole_file: tuple[Path, list], tmp_path: Path) -> None:
    path, chunks = whole_file
    cut = tmp_path / "rec.mcap"
    cut.write_bytes(path.read_bytes()[: chunks[4][0] + 10])
    proc = run("services.recorder", "salvage", str(cut), timeout=60)
    assert proc.returncode == 0, proc.stderr
    expected = sum(n for _, n, _ in chunks[:5])
    assert f"recovered {expected} messages" in proc.stdout
    assert len(assert_valid_mcap(default_out(cut))) == expected
    bad = run("services.recorder", "salvage", str(tmp_path / "missing.mcap"), timeout=60)
    assert bad.returncode == 2 and "missing.mcap" in bad.stderr
