"""A service with a wrong password says so (issue 16, counters and messages).

Before, a wrong password left no error anywhere: the service logged "started", and hrc up said "no
health answer" after 30 s. Now the service logs that it has no Zenoh link (with Zenoh's own line
about the refused handshake above it), and hrc up quotes that line for the service that never came.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hrc import zenohcfg
from tests.procs import run

pytestmark = pytest.mark.slow


def test_a_wrong_password_is_named_by_the_service_and_by_hrc_up(tmp_path: Path) -> None:
    inst = tmp_path / "inst"
    zenohcfg.prepare_run(inst)
    conf_file = inst / "zenoh" / "controller.json5"
    header, body = [], []
    for line in conf_file.read_text().splitlines():
        (header if line.startswith("//") else body).append(line)
    conf = json.loads("\n".join(body))
    conf["transport"]["auth"]["usrpwd"]["password"] = "not-the-controllers-password"
    conf_file.write_text("\n".join(header) + "\n" + json.dumps(conf, indent=1) + "\n")
    out = tmp_path / "run"
    res = run("hrc", "up", "--out", str(out), "--zenoh-dir", str(inst / "zenoh"), "--scenario", "push",
              "--no-plot", timeout=180)
    text = res.stdout + res.stderr
    assert res.returncode == 3, text[-3000:]  # the services did not all come alive
    assert "controller's log says: no_link" in text, text[-3000:]
    log = (out / "logs" / "controller.log").read_text()
    lines = [json.loads(x) for x in log.splitlines() if x.startswith("{")]
    no_link = [ln for ln in lines if ln.get("event") == "no_link"]
    assert len(no_link) == 1 and "refused this identity's credentials" in no_link[0]["detail"], log[-2000:]
    assert "OpenSyn" in log  # Zenoh's own line: the router answered the handshake with a close
