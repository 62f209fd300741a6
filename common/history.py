"""Late joining: a recorder or monitor asks every history cache (common.bus.declare_history_publisher)
for what it holds, and merges that with the live stream without a repeat or a hole.

Each history publisher numbers its samples (Zenoh source info: publisher id and sequence number).
:class:`SourceLedger` is the pure rule: a live sample is kept unless the same (publisher, number)
already came from a cache; a cached one is kept only if it is older than the first live sample of
its publisher and was not kept before. Gaps in a publisher's live numbers are counted as missed.

zenoh-ext's advanced subscriber does this merge too, but it drops every cached sample older than a
live one it has already delivered; joining a running cell, live samples of a 250 Hz key often
arrive before the cache's reply, so it would lose exactly the seconds a restarted recorder needs.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

Source = tuple[str, int]  # (publisher's Zenoh id, entity id)
ADV_PUB = "@adv/pub"  # zenoh-ext: caches and their tokens live under <key>/@adv/pub/<zid>/<eid>/<meta>


@dataclass
class _State:
    first_live: int | None = None
    last_live: int | None = None
    replayed: set[int] = field(default_factory=set)


class SourceLedger:
    """Which samples of each numbered publisher to keep (pure; no Zenoh, no clock)."""

    def __init__(self) -> None:
        self._sources: dict[Source, _State] = {}
        self.missed = 0  # live numbers skipped: samples that reached neither us nor a cache reply
        self.recovered = 0  # samples kept from a cache
        self.repeats = 0  # samples dropped because we already had them

    def live(self, source: Source, sn: int) -> bool:
        """A live sample: True to keep it."""
        st = self._sources.setdefault(source, _State())
        if st.last_live is not None and sn > st.last_live + 1:
            self.missed += sn - st.last_live - 1
        if st.last_live is None or sn > st.last_live:
            st.last_live = sn
        if sn in st.replayed:
            self.repeats += 1
            return False
        if st.first_live is None:
            st.first_live = sn
        return True

    def cached(self, source: Source, sn: int) -> bool:
        """A sample from a cache's reply: True to keep it."""
        st = self._sources.setdefault(source, _State())
        if (st.first_live is not None and sn >= st.first_live) or sn in st.replayed:
            self.repeats += 1
            return False
        st.replayed.add(sn)
        self.recovered += 1
        return True

    def gone(self, source: Source) -> None:
        """The publisher left (its token vanished): forget it (memory stays bounded by live publishers)."""
        self._sources.pop(source, None)

    def __len__(self) -> int:
        return len(self._sources)


def source_of(sample: zenoh.Sample) -> tuple[Source, int] | None:
    """(publisher, sequence number) of a numbered sample, or None for a plain publisher's."""
    info = sample.source_info
    if info is None:
        return None
    sid = info.source_id
    return (str(sid.zid), int(sid.eid)), int(info.source_sn)


def source_of_token(key: str) -> Source | None:
    """The publisher a cache's liveliness token stands for (``.../@adv/pub/<zid>/<eid>/...``)."""
    _, sep, tail = key.partition(f"/{ADV_PUB}/")
    parts = tail.split("/")
    if not sep or len(parts) < 2 or not parts[1].isdigit():
        return None
    return parts[0], int(parts[1])


class LateJoiner:
    """The Zenoh side: a plain subscriber for the live stream, a liveliness subscriber that finds
    every cache (present now or appearing later) and a query to each, all merged by one ledger.

    ``push(key, payload)`` receives every sample to record; it is called from Zenoh's threads.
    """

    def __init__(self, session: zenoh.Session, key_expr: str, push: Callable[[zenoh.Sample], None],
                 query_timeout_s: float = 10.0) -> None:
        self.session = session
        self.key_expr = key_expr
        self.push = push
        self.timeout = query_timeout_s
        self.ledger = SourceLedger()
        self.queries = 0
        self.reply_errors = 0
        self._lock = threading.Lock()  # the ledger is touched by several Zenoh threads
        self.entities: list[object] = []

    def declare(self) -> LateJoiner:
        """Declare the subscribers (live first, so nothing falls between the reply and the stream)."""
        self.entities.append(self.session.declare_subscriber(self.key_expr, self.on_live))
        caches = self.key_expr.rstrip("*").rstrip("/") + f"/**/{ADV_PUB}/**"
        self.entities.append(self.session.liveliness().declare_subscriber(caches, self.on_cache_token,
                                                                          history=True))
        return self

    def _admits(self, sample: zenoh.Sample, judge: Callable[[Source, int], bool]) -> bool:
        """Whether the ledger's ``judge`` (live or cached) lets the sample through; one that names no
        source publisher always passes."""
        src = source_of(sample)
        if src is None:
            return True
        with self._lock:
            return judge(*src)

    def on_live(self, sample: zenoh.Sample) -> None:
        """Subscriber callback for the cell's keys."""
        if self._admits(sample, self.ledger.live):
            self.push(sample)

    def on_cache_token(self, sample: zenoh.Sample) -> None:
        """A cache appeared (ask it for everything it holds) or went away (forget its publisher)."""
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT:
            src = source_of_token(key)
            if src is not None:
                with self._lock:
                    self.ledger.gone(src)
            return
        self.queries += 1
        self.session.get(key, self.on_reply, accept_replies=zenoh.ReplyKeyExpr.ANY,
                         consolidation=zenoh.ConsolidationMode.NONE, timeout=self.timeout)

    def on_reply(self, reply: zenoh.Reply) -> None:
        """One cached sample (or an error) from a cache's reply."""
        sample = reply.ok
        if sample is None:
            self.reply_errors += 1
            return
        if not self._admits(sample, self.ledger.cached):
            return
        if zenoh.KeyExpr(self.key_expr).intersects(zenoh.KeyExpr(str(sample.key_expr))):
            self.push(sample)

    def undeclare(self) -> None:
        """Undeclare everything (already gone is not an error)."""
        for entity in reversed(self.entities):
            try:
                entity.undeclare()  # type: ignore[attr-defined]  # every entity zenoh declares has undeclare(); its stubs share no base class that says so
            except zenoh.ZError:
                continue
        self.entities.clear()
