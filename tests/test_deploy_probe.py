"""hrc.cell.probe --tcp, the healthcheck of the router made from this project's image
(deploy/overrides/router-image.yml): exit 0 only while the port accepts connections."""

from __future__ import annotations

import socket
import subprocess
import sys

from tests.procs import REPO, env


def probe(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hrc.cell.probe", *args], cwd=REPO, env=env(),
                          capture_output=True, text=True, timeout=30)


def test_tcp_probe_is_ok_while_a_listener_accepts_and_fails_once_it_is_gone() -> None:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    try:
        res = probe("--tcp", f"127.0.0.1:{port}")
        assert res.returncode == 0, res.stdout + res.stderr
        assert "accepts connections" in res.stdout
    finally:
        srv.close()
    res = probe("--tcp", f"127.0.0.1:{port}", "--timeout", "1")
    assert res.returncode == 1
    assert f"127.0.0.1:{port}" in res.stdout and "refused" in res.stdout.lower()


def test_tcp_probe_refuses_an_address_without_a_port() -> None:
    for bad in ("127.0.0.1", "127.0.0.1:http", ":7447"):
        res = probe("--tcp", bad)
        assert res.returncode == 1, bad
        assert "not HOST:PORT" in res.stdout, (bad, res.stdout)
