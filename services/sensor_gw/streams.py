"""Which RDT request a record belongs to, from rdt_sequence *and* ft_sequence; exact counters.

Pure (no sockets, no clock). Why both numbers: rdt_sequence restarts at 1 with every start
request, so after a stall the held records of the old request and the first records of the new one
cannot be told apart by it alone (the old rule took a burst of old records for the new stream:
phantom losses, new records thrown away as stale or "reordered"). ft_sequence is the sensor's
internal sample counter since power-up, never reset by a request. Within one request both grow
together (``ft = offset + k * rdt``, ``k`` = internal samples per RDT record, >= 1 on a real
sensor); a new request starts at rdt 1 with ft further on, so it has another offset.

A *run* is the records of one request. Each record is matched to a run: its ft must lie between
the runs before and after it (runs follow one another in ft), its rdt and ft must move the same
way from the run's newest record (both forward, both back, or both equal) and, once ``k`` is
known, ft must be where ``k`` predicts. Inside its run the record goes through :class:`SeqStats`
(lost, reordered, duplicate, 2^32 wrap). Kinds:

- ``NEW``: ahead of every record of the newest run (or the first of a new run). Published.
- ``REORDERED`` / ``DUPLICATE`` / ``STALE``: as in seqstats.py, inside the newest run.
- ``SUPERSEDED``: a record of an older run that arrives after a newer run's records. Counted in its
  own run (a late one still fills a gap there), never published (it is older than what was).
- A record behind the newest run that matches no run is ``STALE``; ``resync_after`` of them in a
  row mean the sensor restarted its ft counter (power cycle): a new run starts there (``resyncs``).
- ``REPEATED``: rdt_sequence moves on in the newest run but ft_sequence does not (the sensor sent
  the same internal sample again, or its sample counter froze). Its rdt_sequence was received, so it
  is not lost; it is counted (``ft_repeats``), never published (consumers see no new sample and hold).

A record that matches no run and whose ft is ahead of the newest run begins a new run when its rdt
is not ahead of the newest run's (rdt restarted), or when taking it as a new request starting at 1
implies fewer lost records than taking it as the same request (across the 2^32 wrap). Otherwise it
is the same request with ft further on than k explains (``ft_jumps``: a sensor or stand-in that
paused its numbering). The one case told wrongly: a new request whose first records are lost, more
of them than the previous request delivered.

Counters (totals over runs): ``lost`` = sequence numbers below the highest received of their run
that have not arrived, including 1..first-1 of a run (every request starts at 1); records after
the last one received of a run cannot be known and are not counted. ``old_stream`` = records of
the run that was newest when a start request was sent, received after it and before the next run
(the held burst, and what the sensor sent before acting on the late request); they are the newest
force there is and are published. ``numbered`` = records the sensor numbered up to the highest
received, over all runs (= unique received + lost): the sensor's output, for a rate.
"""

from __future__ import annotations

import enum

from services.sensor_gw.seqstats import HALF, U32, SeqStats
from services.sensor_gw.seqstats import Kind as SeqKind

KEEP_RUNS = 8  # older runs remembered for late records (a run per start request acted upon)
MATCH_TICKS = 1.0  # ft ticks of slack when predicting a record's ft (the sensor's rounding)
K_SPAN_ERROR_TICKS = 2.0  # ft ticks of error on a k measured over a span (rounding at both ends)


class Kind(enum.IntEnum):
    """What one record turned out to be."""

    NEW = 0
    REORDERED = 1
    DUPLICATE = 2
    STALE = 3
    SUPERSEDED = 4
    REPEATED = 5


def sdiff(a: int, b: int) -> int:
    """a - b in serial arithmetic modulo 2^32, in [-2^31, 2^31)."""
    return ((a - b + HALF) % U32) - HALF


def ratio(ticks: int, records: int) -> tuple[float, float]:
    """ft ticks per record measured over ``records`` records, and its error per record (each end
    is off by up to one tick: the sensor's rounding of a ratio that need not be whole)."""
    return ticks / records, K_SPAN_ERROR_TICKS / records


def _sign(x: int) -> int:
    return (x > 0) - (x < 0)


class _Run:
    """The records of one request: its rdt bookkeeping and its newest (rdt, ft)."""

    __slots__ = ("anchor_ft", "anchor_rdt", "ft_high", "ft_low", "k", "rdt_high", "seq")

    def __init__(self, rdt: int, ft: int, first: int, window: int) -> None:
        # Resynchronising is the tracker's job, not the run's.
        self.seq = SeqStats(first=first, window=window, resync_after=U32)
        self.rdt_high, self.ft_high = rdt % U32, ft % U32
        self.anchor_rdt, self.anchor_ft = self.rdt_high, self.ft_high
        self.ft_low = self.ft_high  # lowest ft received: the next older run ended before it
        self.k: tuple[float, float] | None = None  # (ft ticks per record, its error), this run

    def advance(self, rdt: int, ft: int) -> None:
        """A NEW record of this run: it becomes the newest; k is measured from the anchor."""
        self.rdt_high, self.ft_high = rdt % U32, ft % U32
        span = sdiff(self.rdt_high, self.anchor_rdt)
        if span > 0:
            self.k = ratio(sdiff(self.ft_high, self.anchor_ft), span)

    def reanchor(self) -> None:
        """ft jumped inside this run (the sensor paused its numbering): measure k afresh."""
        self.anchor_rdt, self.anchor_ft = self.rdt_high, self.ft_high
        self.k = None


class StreamTracker:
    """Classifies the records of one sensor's successive requests; the counters are exact."""

    def __init__(self, first: int = 1, window: int = 4096, resync_after: int = 64,
                 pending_limit: int = 16384) -> None:
        self.first = first  # rdt_sequence expected first in the first run (1 for a new request)
        self.window = window
        self.resync_after = resync_after
        self.pending_limit = pending_limit  # old-stream records after which a request counts as unanswered
        self.runs: list[_Run] = []
        self.k: tuple[float, float] | None = None  # learned (ft ticks per record, error per record)
        self.restart_pending = False
        self._pending_records = 0
        self._stale_run = 0
        self.received = 0
        self.lost = 0
        self.reordered = 0
        self.duplicate = 0
        self.stale = 0
        self.superseded = 0
        self.old_stream = 0
        self.numbered = 0
        self.runs_seen = 0
        self.resyncs = 0
        self.ft_jumps = 0
        self.ft_repeats = 0
        self.unanswered_starts = 0

    def restart_requested(self) -> None:
        """A start request went out: the sensor will begin a new run at rdt 1, maybe late; until
        then, new records of the newest run are counted as ``old_stream`` (classification does not
        depend on it: a request can be lost, or acted on late)."""
        self.restart_pending = True
        self._pending_records = 0

    def observe(self, rdt: int, ft: int) -> Kind:
        """Classify one record by its (rdt_sequence, ft_sequence) and update the counters."""
        self.received += 1
        rdt, ft = rdt % U32, ft % U32
        if not self.runs:
            return self._new_run(rdt, ft, first=self.first)
        runs = self.runs
        newest = runs[-1]
        if self._matches(len(runs) - 1, rdt, ft):
            self._stale_run = 0
            return self._in_newest(newest, rdt, ft)
        for i in range(len(runs) - 2, -1, -1):
            if self._matches(i, rdt, ft):
                run = runs[i]
                self._stale_run = 0
                self._count(run, rdt, ft)
                if sdiff(rdt, run.rdt_high) > 0:
                    run.advance(rdt, ft)
                self.superseded += 1
                return Kind.SUPERSEDED
        dr, df = sdiff(rdt, newest.rdt_high), sdiff(ft, newest.ft_high)
        if dr > 0 and df <= 0 and sdiff(rdt, newest.seq.highest) > 0:
            # the newest request's next record(s), but its sample counter did not move: a repeat
            self._stale_run = 0
            self.ft_repeats += 1
            self._count(newest, rdt, ft)  # its rdt_sequence arrived: not lost
            return Kind.REPEATED
        if df > 0:
            self._stale_run = 0
            # rdt went back (or the newest run would have to skip more than a new request at 1):
            # a new request. Otherwise the same request with ft further on than k explains.
            if dr <= 0 or (rdt - 1) % U32 < dr - 1:
                return self._new_run(rdt, ft, first=1)
            self.ft_jumps += 1  # same request, ft moved on further than its records explain
            self._count(newest, rdt, ft)  # rdt ahead: NEW in its run
            newest.advance(rdt, ft)
            newest.reanchor()  # k is measured afresh, not across the jump
            self._pending_tick()
            return Kind.NEW
        self.stale += 1
        self._stale_run += 1
        if self._stale_run >= self.resync_after:
            self.resyncs += 1
            self.stale -= 1  # this one starts the new run instead
            self._stale_run = 0
            return self._new_run(rdt, ft, first=rdt)
        return Kind.STALE

    # --- helpers ---------------------------------------------------------------------------------
    def _matches(self, i: int, rdt: int, ft: int) -> bool:
        """Run i can hold this record: its ft lies between the runs before and after (runs follow
        each other in ft), rdt and ft move the same way from the run's newest record, and ft is
        where k puts it."""
        runs = self.runs
        if i > 0 and sdiff(ft, runs[i - 1].ft_high) <= 0:
            return False
        if i + 1 < len(runs) and sdiff(ft, runs[i + 1].ft_low) >= 0:
            return False
        run = runs[i]
        dr, df = sdiff(rdt, run.rdt_high), sdiff(ft, run.ft_high)
        m, g = run.k, self.k
        best = m if g is None or (m is not None and m[1] <= g[1]) else g  # the more precise one
        if _sign(dr) != _sign(df) and not (dr and not df and best is not None and best[0] < 1.0):
            return False
        if best is None:
            return True
        k, err = best
        return abs(df - k * dr) <= MATCH_TICKS + abs(dr) * err

    def _count(self, run: _Run, rdt: int, ft: int) -> SeqKind:
        """One record through its run's SeqStats; lost and numbered follow (kinds: the caller)."""
        if sdiff(ft, run.ft_low) < 0:
            run.ft_low = ft
        s = run.seq
        lost, high = s.lost, s.highest
        kind = s.observe(rdt)
        self.lost += s.lost - lost
        if kind is SeqKind.NEW:
            self.numbered += (s.highest - high) % U32
        return kind

    def _in_newest(self, run: _Run, rdt: int, ft: int) -> Kind:
        kind = self._count(run, rdt, ft)
        if kind is SeqKind.REORDERED:
            self.reordered += 1
        elif kind is SeqKind.DUPLICATE:
            self.duplicate += 1
        elif kind is SeqKind.NEW:
            run.advance(rdt, ft)
            self._learn(run)
            self._pending_tick()
            return Kind.NEW
        if kind is SeqKind.STALE:
            self.stale += 1
            return Kind.STALE
        return Kind.REORDERED if kind is SeqKind.REORDERED else Kind.DUPLICATE

    def _pending_tick(self) -> None:
        """A NEW record of the newest run: while a request is pending, it is an old-stream one."""
        if self.restart_pending:
            self.old_stream += 1
            self._pending_records += 1
            if self._pending_records >= self.pending_limit:
                self.restart_pending = False  # the request was lost: this run goes on
                self.unanswered_starts += 1

    def _learn(self, run: _Run) -> None:
        """The sensor's ft-per-record ratio: the most precise measurement so far."""
        if run.k is not None and (self.k is None or run.k[1] <= self.k[1]):
            self.k = run.k

    def _new_run(self, rdt: int, ft: int, first: int) -> Kind:
        run = _Run(rdt, ft, first, self.window)
        self._count(run, rdt, ft)
        self.runs.append(run)
        del self.runs[:-KEEP_RUNS]
        self.runs_seen += 1
        self.restart_pending = False
        self._pending_records = 0
        return Kind.NEW
