"""Start project processes for tests the way a user would, from the repo root (common.procs with
the repository's paths), and stop them by signal."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

from common import procs
from common.procs import stop

__all__ = ["REPO", "alive", "children", "env", "run", "signal_and_collect", "start", "stop", "until_exists"]

REPO = Path(__file__).resolve().parents[1]
RUN_TIMEOUT_S = 300.0


def env() -> dict[str, str]:
    """The environment for a child process: the repo importable, unbuffered output."""
    return procs.child_env(REPO)


def start(module: str, *args: str, **kw: object) -> subprocess.Popen:
    """``python -m module args...`` from the repo root, output captured."""
    return procs.start(module, *args, cwd=REPO, env=env(), **kw)


def run(module: str, *args: str, timeout: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    """Run ``python -m module args...`` from the repo root to completion."""
    return procs.run(module, *args, cwd=REPO, env=env(), timeout=timeout)


def children(pid: int) -> list[int]:
    """The process's direct children (Linux /proc); none once it is gone."""
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def alive(pids: list[int]) -> list[int]:
    """Those of ``pids`` still running (a zombie, waiting for its parent to reap it, is not)."""
    def state(pid: int) -> str:
        try:
            return Path(f"/proc/{pid}/status").read_text().split("State:")[1].split("\n")[0].lower()
        except (OSError, IndexError):
            return "zombie"

    return [p for p in pids if "zombie" not in state(p)]


def until_exists(path: Path, proc: subprocess.Popen, timeout: float, every_s: float = 0.1) -> bool:
    """Poll until ``path`` exists, ``proc`` exits or ``timeout`` s pass; True if it exists."""
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(every_s)
    return path.exists()


def signal_and_collect(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 120.0
                       ) -> tuple[str, str]:
    """Send ``sig`` and wait for the process's (stdout, stderr); killed if it is still there after."""
    try:
        proc.send_signal(sig)
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
