"""Does the robot's observed cycle match the cell spec? A pure check of the IPOC stream.

The robot is the clock: one packet per cycle, its IPOC growing by ``ipoc_per_cycle`` each time. A
service whose cycle differs from the robot's scales every per-cycle limit wrongly (safety_walls'
250 mm/s cap at 12 ms on a 4 ms robot is 750 mm/s), so each service feeds this check with what it
sees (robot_gw: each packet's IPOC and kernel arrival time; controller and safety_walls: each
RobotState's IPOC and stamp) and holds until it matches. After ``window`` steps it decides once per
IPOC stream:

- a lost packet is not a mismatch: a step of k cycles (k >= 1 whole cycles) over k cycles' time is
  one cycle each; but most steps must be exactly one cycle, and almost none off the cycle's grid;
- jitter is not a mismatch: the period is the median over the window of each step's time divided
  by its cycles, within ``tolerance`` (relative) of the spec's cycle.

A match holds until the stream restarts (an IPOC going back or jumping far: the robot restarted
RSI), which starts a new window; a mismatch is final for the process. Pure: no clock, no I/O.
"""

from __future__ import annotations

import statistics
import sys
from collections.abc import Callable
from typing import Any

from core.units import NS_PER_MS

PENDING, MATCH, MISMATCH = "pending", "match", "mismatch"

WINDOW_STEPS = 25
"""Steps judged (0.1 s at 4 ms): within safety_walls' own arming time, short of any motion."""
PERIOD_TOLERANCE = 0.4
"""Relative: a median period within cycle / 1.4 .. cycle * 1.4 matches (4 ms against 12 ms never does)."""
MIN_SINGLE_SHARE = 0.5
"""Share of steps that must be exactly one cycle (a link losing every other packet is not a cell)."""
MAX_OFF_GRID_SHARE = 0.1
"""Share of steps that may fall off the cycle's grid (not a whole number of cycles)."""
RESTART_CYCLES = 1000
"""An IPOC step beyond this many cycles, or backwards, is a new stream (RSI restarted)."""
PENDING_REASON = "robot cycle not yet confirmed against the cell spec"
"""A service's hold reason while the window is filling (safety_walls' veto reason)."""
MISMATCH_REASON = "robot cycle is not the cell spec's"
CHECK_STATES = {PENDING: 0, MATCH: 1, MISMATCH: 2}
"""The ``cycle_check`` health counter's values."""


class CycleCheck:
    """Decide, once per IPOC stream, whether the observed cycle is the spec's (see the module doc)."""

    def __init__(self, cycle_s: float, ipoc_per_cycle: int, window: int = WINDOW_STEPS,
                 tolerance: float = PERIOD_TOLERANCE) -> None:
        if not (cycle_s > 0 and ipoc_per_cycle >= 1 and window >= 1 and tolerance > 0):
            raise ValueError("need cycle_s > 0, ipoc_per_cycle >= 1, window >= 1, tolerance > 0")
        self.cycle_ns = cycle_s * 1e9
        self.per_cycle = ipoc_per_cycle
        self.window = window
        self.tolerance = tolerance
        self.state = PENDING
        self.detail = ""  # what was observed, once decided
        self.decisions = 0  # windows judged (one per stream)
        self._last: tuple[int, int] | None = None
        self._steps: list[int] = []
        self._dts: list[int] = []

    @property
    def matched(self) -> bool:
        """True once the current stream matched the spec (motion allowed)."""
        return self.state == MATCH

    def observe(self, ipoc: int, t_ns: int) -> str:
        """Account one packet (its IPOC and a monotonic-enough time in ns); returns the state."""
        last = self._last
        self._last = (ipoc, t_ns)
        if self.state == MISMATCH or last is None:
            return self.state
        step = ipoc - last[0]
        if step <= 0 or step > RESTART_CYCLES * self.per_cycle:  # a new stream: judge it afresh
            self._steps.clear()
            self._dts.clear()
            if self.state == MATCH:
                self.state = PENDING
            return self.state
        if self.state == MATCH:
            return self.state
        self._steps.append(step)
        self._dts.append(t_ns - last[1])
        if len(self._steps) >= self.window:
            self._judge()
        return self.state

    def expected(self) -> str:
        """The spec, as the error message says it."""
        return f"IPOC +{self.per_cycle} every {self.cycle_ns / NS_PER_MS:g} ms"

    def _judge(self) -> None:
        steps, dts, k = self._steps, self._dts, self.per_cycle
        n = len(steps)
        on_grid = [(s // k, dt) for s, dt in zip(steps, dts, strict=True) if s % k == 0]
        single = sum(1 for s in steps if s == k)
        mode = statistics.mode(steps)
        per_cycle_ns = [dt / c for c, dt in on_grid]
        period = statistics.median(per_cycle_ns) if per_cycle_ns else statistics.median(dts) / (mode / k)
        seen = (f"IPOC +{mode} (most common of {n} steps) every {statistics.median(dts) / NS_PER_MS:.3g} ms"
                f" (median)")
        ratio = period / self.cycle_ns
        ok = (n - len(on_grid) <= MAX_OFF_GRID_SHARE * n and single >= MIN_SINGLE_SHARE * n
              and 1.0 / (1.0 + self.tolerance) <= ratio <= 1.0 + self.tolerance)
        self.decisions += 1
        self.detail = seen
        self.state = MATCH if ok else MISMATCH
        steps.clear()
        dts.clear()


class CycleGuard:
    """A :class:`CycleCheck` for one service: ``holding`` until matched, one report on a mismatch.

    ``report`` gets one line naming the expected and the observed cycle, once per process.
    """

    def __init__(self, service: str, cycle_s: float, ipoc_per_cycle: int,
                 report: Callable[[str], None], **check: float) -> None:
        self.service = service
        self.check = CycleCheck(cycle_s, ipoc_per_cycle, **check)  # type: ignore[arg-type]
        self.report = report
        self.reported = False
        self.held = 0  # packets or states seen while not matched

    @property
    def holding(self) -> bool:
        """True while the cycle is not (yet) confirmed: the service must not move the robot."""
        return self.check.state != MATCH

    def observe(self, ipoc: int, t_ns: int) -> bool:
        """Feed one packet or state; returns True when motion is allowed."""
        state = self.check.observe(ipoc, t_ns)
        if state == MATCH:
            return True
        self.held += 1
        if state == MISMATCH and not self.reported:
            self.reported = True
            self.report(self.message())
        return False

    def reason(self) -> str:
        """Why the service holds now (a veto's reason)."""
        return MISMATCH_REASON if self.check.state == MISMATCH else PENDING_REASON

    def message(self) -> str:
        """The one error line: expected against observed, and what the service does about it."""
        c = self.check
        return (f"{self.service}: the robot's cycle does not match the cell spec: expected {c.expected()}, "
                f"observed {c.detail}; holding (no motion) until restarted with the robot's cycle in the "
                f"cell spec (cell.yaml: cycle.cycle_s, cycle.ipoc_per_cycle)")

    def counters(self) -> dict[str, int]:
        """Health counters: the check's state (0 pending, 1 match, 2 mismatch) and held cycles."""
        return {"cycle_check": CHECK_STATES[self.check.state], "cycle_held": self.held}


def confirmation_cycles(counters: dict[str, int]) -> int:
    """Cycles a service held only while confirming a cycle that then matched (its ``cycle_held``
    once ``cycle_check`` is 1); 0 otherwise: after a mismatch every held cycle is a real hold. A run's
    summary leaves these out of its timing ratios, as a designed start-up hold, not a late pipeline."""
    return int(counters.get("cycle_held", 0)) if counters.get("cycle_check") == CHECK_STATES[MATCH] else 0


def report_to(health: Any, log: Callable[..., None] | None = None) -> Callable[[str], None]:
    """A ``report`` for :class:`CycleGuard`: the service's health (last error, not ok); then the
    service's structured log (``log``: stderr and its log key), or plain stderr without one."""

    def report(message: str) -> None:
        health.ok = False
        health.error(message)
        if log is not None:
            log("error", "cycle_mismatch", detail=message)
        else:
            print(message, file=sys.stderr, flush=True)

    return report
