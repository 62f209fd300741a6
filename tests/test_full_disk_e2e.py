"""A full disk under the recorder: said once, health not ok, the file kept, the summary still written
(issue 16, attack 7).

The attack: the recordings on a 2 MB tmpfs. Before, 7214 write errors left not one log line, and
hrc up then salvaged into the same full directory, died with ENOSPC, printed no summary, wrote no
--summary file and left a 0-byte .salvaged.mcap. Here: the recorder logs the failure once (and then
at most every 10 s), its health is not ok, what it wrote up to the failure is a whole-chunk file;
hrc up salvages it elsewhere (the run directory, on another file system), prints and writes the
summary, and names the recording among the problems. The cell itself runs on: the robot's motion
does not depend on the recorder.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from recording import iter_messages
from tests.procs import run

pytestmark = pytest.mark.slow


@pytest.fixture
def tiny_disk(tmp_path: Path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True,
                         text=True)
    if res.returncode != 0:
        pytest.skip(f"needs root to mount a 2 MB tmpfs (a real full disk): {res.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_recordings_on_a_full_disk(tmp_path: Path, tiny_disk: Path) -> None:
    out = tmp_path / "run"
    res = run("hrc", "up", "--out", str(out), "--summary", str(out / "summary.json"), "--no-plot",
              "--recordings", str(tiny_disk), timeout=180)
    assert (out / "summary.json").exists(), res.stdout[-3000:] + res.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    why = json.dumps({k: s.get(k) for k in ("problems", "salvaged", "recording")}, indent=1)[-5000:]
    assert "run summary" in res.stdout and "No space left on device" in res.stdout, res.stdout[-3000:]
    assert s["cycles"] > 1000 and s["rsi_timeouts"] == 0, why  # the cell ran on
    assert "recording" in s["problems_by_kind"], why
    assert any("No space left on device" in p for p in s["problems"]), why
    log = [json.loads(x) for x in (tmp_path / "run" / "logs" / "recorder.log").read_text().splitlines()
           if x.startswith("{")]
    said = [ln for ln in log if ln.get("event") == "write_failed"]
    again = [ln for ln in log if ln.get("event") == "still_failing"]
    assert len(said) == 1 and "No space left" in said[0]["detail"], log[-5:]
    assert len(again) <= 2, again  # rate-limited: a run of ~10 s says it at most once more
    rec = s["counters"]["recorder"]
    assert rec["file_write_errors"] >= 1 and rec["lost"] > 0, rec
    # what was written up to the failure is kept, and salvaged where there was room
    (entry,) = [e for e in s["salvaged"] if Path(e["file"]).parent == tiny_disk]
    assert "error" not in entry and Path(entry["salvaged"]).parent == tmp_path / "run", why
    assert entry["messages"] > 100
    assert sum(1 for _ in iter_messages(entry["salvaged"])) == entry["messages"]
    assert not [f for f in tiny_disk.iterdir() if f.name.endswith(".salvaged.mcap")], why  # no 0-byte copy
