"""``hrc up``'s own read-only view of the running cell: liveliness, the supervisor's heartbeat, walls.

It subscribes only; what it saw goes into the run's summary (heartbeat gaps by the supervisor's
stamps and by arrival, wall-zone changes, latches, when each service came and went).
"""

from __future__ import annotations

import threading
import time

import zenoh

from common.bus import undeclare
from common.messages import Keys, SafetyStatus, Zone, decode_or_none
from core.units import NS_PER_S
from hrc.cell.summary import HEARTBEAT_GAP_S


def heartbeat_gap(last: tuple[float, SafetyStatus], st: SafetyStatus, now: float) -> dict | None:
    """The gap between two heartbeats as hrc up received them, or None if there is none to speak of.

    A gap is the supervisor's own (``stamp_gap_s``) only if it published nothing in between: the
    beats are consecutive (the same run, seq + 1) with stamps far apart. Beats that were published but
    never arrived (a skipped seq: the link to hrc up, e.g. a router that died) are ``beats_missed``;
    a restarted supervisor (a new epoch) is neither.
    """
    t_last, prev = last
    same_run = st.epoch == prev.epoch
    missed = st.seq - prev.seq - 1 if same_run else 0
    stamp_gap = (st.stamp_ns - prev.stamp_ns) / NS_PER_S
    if max(now - t_last, stamp_gap) <= HEARTBEAT_GAP_S:
        return None
    own = same_run and missed == 0
    return {"from_unix": round(t_last, 4), "to_unix": round(now, 4),
            "stamp_gap_s": round(stamp_gap, 4) if own else 0.0, "beats_missed": max(missed, 0),
            "supervisor_restarted": not same_run, "first_seq_after": st.seq, "ok_after": st.ok}


class CellWatch:
    """hrc up's own read-only view of the cell: liveliness, safety status, wall events."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.alive: set[str] = set()
        self.alive_log: list[tuple[float, str, bool]] = []  # (unix time, service, alive)
        self.lock = threading.Lock()
        self.latches = 0
        self.wall_events: list[dict] = []
        self._last_zones: tuple[int, ...] = ()
        self._was_latched = False
        self._last: tuple[float, SafetyStatus] | None = None  # the last beat: arrival (unix s) and itself
        self._gaps: list[dict] = []
        self.t0 = time.monotonic()
        self.subs = [
            session.liveliness().declare_subscriber(keys.alive_all, self._on_alive, history=True),
            session.declare_subscriber(keys.safety_status, self._on_status),
        ]

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        up = sample.kind == zenoh.SampleKind.PUT
        with self.lock:
            (self.alive.add if up else self.alive.discard)(name)
            self.alive_log.append((time.time(), name, up))

    def _on_status(self, sample: zenoh.Sample) -> None:
        st = decode_or_none(sample.payload.to_bytes(), SafetyStatus)
        if st is None:
            return
        with self.lock:
            now = time.time()
            if self._last is not None:
                gap = heartbeat_gap(self._last, st, now)
                if gap is not None:
                    self._gaps.append(gap)
            self._last = (now, st)
            zones = tuple(int(z) for z in st.zones)
            if zones and zones != self._last_zones:
                for i, z in enumerate(zones):
                    before = self._last_zones[i] if self._last_zones else 0
                    if z != before:
                        self.wall_events.append({"t_s": round(time.monotonic() - self.t0, 3),
                                                 "axis": ("x", "y", "z", "rx", "ry", "rz")[i],
                                                 "zone": Zone(z).name.lower()})
                self._last_zones = zones
            if st.latched and not self._was_latched:
                self.latches += 1
            self._was_latched = st.latched

    def gaps(self) -> list[dict]:
        """Stretches without a safety heartbeat longer than HEARTBEAT_GAP_S (call under lock)."""
        return list(self._gaps)

    def close(self) -> None:
        """Undeclare."""
        undeclare(*self.subs)
