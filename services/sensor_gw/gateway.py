"""The gateway's rule, without sockets or Zenoh: datagrams in, Wrench messages out.

One :meth:`Processor.drain` call per socket drain (once per robot cycle): every record goes
through the stream tracker (streams.py: which request it belongs to, by rdt_sequence and
ft_sequence); every new one is converted to SI (N, N m) and biased, and they go out together in
one Wrench message: the newest as the message's own fields, the others in ``earlier``, oldest
first (at most ``max_samples_per_message`` per message; a larger drain, after a stall, becomes
several messages in order). No record is skipped: the supervisor checks every one against the
force limits, and the newest is what the controller uses. A record whose status has an error bit
becomes ``valid=False`` with zero force and torque, so that a consumer that forgets to look at
``valid`` sees no push.
"""

from __future__ import annotations

import collections
import time

from common.messages import ZERO6, ForceSample, Reply, Vec6, Wrench
from services.sensor_gw.config import SensorGwConfig
from services.sensor_gw.netft import Calibration
from services.sensor_gw.rdt import RdtError, Record, decode_datagram
from services.sensor_gw.streams import Kind, StreamTracker


class Processor:
    """Counts, converts, biases and stamps the records of one sensor."""

    def __init__(self, cal: Calibration, cfg: SensorGwConfig, epoch_ns: int | None = None) -> None:
        self.cal = cal
        self.cfg = cfg
        self.epoch_ns = time.time_ns() if epoch_ns is None else epoch_ns
        self.n_per_count = 1.0 / cal.counts_per_n
        self.nm_per_count = 1.0 / cal.counts_per_nm
        self.error_mask = cfg.error_mask
        self.per_message = cfg.max_samples_per_message
        self.stats = StreamTracker()
        self.bias: Vec6 = ZERO6  # SI, subtracted from every valid sample (software tare)
        self.biased = False
        self.sensor_biased = False  # a 0x0042 went out: the sensor subtracts its own bias
        self.recent: collections.deque[Vec6] = collections.deque(maxlen=cfg.tare_samples)
        self.tare_pending = cfg.tare_at_start
        self.seq = 0
        self.datagrams = 0
        self.malformed = 0
        self.records = 0
        self.invalid = 0  # published with valid=False (error status bit)
        self.published = 0  # records published (each in one message, own or earlier)
        self.messages = 0  # Wrench messages made
        self.tares = 0
        self.last_error = ""
        self.last_status = 0

    def restart(self) -> None:
        """A new start request went out: the sensor will restart rdt_sequence at 1 when it acts on
        it (maybe late, after more records of the old request); old samples are not averaged."""
        self.stats.restart_requested()
        self.recent.clear()

    def decode(self, data: bytes) -> list[Record]:
        """The records of one datagram, or none if it is malformed (counted, reason kept)."""
        self.datagrams += 1
        try:
            return decode_datagram(data)
        except RdtError as exc:
            self.malformed += 1
            self.last_error = f"malformed datagram: {exc}"
            return []

    def drain(self, datagrams: list[tuple[bytes, int]]) -> list[Wrench]:
        """The Wrench messages to publish, in order, for one drain of (datagram, recv_ns) pairs:
        every new record, in messages of at most ``max_samples_per_message`` records."""
        fresh: list[ForceSample] = []
        observe = self.stats.observe
        for data, recv_ns in datagrams:
            for rec in self.decode(data):
                self.records += 1
                if observe(rec.rdt_sequence, rec.ft_sequence) is Kind.NEW:
                    fresh.append(self.sample(rec, recv_ns))
        n = self.per_message
        return [self.message(fresh[i:i + n]) for i in range(0, len(fresh), n)]

    def sample(self, rec: Record, recv_ns: int) -> ForceSample:
        """One record in SI, biased; invalid (zero force) if its status has an error bit."""
        self.published += 1
        self.last_status = status = rec.status
        if status & self.error_mask:
            self.invalid += 1
            return ForceSample(rec.ft_sequence, rec.rdt_sequence, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False,
                               status, recv_ns)
        c = rec.counts
        fn, tn = self.n_per_count, self.nm_per_count
        raw = (c[0] * fn, c[1] * fn, c[2] * fn, c[3] * tn, c[4] * tn, c[5] * tn)
        self.recent.append(raw)
        if self.tare_pending and len(self.recent) == self.recent.maxlen:
            self.tare_pending = False
            self.tare_software()
        b = self.bias
        return ForceSample(rec.ft_sequence, rec.rdt_sequence, (raw[0] - b[0], raw[1] - b[1], raw[2] - b[2]),
                           (raw[3] - b[3], raw[4] - b[4], raw[5] - b[5]), True, status, recv_ns)

    def message(self, samples: list[ForceSample]) -> Wrench:
        """One Wrench message: the newest sample as its own fields, the others as ``earlier``."""
        self.seq += 1
        self.messages += 1
        s = samples[-1]
        return Wrench(seq=self.seq, stamp_ns=time.time_ns(), force=s.force, torque=s.torque, valid=s.valid,
                      status=s.status, rdt_sequence=s.rdt_sequence, ft_sequence=s.ft_sequence,
                      recv_ns=s.recv_ns, biased=self.biased, earlier=tuple(samples[:-1]))

    def tare_software(self) -> Reply:
        """Bias = mean of the last ``tare_samples`` valid samples since the stream (re)started."""
        n, want = len(self.recent), self.recent.maxlen
        if n < want:
            return Reply(ok=False, detail=f"software tare needs {want} valid samples, have {n}")
        self.bias = tuple(sum(s[i] for s in self.recent) / n for i in range(6))  # type: ignore[assignment]
        self.biased = True
        self.tares += 1
        f, t = self.bias[:3], self.bias[3:]
        return Reply(ok=True, detail=f"software tare over {n} samples: force {f} N, torque {t} N m")

    def sensor_bias_sent(self) -> Reply:
        """The sensor's own bias (0x0042) was requested: drop the software bias so they do not add."""
        self.bias = ZERO6
        self.biased = self.sensor_biased = True
        self.tares += 1
        self.recent.clear()
        return Reply(ok=True, detail="sensor bias command 0x0042 sent (RDT has no acknowledgement; "
                                     "watch the next samples)")

    def clear_bias(self) -> Reply:
        """Forget the software bias (the sensor's own bias, if any, stays inside the sensor)."""
        self.bias = ZERO6
        self.biased = self.sensor_biased
        return Reply(ok=True, detail="software bias cleared" + (
            " (the sensor's own bias from 0x0042 stays until it is power-cycled or re-biased)"
            if self.sensor_biased else ""))


class Histogram:
    """Processing times in fixed 5 us bins up to 5 ms (O(1) per sample, so that a health query
    never sorts thousands of values while holding the GIL the cycle needs)."""

    BIN_MS = 0.005
    BINS = 1000

    __slots__ = ("bins", "max_ms", "n")

    def __init__(self) -> None:
        self.bins = [0] * (self.BINS + 1)  # the last bin holds everything above 5 ms
        self.n = 0
        self.max_ms = 0.0

    def add(self, ms: float) -> None:
        """Count one time, in ms."""
        i = int(ms / self.BIN_MS)
        self.bins[i if i < self.BINS else self.BINS] += 1
        self.n += 1
        if ms > self.max_ms:
            self.max_ms = ms

    def summary(self) -> dict[str, float]:
        """p50 and p99 (upper edge of their bin, so never optimistic), max and n, in ms."""
        out = {"p50": 0.0, "p99": 0.0, "max": self.max_ms, "n": float(self.n)}
        if not self.n:
            return out
        targets = [("p50", 0.50 * self.n), ("p99", 0.99 * self.n)]
        seen = 0
        for i, count in enumerate(self.bins):
            seen += count
            while targets and seen >= targets[0][1]:
                name = targets.pop(0)[0]
                out[name] = min(self.max_ms, (i + 1) * self.BIN_MS)
            if not targets:
                break
        return out
