"""Stream recognition: old-stream records after a stall and restart are told from the new stream by
ft_sequence, and every counter is exact (definitions in services/sensor_gw/streams.py).

The model below is a sensor written from shared/protocols.md, not from the tracker: successive
requests (runs) numbered 1..L by rdt_sequence, ft_sequence counting k ticks per record from
power-up and never reset, the next run starting some ticks after the last record of the previous
one. On the way: drops, duplicates, records delayed by 1-20 arrivals (also across a restart), and
a hold that releases everything at once (a burst). The gateway's start requests are placed between
the first arrival of one run and the first of the next, as a gateway sends them after a silence.
The expected counters come from the model's own knowledge of which run each record belongs to.
"""

from __future__ import annotations

import dataclasses
import itertools

from hypothesis import given, settings
from hypothesis import strategies as st

from services.sensor_gw.seqstats import U32
from services.sensor_gw.streams import Kind, StreamTracker

ACTIONS = st.sampled_from(["keep"] * 8 + ["drop", "dup", "delay"])


@dataclasses.dataclass
class Case:
    """Events in arrival order: ("rec", run, rdt, ft) or ("restart",), and the first rdt of run 0."""

    events: list[tuple]
    first: int


@st.composite
def sensor_traffic(draw: st.DrawFn) -> Case:
    k = draw(st.sampled_from([1, 1, 2, 3, 8]))  # internal samples per RDT record
    ft = draw(st.one_of(st.integers(0, 1000), st.integers(U32 - 3000, U32 - 1)))  # ft wraps too
    first = draw(st.one_of(st.just(1), st.integers(U32 - 40, U32 - 1)))  # rdt wraps in run 0
    n_runs = draw(st.integers(1, 5))
    produced: list[tuple[int, int, int]] = []  # (run, rdt, ft) in the order the sensor sent them
    run_heads: dict[int, int] = {}  # run -> ft of its first record
    for run in range(n_runs):
        run_heads[run] = ft % U32
        length = draw(st.integers(8, 150)) if run < n_runs - 1 else draw(st.integers(1, 150))
        start = first if run == 0 else 1
        if start != 1 and run < n_runs - 1:
            # A run that ends a few records short of the 2^32 wrap followed by a run whose first
            # records are lost is ambiguous (rdt 1 is then "ahead"); run 0 goes through the wrap.
            length = max(length, (U32 - start) + 8)
        for i in range(length):
            produced.append((run, (start + i) % U32, ft % U32))
            ft += k
        # The sensor acts on the next request a little later (at least one sample).
        ft += k * draw(st.integers(0, 40))
    arrivals: list[tuple[int, int, int]] = []
    pending: list[list] = []  # [arrivals left before release, record]

    def emit(rec: tuple[int, int, int]) -> None:
        arrivals.append(rec)
        for p in pending:
            p[0] -= 1
        for p in [p for p in pending if p[0] <= 0]:
            pending.remove(p)
            arrivals.append(p[1])

    dropped_first = False
    for rec in produced:
        act = draw(ACTIONS)
        # A run's first record may be lost but not delayed, and then its second one arrives: a
        # run whose every early record is late behind the next run's records is not told apart.
        head = rec[2] == run_heads[rec[0]]
        if head and act == "delay":
            act = "keep"
        if rec[2] == run_heads[rec[0]] + k and dropped_first:
            act = "keep"
        dropped_first = head and act == "drop"
        if act == "drop":
            continue
        if act == "delay":
            pending.append([draw(st.integers(1, 20)), rec])
            continue
        emit(rec)
        if act == "dup":
            arrivals.append(rec)
    arrivals.extend(p[1] for p in pending)
    # A start request goes out between the first arrival of run r-1 and the first of run r.
    events: list[tuple] = []
    firsts = {}
    for i, (run, _, _) in enumerate(arrivals):
        firsts.setdefault(run, i)
    seen_runs = sorted(firsts)
    restart_at = set()
    for a, b in itertools.pairwise(seen_runs):
        restart_at.add(draw(st.integers(firsts[a] + 1, firsts[b])))
    for i, rec in enumerate(arrivals):
        if i in restart_at:
            events.append(("restart",))
        events.append(("rec", *rec))
    return Case(events, first)


def expected(case: Case) -> dict[str, int]:
    """The counters, from the model's knowledge of each record's run."""
    out = dict.fromkeys(("new", "reordered", "duplicate", "superseded", "old_stream", "lost"), 0)
    got: dict[int, set[int]] = {}
    high: dict[int, int] = {}
    newest = -1
    pending = False
    for ev in case.events:
        if ev[0] == "restart":
            pending = True
            continue
        _, run, rdt, _ = ev
        first = case.first if run == 0 else 1
        pos = (rdt - first) % U32  # position in its run, 0-based
        if run > newest:
            newest, pending = run, False
        seen = got.setdefault(run, set())
        if run < newest:
            out["superseded"] += 1
        elif pos in seen:
            out["duplicate"] += 1
        elif pos < high.get(run, -1):
            out["reordered"] += 1
        else:
            out["new"] += 1
            if pending:
                out["old_stream"] += 1
        seen.add(pos)
        high[run] = max(high.get(run, -1), pos)
    out["lost"] = sum(high[r] + 1 - len(got[r]) for r in got)
    out["numbered"] = sum(high[r] + 1 for r in got)  # what the sensor numbered up to what arrived
    return out


def replay(case: Case) -> tuple[StreamTracker, list[tuple[int, int, int, Kind]]]:
    t = StreamTracker(first=case.first)
    kinds = []
    for ev in case.events:
        if ev[0] == "restart":
            t.restart_requested()
        else:
            kinds.append((ev[1], ev[2], ev[3], t.observe(ev[2], ev[3])))
    return t, kinds


@settings(max_examples=600, deadline=None)
@given(sensor_traffic())
def test_counters_are_exact_across_restarts_bursts_reorder_loss_and_wrap(case: Case) -> None:
    t, kinds = replay(case)
    want = expected(case)
    got = {"new": sum(k is Kind.NEW for *_, k in kinds), "reordered": t.reordered,
           "duplicate": t.duplicate, "superseded": t.superseded, "old_stream": t.old_stream,
           "lost": t.lost, "numbered": t.numbered}
    assert got == want
    assert t.stale == 0 and t.resyncs == 0 and t.ft_jumps == 0
    assert t.received == sum(ev[0] == "rec" for ev in case.events)


@settings(max_examples=300, deadline=None)
@given(sensor_traffic())
def test_published_records_never_go_back_in_time(case: Case) -> None:
    """What is published (NEW) is in ft order, and never a record of an older run than one already
    published: the force a consumer sees never jumps back to an old stream."""
    _, kinds = replay(case)
    last_run, last_ft = -1, None
    for run, _rdt, ft, kind in kinds:
        if kind is not Kind.NEW:
            continue
        assert run >= last_run
        if last_ft is not None:
            assert 0 < (ft - last_ft) % U32 < 1 << 31
        last_run, last_ft = run, ft


def stall_burst(old_len: int, held: int, act_late: int, new_len: int) -> list[tuple]:
    """The issue's stall: run 0 streams, the link holds `held` records and the start request, then
    delivers them at once; the sensor sends `act_late` more old records before the new run."""
    events: list[tuple] = []
    ft = 5000
    for i in range(1, old_len + 1):
        events.append(("rec", 0, i, ft))
        ft += 1
    events.append(("restart",))  # the gateway saw the silence and asked for a new stream
    for i in range(old_len + 1, old_len + held + act_late + 1):  # the burst, then the late act
        events.append(("rec", 0, i, ft))
        ft += 1
    ft += 20  # a few ms to act on the request
    for i in range(1, new_len + 1):
        events.append(("rec", 1, i, ft))
        ft += 1
    return events


def test_the_issue_stall_gives_no_phantom_loss_and_no_lost_new_records() -> None:
    case = Case(stall_burst(old_len=30_000, held=1_562, act_late=40, new_len=7_812), first=1)
    t, kinds = replay(case)
    assert (t.lost, t.stale, t.reordered, t.duplicate, t.superseded) == (0, 0, 0, 0, 0)
    assert t.old_stream == 1_562 + 40
    new_run = [k for run, _, _, k in kinds if run == 1]
    assert new_run == [Kind.NEW] * 7_812  # every record of the new stream is publishable
    assert t.numbered == 30_000 + 1_602 + 7_812


def test_a_lost_start_request_expires_and_is_counted() -> None:
    t = StreamTracker(pending_limit=100)
    for i in range(1, 51):
        t.observe(i, i)
    t.restart_requested()
    for i in range(51, 301):
        assert t.observe(i, i) is Kind.NEW
    assert t.old_stream == 100 and t.unanswered_starts == 1 and not t.restart_pending


def test_a_power_cycle_resets_ft_and_is_resynchronised() -> None:
    t = StreamTracker(resync_after=4)
    for i in range(1, 101):
        t.observe(i, 1_000_000 + i)
    t.restart_requested()
    kinds = [t.observe(i, 10 + i) for i in range(1, 7)]  # ft far behind: the sensor rebooted
    assert kinds[:3] == [Kind.STALE] * 3 and kinds[3:] == [Kind.NEW] * 3
    assert t.resyncs == 1 and t.stale == 3 and t.lost == 0


def test_ft_jump_without_a_request_is_the_same_stream() -> None:
    t = StreamTracker()
    for i in range(1, 101):
        t.observe(i, i)
    assert t.observe(101, 5_000) is Kind.NEW  # the sensor paused; its numbering went on
    assert t.observe(102, 5_001) is Kind.NEW
    assert (t.ft_jumps, t.lost, t.runs_seen) == (1, 0, 1)


def test_old_stream_ft_jump_while_a_restart_is_pending_is_not_a_new_run() -> None:
    """A paused old request (ft on, rdt still counting from 1,301) is not a new request: a new one
    could not have numbered 1,300 records in the 125 ms its ft moved."""
    t = StreamTracker()
    for i in range(1, 1301):
        t.observe(i, 4 * i)
    t.restart_requested()
    assert t.observe(1301, 4 * 1300 + 500) is Kind.NEW
    assert (t.lost, t.runs_seen, t.ft_jumps, t.old_stream) == (0, 1, 1, 1)
    assert t.observe(1, 4 * 1300 + 520) is Kind.NEW  # the new request
    assert (t.lost, t.runs_seen) == (0, 2)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(["ok", "drop", "repeat_ft", "duplicate"]), min_size=10, max_size=400),
       st.integers(1, 8))
def test_lost_is_exactly_the_sequence_numbers_never_received(events: list[str], k: int) -> None:
    """One request; each record arrives, is dropped on the way, arrives with the previous record's
    ft_sequence (a sensor that repeats a sample) or arrives twice. Before, a repeated ft was counted
    stale *and* lost, and 3 s of them as thousands lost: lost is the rdt numbers never received."""
    t = StreamTracker()
    received: set[int] = set()
    ft = 0
    repeats = 0
    for rdt, ev in enumerate(events, start=1):
        if ev == "drop":
            ft += k
            continue
        if ev == "repeat_ft" and rdt > 1:
            kind = t.observe(rdt, ft)  # the previous sample's counter again
            repeats += kind is Kind.REPEATED
        else:
            ft += k
            t.observe(rdt, ft)
            if ev == "duplicate":
                t.observe(rdt, ft)
        received.add(rdt)
    highest = max(received) if received else 0
    assert t.lost == len(set(range(1, highest + 1)) - received)
    assert t.stale == 0 and t.resyncs == 0 and t.runs_seen == (1 if received else 0)
    assert t.ft_repeats == repeats and t.numbered == highest


def test_three_seconds_of_one_repeated_sample_are_repeats_not_losses() -> None:
    t = StreamTracker()
    for r in range(1, 101):
        t.observe(r, 10 * r)
    kinds = {t.observe(r, 1000) for r in range(101, 3101)}  # 3 s at 1 kHz: the counter froze
    for r in range(3101, 3200):
        t.observe(r, 10 * r)
    assert kinds == {Kind.REPEATED}
    assert (t.lost, t.stale, t.resyncs, t.ft_repeats, t.numbered) == (0, 0, 0, 3000, 3199)
