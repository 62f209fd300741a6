"""When sensor_gw publishes: once per robot cycle, just before the robot's next state is due.

The robot is the clock. The controller computes a command when a robot state arrives, with the
newest wrench it holds; a wrench message that comes just before that state is the freshest it can
use, and one message per cycle (carrying every record since the last) is a quarter of the wake-ups
and messages of one per 1 kHz record. sensor_gw therefore listens to robot/state (arrival times
only, nothing decoded) and publishes ``lead`` before the next state is due: the last state's
arrival plus the robot's cycle, which it learns as the median interval of recent states (a lost
packet is a double interval, and the median ignores it). Without states (no robot, robot_gw down)
it publishes every ``period``. Pure: times in, times out (monotonic ns).
"""

from __future__ import annotations

import statistics
from collections import deque

KEEP_INTERVALS = 15  # recent state intervals the cycle is learnt from
STALE_CYCLES = 3  # no state for this many cycles: free-running on ``period``
MIN_CYCLE_NS = 500_000  # intervals outside 0.5 ms .. 50 ms are not a robot cycle
MAX_CYCLE_NS = 50_000_000


class PublishClock:
    """The next publish time (monotonic ns), from the robot states' arrival times."""

    def __init__(self, period_ns: int, lead_ns: int) -> None:
        if not (period_ns > 0 and 0 <= lead_ns < period_ns):
            raise ValueError("need period > 0 and 0 <= lead < period")
        self.period = period_ns
        self.lead = lead_ns
        self.last_state: int | None = None
        self.intervals: deque[int] = deque(maxlen=KEEP_INTERVALS)

    def state_arrived(self, t_ns: int) -> None:
        """A robot state arrived at ``t_ns`` (called from a Zenoh thread: an int store and an append)."""
        last = self.last_state
        self.last_state = t_ns
        if last is not None and MIN_CYCLE_NS <= t_ns - last <= MAX_CYCLE_NS:
            self.intervals.append(t_ns - last)

    def cycle(self) -> int:
        """The robot's cycle as learnt (ns), or the free-running period."""
        return int(statistics.median(self.intervals)) if len(self.intervals) >= 3 else self.period

    def following(self, now_ns: int) -> bool:
        """Whether robot states are heard (else free-running)."""
        last = self.last_state
        return last is not None and now_ns - last < STALE_CYCLES * self.cycle()

    def due(self, after_ns: int) -> int:
        """The first publish time after ``after_ns`` (the last publish): ``lead`` before the next
        expected state, or ``period`` after the last publish when no state is heard."""
        last = self.last_state
        if last is None or not self.following(after_ns):
            return after_ns + self.period
        c = self.cycle()
        k = (after_ns + self.lead - last) // c + 1  # the first expected state whose lead point is later
        return last + k * c - self.lead
