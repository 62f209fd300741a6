"""Run the cell's processes the way a process supervisor would: start, watch, restart with back-off.

Each process writes its output to its own log file; a crashed process is restarted after a delay
that doubles with each crash in a row (up to a cap) and resets once it has stayed up a while. A
process that exits with EXIT_REFUSED (every service's "refusing to start": a bad config or bad
arguments) is not restarted: it would refuse again, and its message would be buried in restarts.
"""

from __future__ import annotations

import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 8.0
STABLE_AFTER_S = 10.0  # up this long: the next crash starts the back-off again
EXIT_REFUSED = 2  # a service's exit code for a refused config or command line (argparse's too)
REFUSAL_TAIL_LINES = 4  # lines of the log kept as the reason of a refusal


@dataclass
class Managed:
    """One supervised process."""

    name: str
    argv: list[str]
    log_dir: Path
    env: dict[str, str] | None = None
    restart: bool = True
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    restarts: int = 0
    crashes: list[tuple[float, int]] = field(default_factory=list)  # (time, exit code)
    next_start: float = 0.0
    backoff: float = BACKOFF_FIRST_S
    refused: str | None = None  # the process's own words when it exited with EXIT_REFUSED
    log_offset: int = 0  # where this start's output begins in the log

    @property
    def log_path(self) -> Path:
        """Where this process's stdout and stderr go."""
        return self.log_dir / f"{self.name}.log"

    def start(self) -> None:
        """Start (or restart) the process."""
        log = self.log_path.open("ab")
        self.log_offset = log.tell()
        self.proc = subprocess.Popen(self.argv, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                     start_new_session=True)
        log.close()
        self.started_at = time.monotonic()

    @property
    def alive(self) -> bool:
        """True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def check(self, now: float) -> str | None:
        """Restart a crashed process when its back-off has passed; returns an event or None."""
        if self.proc is None:
            return None
        code = self.proc.poll()
        if code is None:
            if now - self.started_at > STABLE_AFTER_S:
                self.backoff = BACKOFF_FIRST_S
            return None
        if not self.restart:
            return None
        if code == EXIT_REFUSED:
            self.restart = False
            self.crashes.append((now, code))
            self.refused = self.output_tail() or f"exit {code}, no message (log {self.log_path})"
            return f"{self.name} refused to start (exit {code}); not restarting: {self.refused}"
        if self.next_start == 0.0:
            self.crashes.append((now, code))
            self.next_start = now + self.backoff
            return f"{self.name} exited with {code}; restarting in {self.backoff:.1f} s"
        if now >= self.next_start:
            self.next_start = 0.0
            self.backoff = min(self.backoff * 2.0, BACKOFF_MAX_S)
            self.restarts += 1
            self.start()
            return f"{self.name} restarted (restart {self.restarts})"
        return None

    def output_tail(self, lines: int = REFUSAL_TAIL_LINES) -> str:
        """The last non-empty lines this start wrote to its log, joined by " | "."""
        try:
            with self.log_path.open("rb") as f:
                f.seek(self.log_offset)
                text = f.read().decode("utf-8", "replace")
        except OSError:
            return ""
        kept = [ln.strip() for ln in text.splitlines() if ln.strip()]
        return " | ".join(kept[-lines:])

    def stop(self, timeout: float = 8.0) -> int | None:
        """SIGTERM, wait, SIGKILL if needed; returns the exit code."""
        self.restart = False
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def kill9(self) -> None:
        """SIGKILL now (fault injection)."""
        if self.alive:
            assert self.proc is not None
            self.proc.kill()
