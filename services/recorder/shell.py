"""The recorder's shell: Zenoh callbacks into a bounded deque, one writer thread into MCAP files.

Zenoh callbacks only append to a bounded deque (a full deque drops and counts, it never blocks
the cell); one writer thread drains it into :class:`recording.RecordingWriter`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

import zenoh

from common.bus import HealthState
from common.history import LateJoiner
from common.runner import Service
from recording import RecordingWriter, recording_summary
from services.recorder.config import RecorderConfig

SAMPLE, ALIVE, GONE = 0, 1, 2
WAKE_S = 0.05  # the writer thread drains the queue this often (one wake-up per batch, not per
# message), and wakes when the open chunk is due to close, so a kill -9 still loses at most chunk_max_s
TICK_EVERY = 256  # while draining a backlog, check the chunk age every this many messages
FAILURE_LOG_S = 10.0  # while the disk refuses writes, say so in the log this often (not per record)


class Intake:
    """The Zenoh side of the hand-off: a bounded deque the callbacks append to, and a drop count."""

    def __init__(self, limit: int) -> None:
        self.queue: deque[tuple[str, bytes, int, int]] = deque()
        self.limit = limit
        self.drops = 0
        self.deletes = 0
        self.reply_errors = 0

    def push(self, key: str, payload: bytes, kind: int) -> None:
        """Queue one item, or count it as dropped if the writer is too far behind."""
        if len(self.queue) >= self.limit:
            self.drops += 1
            return
        self.queue.append((key, payload, time.time_ns(), kind))

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Subscriber callback for every key of the cell."""
        if sample.kind != zenoh.SampleKind.PUT:
            self.deletes += 1
            return
        self.push(str(sample.key_expr), sample.payload.to_bytes(), SAMPLE)

    def on_alive(self, sample: zenoh.Sample) -> None:
        """Liveliness subscriber callback: PUT is a token appearing, DELETE one vanishing."""
        self.push(str(sample.key_expr), b"", ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE)

    def on_health_reply(self, reply: zenoh.Reply) -> None:
        """Health query callback: every good reply is recorded like a sample."""
        if reply.ok is None:
            self.reply_errors += 1
            return
        self.push(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), SAMPLE)


class WriterThread(threading.Thread):
    """Drains the intake into the writer until stopped and the queue is empty, then finishes the file."""

    def __init__(self, intake: Intake, writer: RecordingWriter, health: HealthState,
                 log: Callable[..., None] = lambda *a, **k: None) -> None:
        super().__init__(name="recorder-writer", daemon=True)
        self.intake = intake
        self.writer = writer
        self.health = health
        self.log = log
        self.stopping = threading.Event()
        self.write_errors = 0  # errors the writer did not contain (it contains file errors itself)
        self._failing_since: float | None = None  # when the writer began failing (monotonic)
        self._said_at = 0.0

    def watch_failure(self) -> None:
        """Say a failing disk once, then at most every FAILURE_LOG_S, and when writing works again."""
        w, now = self.writer, time.monotonic()
        if w.failed and self._failing_since is None:
            self._failing_since = self._said_at = now
            self.health.error(f"recording failed: {w.failed}")
            self.log("error", "write_failed", detail=w.failed, file_bytes=w.stats.file_bytes)
        elif w.failed and now - self._said_at >= FAILURE_LOG_S:
            self._said_at = now
            self.health.error(f"recording failed: {w.failed}; {w.stats.lost} records not recorded")
            self.log("error", "still_failing", detail=w.failed, lost=w.stats.lost,
                     for_s=round(now - (self._failing_since or now), 1))
        elif not w.failed and self._failing_since is not None:
            self.log("warn", "writing_again", lost=w.stats.lost,
                     after_s=round(now - self._failing_since, 1), file=str(w.current_path))
            self._failing_since = None

    def run(self) -> None:
        try:
            self._drain()
        finally:  # even if a bug ended the loop, the file gets its summary and footer
            try:
                self.writer.close()
            except OSError as exc:
                self.write_errors += 1
                self.health.error(f"finishing the file failed: {exc}")

    def _drain(self) -> None:
        q = self.intake.queue
        w = self.writer
        while True:
            n = 0
            while q:
                key, payload, recv_ns, kind = q.popleft()
                try:
                    if kind == SAMPLE:
                        w.write(key, payload, recv_ns)
                    else:
                        w.write_liveliness(key, kind == ALIVE, recv_ns)
                except OSError as exc:
                    self.write_errors += 1
                    self.health.error(f"write failed: {exc}")
                n += 1
                if n % TICK_EVERY == 0:
                    self._tick()
            self._tick()
            if self.stopping.is_set() and not q:
                break
            due = w.seconds_to_chunk_close()  # the open chunk closes on time, not a wake-up late
            self.stopping.wait(WAKE_S if due is None else min(WAKE_S, due))  # meanwhile: one batch

    def _tick(self) -> None:
        try:
            self.writer.tick()
        except OSError as exc:
            self.write_errors += 1
            self.health.error(f"chunk close failed: {exc}")
        self.watch_failure()



class RecorderShell:
    """The recorder wired to the service runner: intake, writer thread, late joiner, health."""

    def __init__(self, svc: Service, cfg: RecorderConfig, writer: RecordingWriter) -> None:
        self.svc, self.cfg, self.writer = svc, cfg, writer
        self.intake = Intake(cfg.queue_max)
        self.thread = WriterThread(self.intake, writer, svc.health, svc.log)
        self._last = (time.monotonic(), 0, 0)
        svc.health.extra = self._refresh
        # on the way out: after the subscribers below are undeclared, drain the queue, finish the file
        svc.on_exit(self._finish)
        # The live samples, and what the publishers' history caches hold (start-up logs, the last
        # seconds of the dataflow: what a late or restarted recorder missed), merged.
        self.joiner = LateJoiner(svc.session, svc.keys.all, self.intake.on_sample).declare()
        svc.on_exit(self.joiner.undeclare)
        svc.liveliness_subscriber(svc.keys.alive_all, self.intake.on_alive, inline=False)
        self.thread.start()

    def _finish(self) -> None:
        self.thread.stopping.set()
        if self.thread.ident is not None:
            self.thread.join()

    def _refresh(self, h: HealthState) -> None:
        s, intake, thread, ledger = self.writer.stats, self.intake, self.thread, self.joiner.ledger
        h.counters.update({
            "messages": s.messages, "payload_bytes": s.payload_bytes, "file_bytes": s.file_bytes,
            "drops": intake.drops, "undecodable": s.undecodable, "files": len(s.files),
            "chunks": s.chunks, "queue": len(intake.queue), "write_errors": thread.write_errors,
            "log_unparsed": s.log_unparsed, "health_reply_errors": intake.reply_errors,
            "history_recovered": ledger.recovered, "history_repeats": ledger.repeats,
            "missed": ledger.missed, "history_queries": self.joiner.queries,
            "history_reply_errors": self.joiner.reply_errors,
            "file_write_errors": s.write_errors, "lost": s.lost,
        })
        h.ok = thread.is_alive() and thread.write_errors == 0 and not self.writer.failed

    def run(self) -> None:
        """Until stopped: ask every service's health (recorded like a sample), keep the rates."""
        svc, cfg, intake, health = self.svc, self.cfg, self.intake, self.svc.health
        while not svc.wait(cfg.health_period_s):
            svc.session.get(svc.keys.health_all, intake.on_health_reply, timeout=cfg.health_period_s)
            now, s = time.monotonic(), self.writer.stats
            t0, messages, payload = self._last
            dt = max(now - t0, 1e-9)
            health.rates_hz["messages"] = (s.messages - messages) / dt
            health.rates_hz["payload_bytes"] = (s.payload_bytes - payload) / dt
            self._last = (now, s.messages, s.payload_bytes)
            if intake.drops:
                health.last_error = f"{intake.drops} samples dropped: writer behind"

    def summary(self) -> dict:
        """The one-line summary printed at the end."""
        out = recording_summary(self.writer.stats)
        out.update(drops=self.intake.drops, write_errors=self.thread.write_errors,
                   history_recovered=self.joiner.ledger.recovered, missed=self.joiner.ledger.missed)
        return out
