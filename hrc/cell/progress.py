"""What ``hrc up`` shows while it runs: the commands to watch the run, and a live progress line.

- :func:`watch_commands`: the exact ``hrc monitor`` and ``hrc foxglove`` command lines for this run
  (``--run DIR``: its run.json names the router and the read-only (monitor) credentials file);
- :class:`Progress`: one line, redrawn twice a second on a terminal only (phase of the scenario,
  cycles, the fresh ratio and holds as robot_gw counts them, the TCP speed from the robot's executed
  steps over its own cycles, never from when the states arrived).
  When stdout is not a terminal nothing is drawn, so logs and pipes get only the summary.
"""

from __future__ import annotations

import math
import shlex
import sys
import threading
import time
from pathlib import Path
from typing import TextIO

import zenoh

from common.bus import query_one
from common.messages import Health, Keys, RobotState, decode_or_none
from core.units import MM_PER_M
from sim import profiles

REDRAW_S = 0.5
SPEED_WINDOW_S = 0.1  # the speed is the distance over the last this many seconds of poses


def watch_commands(cell: str, endpoint: str, monitor_conf: str | Path,
                   run_dir: str | Path | None = None) -> list[str]:
    """Command lines that watch this run from another terminal (read-only credentials): with the run
    directory, ``--run DIR`` (its run.json holds the rest); else the cell, credentials and router."""
    if run_dir is not None:
        return [shlex.join(["hrc", "monitor", "--run", str(run_dir)]),
                shlex.join(["hrc", "foxglove", "--run", str(run_dir), "--port", "8765"])]
    common = ["--cell", cell, "--zenoh", str(monitor_conf), "--connect", endpoint]
    return [shlex.join(["hrc", "monitor", *common, "--mode", "client"]),
            shlex.join(["hrc", "foxglove", *common, "--port", "8765"])]


class StepSpeed:
    """The TCP speed from the robot's executed steps: the mean length of the translation steps of the
    last ``window`` cycles (RobotState.last_step, m per cycle) over the cycle time. Counted in the
    robot's cycles, so states that reach hrc up late or bunched do not change it."""

    def __init__(self, cycle_s: float, window: int) -> None:
        self.cycle_s, self.window = cycle_s, max(1, window)
        self.steps: dict[int, float] = {}  # IPOC -> step length, m

    def add(self, ipoc: int, step_xyz: tuple[float, float, float] | list[float]) -> None:
        """One robot state's executed step (a repeated IPOC counts once)."""
        self.steps[ipoc] = math.hypot(*step_xyz)
        while len(self.steps) > self.window:
            del self.steps[min(self.steps)]

    def mps(self) -> float | None:
        """The speed in m/s (None before the first state)."""
        if not self.steps:
            return None
        return sum(self.steps.values()) / len(self.steps) / self.cycle_s


class Progress:
    """The live progress line: a robot-state subscriber and a 1 s health query of robot_gw."""

    def __init__(self, session: zenoh.Session, keys: Keys, profile: profiles.Profile | None,
                 out: TextIO = sys.stdout, cycle_s: float = 0.004) -> None:
        self.session, self.keys, self.out = session, keys, out
        self.phases = sorted(profiles.phases(profile).items(), key=lambda kv: kv[1][0]) if profile else []
        self.t0 = time.monotonic()
        self.lock = threading.Lock()
        self.speed = StepSpeed(cycle_s, round(SPEED_WINDOW_S / cycle_s))
        self.health: Health | None = None
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(keys.robot_state, self._on_state)
        self._thread = threading.Thread(target=self._loop, name="hrc-up-progress", daemon=True)
        self._thread.start()

    def _on_state(self, sample: zenoh.Sample) -> None:
        s = decode_or_none(sample.payload.to_bytes(), RobotState)
        if s is None:
            return
        with self.lock:
            self.speed.add(s.last_step_ipoc or s.ipoc, s.last_step[0:3])

    def phase(self, t: float) -> str:
        """The scenario's phase at ``t`` s after RSI_ON ("running" without a scenario)."""
        for name, (start, end) in self.phases:
            if start <= t < end:
                return name
        return "running" if not self.phases else "after the scenario"

    def line(self) -> str:
        """The progress line now."""
        t = time.monotonic() - self.t0
        with self.lock:
            mps = self.speed.mps()
            h = self.health
        speed = "-" if mps is None else f"{mps * MM_PER_M:6.1f} mm/s"
        cycles = fresh = holds = "-"
        if h is not None:
            c = h.counters
            packets = c.get("packets", 0)
            cycles = str(packets)
            holds = str(c.get("holds", 0))
            if packets:
                fresh = f"{100.0 * c.get('applied_same_ipoc', 0) / packets:5.1f} %"
        return (f"hrc up: {t:6.1f} s  phase {self.phase(t):<24} cycles {cycles:>6}  fresh {fresh}  "
                f"speed {speed}  holds {holds}")

    def _loop(self) -> None:
        last_health = 0.0
        while not self._stop.wait(REDRAW_S):
            if time.monotonic() - last_health >= 1.0:
                last_health = time.monotonic()
                data = query_one(self.session, self.keys.health("robot_gw"), timeout=0.5)
                health = decode_or_none(data, Health) if data is not None else None
                if health is not None:
                    with self.lock:
                        self.health = health
            self.out.write("\r\x1b[K" + self.line())
            self.out.flush()

    def close(self) -> None:
        """Stop drawing; leave the last line on the screen."""
        self._stop.set()
        self._thread.join(2.0)
        self.out.write("\n")
        self.out.flush()
        self._sub.undeclare()


def start(session: zenoh.Session, keys: Keys, profile: profiles.Profile | None,
          quiet: bool = False, out: TextIO = sys.stdout, cycle_s: float = 0.004) -> Progress | None:
    """A progress line when ``out`` is a terminal (and not quiet); None otherwise: nothing extra."""
    if quiet or not out.isatty():
        return None
    return Progress(session, keys, profile, out, cycle_s)


class RunExtras:
    """Everything ``hrc up`` shows besides its own lines, behind one object so that up.py calls it
    in three places: at start (watch commands, the live Foxglove view), at RSI_ON, at the end."""

    def __init__(self, args: object, session: zenoh.Session, keys: Keys, endpoint: str,
                 monitor_conf: str | Path, scene_from: str | Path | None, say: object,
                 cycle_s: float = 0.004, run_dir: str | Path | None = None) -> None:
        self.session, self.keys, self.cycle_s = session, keys, cycle_s
        self.quiet = bool(getattr(args, "quiet", False))
        self.progress: Progress | None = None
        self.live = None
        for line in watch_commands(keys.cell, endpoint, monitor_conf, run_dir):
            say(f"hrc up: watch it: {line}")  # type: ignore[operator]
        port = getattr(args, "foxglove", None)
        if port is not None:
            from hrc.tools import foxglove_live

            try:
                self.live = foxglove_live.start(session, keys.cell, port, scene_from)
            except RuntimeError as exc:  # the port is taken: the run goes on without the view
                say(f"hrc up: no Foxglove live view: {exc}")  # type: ignore[operator]

    def on_go(self, profile: profiles.Profile | None) -> None:
        """RSI_ON: start the progress line (on a terminal only)."""
        self.progress = start(self.session, self.keys, profile, self.quiet, cycle_s=self.cycle_s)

    def close(self) -> None:
        """Stop the progress line and the live view (before the session closes)."""
        if self.progress is not None:
            self.progress.close()
            self.progress = None
        if self.live is not None:
            self.live.close()
            self.live = None
