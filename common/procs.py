"""Child processes, loopback ports and kernel counters, for the tools that start the cell's
processes (``hrc up``, the tests, the benchmarks, the compose drill): one copy instead of one per tool.

No project logic: how to start ``python -m module`` with this interpreter and an
environment that finds the project, how to stop it by signal, which loopback port is free, and
how many datagrams the kernel dropped at a UDP socket (Linux /proc/net/udp), and the whole
machine's CPU counts (/proc/stat).
"""

from __future__ import annotations

import os
import signal
import site
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

from common.bus import DIE_WITH_PARENT_ENV

PROC_NET_UDP = Path("/proc/net/udp")
PROC_STAT = Path("/proc/stat")
UDP_LOCAL_FIELD = 1  # sl local rem st tx:rx tr:when retrnsmt uid timeout inode ref pointer drops
UDP_REMOTE_FIELD = 2
UDP_DROPS_FIELD = 12
STOP_TIMEOUT_S = 10.0


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port that was free on 127.0.0.1 a moment ago (TCP by default, or ``socket.SOCK_DGRAM``)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def source_root() -> Path | None:
    """The folder holding the project's packages when they run from a source tree, else None
    (installed as a wheel: the children find them in site-packages on their own)."""
    root = Path(__file__).resolve().parents[1]
    installed = {Path(p).resolve() for p in [*site.getsitepackages(), site.getusersitepackages()]}
    return None if root in installed else root


def child_env(pythonpath: Path | None = None, die_with_parent: bool = False) -> dict[str, str]:
    """This process's environment for a child: unbuffered output, ``pythonpath`` first on the
    import path (when given), and with ``die_with_parent`` the child stops when we die
    (common.bus.Stopper reads the variable)."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath) + os.pathsep + env.get("PYTHONPATH", "")
    if die_with_parent:
        env[DIE_WITH_PARENT_ENV] = str(os.getpid())
    return env


def python_argv(module: str, *args: str) -> list[str]:
    """``python -m module args`` with this interpreter."""
    return [sys.executable, "-m", module, *args]


def start(module: str, *args: str, cwd: Path | None = None, env: dict[str, str] | None = None,
          **kw: Any) -> subprocess.Popen[str]:
    """``python -m module args...`` in the background, text output captured (stdout, stderr)."""
    return subprocess.Popen(python_argv(module, *args), cwd=cwd, env=env if env is not None else child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def stop(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT_S) -> tuple[int, str, str]:
    """SIGTERM, wait, SIGKILL if it will not go; returns (exit code, stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


def run(module: str, *args: str, cwd: Path | None = None, env: dict[str, str] | None = None,
        timeout: float | None = None) -> subprocess.CompletedProcess:
    """``python -m module args...`` to completion, text output captured."""
    return subprocess.run(python_argv(module, *args), cwd=cwd, env=env if env is not None else child_env(),
                          capture_output=True, text=True, timeout=timeout, check=False)


def _hex_addr(ip: str, port: int) -> str:
    """An IPv4 address as /proc/net/udp prints it: a little-endian u32 in hex, then the port."""
    return f"{int.from_bytes(socket.inet_aton(ip), 'little'):08X}:{port:04X}"


def _udp_rows() -> list[list[str]] | None:
    try:
        lines = PROC_NET_UDP.read_text().splitlines()[1:]
    except OSError:
        return None
    return [f for f in (line.split() for line in lines) if len(f) > UDP_DROPS_FIELD]


def udp_drops_at(port: int) -> int | None:
    """Datagrams the kernel dropped at the UDP socket bound to local ``port`` (receive buffer
    full), or None when no such socket is listed or the table cannot be read."""
    for f in _udp_rows() or []:
        if int(f[UDP_LOCAL_FIELD].rsplit(":", 1)[1], 16) == port:
            return int(f[UDP_DROPS_FIELD])
    return None


def udp_drops_towards(remote_port: int, remote_ip: str = "127.0.0.1") -> int | None:
    """Datagrams the kernel dropped on the socket(s) connected to ``remote_ip:remote_port`` (the
    sum over such sockets), or None when no socket is connected there."""
    want = _hex_addr(remote_ip, remote_port)
    drops = [int(f[UDP_DROPS_FIELD]) for f in _udp_rows() or [] if f[UDP_REMOTE_FIELD] == want]
    return sum(drops) if drops else None


def cpu_totals() -> tuple[int, int, int]:
    """(busy, total, steal) jiffies of the whole machine since boot (/proc/stat's first line).

    Steal is time the hypervisor ran something else while this VM's vCPU wanted to run. These
    counts are sampled at the kernel's tick (see bench.bench_cell.all_process_jiffies)."""
    vals = [int(v) for v in PROC_STAT.read_text().splitlines()[0].split()[1:]]
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    steal = vals[7] if len(vals) > 7 else 0
    return sum(vals[:8]) - idle, sum(vals[:8]), steal
