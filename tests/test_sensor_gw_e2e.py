"""sensor_gw as a real process against the ATI stand-in over real UDP, HTTP and Zenoh."""

from __future__ import annotations

import contextlib
import math
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from common.bus import query_one
from common.messages import Health, Keys, Reply, Wrench, decode
from sim.ati import AtiStandIn, FaultPlan, constant
from tests import procs

pytestmark = pytest.mark.slow

BASE_CONFIG = "start_retry_s: 0.3\nhealth_window_s: 0.5\n"


def wait_for(pred: Callable[[], object], timeout: float, what: str) -> object:
    """Poll ``pred`` until it returns something truthy, or fail saying ``what`` did not happen."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = pred()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def records(msg: Wrench) -> list[Wrench]:
    """Every record a message carries, one Wrench each (with the message's seq and bias flag)."""
    return [Wrench(seq=msg.seq, stamp_ns=msg.stamp_ns, force=s.force, torque=s.torque, valid=s.valid,
                   status=s.status, rdt_sequence=s.rdt_sequence, ft_sequence=s.ft_sequence,
                   recv_ns=s.recv_ns, biased=msg.biased) for s in msg.samples()]


class Collector:
    """Every record published on the cell's key, decoded (one Wrench per record)."""

    def __init__(self, session: zenoh.Session, cell: str) -> None:
        self.items: list[Wrench] = []
        self.messages = 0
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(Keys(cell).wrench, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        w = decode(sample.payload.to_bytes(), Wrench)
        with self.lock:
            self.messages += 1
            self.items.extend(records(w))  # type: ignore[arg-type]

    def snapshot(self) -> list[Wrench]:
        with self.lock:
            return list(self.items)


def health(session: zenoh.Session, cell: str) -> Health | None:
    data = query_one(session, Keys(cell).health("sensor_gw"), timeout=1.0)
    return decode(data, Health) if data else None  # type: ignore[return-value]


def counter(session: zenoh.Session, cell: str, name: str) -> int:
    h = health(session, cell)
    return h.counters.get(name, 0) if h else 0


@contextlib.contextmanager
def sensor_gw_starter(tmp_path: Path, cell: str, endpoint: str, hub: zenoh.Session, base_config: str,
                      up_s: float = 60.0) -> Iterator[Callable[..., subprocess.Popen]]:
    """A function that starts sensor_gw against a stand-in (``base_config`` plus its own lines) and,
    if ``ready``, waits up to ``up_s`` for its health; every process is stopped by SIGTERM at the end."""
    started: list[subprocess.Popen] = []

    def start(standin: AtiStandIn, config: str = "", ready: bool = True) -> subprocess.Popen:
        cfg = tmp_path / f"gw{len(started)}.yaml"
        cfg.write_text(base_config + config)
        proc = procs.start(
            "services.sensor_gw", "--config", str(cfg), "--cell", cell, "--connect", endpoint,
            "--sensor", "127.0.0.1", "--rdt-port", str(standin.rdt_port),
            "--http-port", str(standin.http_port))
        started.append(proc)
        end = time.monotonic() + up_s  # start-up on a loaded 2-core machine took over 20 s once
        while ready and health(hub, cell) is None:
            if proc.poll() is not None or time.monotonic() > end:
                code, _, err = procs.stop(proc)
                raise AssertionError(f"sensor_gw did not come up (exit {code}): {err[-2000:]}")
        return proc

    try:
        yield start
    finally:
        for proc in started:
            procs.stop(proc)


@pytest.fixture
def gateway(tmp_path: Path, cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session
            ) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start sensor_gw against a stand-in with this file's base config."""
    with sensor_gw_starter(tmp_path, cell, zenoh_endpoint, zenoh_hub, BASE_CONFIG) as start:
        yield start


def profile(t: float) -> tuple[float, ...]:
    """A changing wrench so that a stale or mis-scaled sample shows."""
    return (20 * math.sin(3 * t), -15 * math.cos(2 * t), 40 + 5 * math.sin(t),
            0.5 * math.sin(t), -0.25, 0.1 * math.cos(5 * t))


def test_counts_equal_injected_faults_and_forces_match(gateway, zenoh_hub, cell) -> None:
    plan = FaultPlan(drop=frozenset({100, 101, 250}), duplicate=frozenset({150, 300, 301}),
                     reorder=frozenset({200, 400}), error=frozenset({120, 121, 350}),
                     malformed=frozenset({180, 320}))
    with AtiStandIn(rate_hz=1000, wrench_at=profile, noise_std=(0.3, 0.005), seed=7, faults=plan) as ati:
        got = Collector(zenoh_hub, cell)
        # This test counts faults: a host stall of 50 ms (the default silence) would restart the
        # stream, renumber it and apply the plan twice (a CI run saw two start requests); the
        # restart itself is test_silence_is_detected_and_the_stream_restarts's to test.
        proc = gateway(ati, "silence_timeout_s: 2.0\nstart_retry_s: 2.0\n")
        wait_for(lambda: counter(zenoh_hub, cell, "records") >= 600, 20, "600 records through the gateway")
        h = health(zenoh_hub, cell)
        assert h is not None and h.ok
        c = h.counters
        assert ati.sent["stream_requests"] == 1  # one request: the schedule applied exactly once
        assert c["lost"] == ati.injected["dropped"] == 3
        assert c["duplicate"] == ati.injected["duplicated"] == 3
        assert c["reordered"] == ati.injected["reordered"] == 2
        assert c["malformed"] == ati.injected["malformed"] == 2
        assert c["invalid"] == ati.injected["errors"] == 3
        assert c["stale"] == 0 and c["published"] == c["records"] - 3 - 2  # all but duplicates, reordered
        assert h.rates_hz["received"] > 500
        wrenches = got.snapshot()  # first: every record it holds was sent before the log is read
        sent = {ft: (seq, status, counts) for seq, ft, status, counts, _ in ati.sent_records()}
        assert proc.poll() is None
    assert len(wrenches) > 400
    by_seq = {w.rdt_sequence: w for w in wrenches}
    for seq in (120, 121, 350):
        assert not by_seq[seq].valid  # an error bit never yields a valid sample
    assert all(not w.valid for w in wrenches if w.status & (1 << 31))
    assert not (set(by_seq) & {100, 101, 250})
    seqs = [w.rdt_sequence for w in wrenches]
    assert seqs == sorted(seqs)  # published in order: late records are counted, not published
    compared = 0
    for w in wrenches:
        if not w.valid:
            continue
        seq, status, counts = sent[w.ft_sequence]
        assert seq == w.rdt_sequence and status == w.status
        for value, count in zip((*w.force, *w.torque), counts, strict=True):
            assert abs(value * 1_000_000 - count) <= 1.0  # within one count
        compared += 1
    assert compared > 400


def test_silence_is_detected_and_the_stream_restarts(gateway, zenoh_hub, cell) -> None:
    plan = FaultPlan(silence=((300, 0.5),), lose_starts=1)
    with AtiStandIn(rate_hz=1000, wrench_at=constant((1.0, 2.0, 3.0, 0.0, 0.0, 0.0)), faults=plan) as ati:
        got = Collector(zenoh_hub, cell)
        gateway(ati, "start_retry_s: 0.1\n")
        wait_for(lambda: counter(zenoh_hub, cell, "silences") >= 1, 20, "the silence to be detected")
        wait_for(lambda: ati.injected["silences"] == 1 and counter(zenoh_hub, cell, "restarts") >= 1,
                 10, "a restart request")
        n = len(got.snapshot())
        wait_for(lambda: len(got.snapshot()) > n + 200, 10, "samples after the silence")
        h = health(zenoh_hub, cell)
        assert h is not None and h.ok
        assert ati.injected["lost_starts"] == 1 and h.counters["start_requests"] >= 3
        assert ati.sent["stream_requests"] >= 2
    after = got.snapshot()[n:]
    assert after[0].rdt_sequence < 50  # a new request: rdt_sequence started again at 1
    assert all(w.valid and w.force == (1.0, 2.0, 3.0) for w in after)


def test_error_bits_from_out_of_range_are_never_valid(gateway, zenoh_hub, cell) -> None:
    with AtiStandIn(rate_hz=500, wrench_at=constant((0.0, 0.0, 950.0, 0.0, 0.0, 0.0))) as ati:
        got = Collector(zenoh_hub, cell)
        gateway(ati)
        wait_for(lambda: len(got.snapshot()) > 100, 20, "samples")
    ws = got.snapshot()
    assert all(not w.valid and w.force == (0.0, 0.0, 0.0) for w in ws)  # Fz 950 N > 900 N range
    assert all(w.status & (1 << 30) and w.status & (1 << 31) for w in ws)


def test_http_failure_without_config_refuses_to_start(gateway, zenoh_hub, cell) -> None:
    with AtiStandIn(rate_hz=500, http_enabled=False) as ati:
        got = Collector(zenoh_hub, cell)
        proc = gateway(ati, ready=False)
        code = proc.wait(timeout=20)
        _, err = proc.communicate()
        assert code == 3
        assert "refusing to publish" in err and "counts_per_force" in err
        assert ati.sent["stream_requests"] == 0 and not got.snapshot()


def test_http_failure_with_config_values_runs_on_them(gateway, zenoh_hub, cell) -> None:
    cfg = "counts_per_force: 1000\ncounts_per_torque: 2000\nforce_units: lbf\ntorque_units: lbf-in\n"
    with AtiStandIn(rate_hz=500, counts_per_force=1000, counts_per_torque=2000, force_units="lbf",
                    torque_units="lbf-in", wrench_at=constant((44.482216152605, 0, 0, 1.0, 0, 0)),
                    http_enabled=False) as ati:
        got = Collector(zenoh_hub, cell)
        gateway(ati, cfg)
        wait_for(lambda: len(got.snapshot()) > 50, 20, "samples on the config's calibration")
    w = got.snapshot()[-1]
    assert w.valid and w.force[0] == pytest.approx(44.482216152605, abs=1e-2)
    assert w.torque[0] == pytest.approx(1.0, abs=1e-3)


def test_tare_software_and_sensor(gateway, zenoh_hub, cell) -> None:
    load = (10.0, -4.0, 25.0, 0.3, -0.2, 0.1)
    with AtiStandIn(rate_hz=1000, wrench_at=constant(load)) as ati:
        got = Collector(zenoh_hub, cell)
        gateway(ati, "tare_samples: 50\n")
        wait_for(lambda: len(got.snapshot()) > 100, 20, "samples")
        assert not any(w.biased for w in got.snapshot())  # no automatic bias at start
        assert got.snapshot()[-1].force == pytest.approx(load[:3], abs=1e-6)
        reply = decode(query_one(zenoh_hub, Keys(cell).tare), Reply)
        assert reply.ok, reply.detail
        n = len(got.snapshot())
        wait_for(lambda: len(got.snapshot()) > n + 20, 5, "samples after the tare")
        w = got.snapshot()[-1]
        assert w.biased and max(abs(x) for x in (*w.force, *w.torque)) < 1e-6
        assert ati.sent["bias_commands"] == 0  # the default is the software bias

        reply = decode(query_one(zenoh_hub, Keys(cell).tare + "?mode=sensor"), Reply)
        assert reply.ok, reply.detail
        wait_for(lambda: ati.sent["bias_commands"] == 1, 5, "the 0x0042 command at the sensor")
        n = len(got.snapshot())
        wait_for(lambda: len(got.snapshot()) > n + 20, 5, "samples after the sensor bias")
        w = got.snapshot()[-1]
        assert w.biased and max(abs(x) for x in (*w.force, *w.torque)) < 1e-6
        bad = decode(query_one(zenoh_hub, Keys(cell).tare + "?mode=bogus"), Reply)
        assert not bad.ok and "unknown" in bad.detail


def test_sigterm_stops_the_stream_and_exits_cleanly(gateway, zenoh_hub, cell) -> None:
    with AtiStandIn(rate_hz=500) as ati:
        proc = gateway(ati)
        wait_for(lambda: ati.sent["records"] > 50, 20, "streaming")
        wait_for(lambda: health(zenoh_hub, cell), 5, "health")
        code, _, err = procs.stop(proc)
        assert code == 0, err
        assert ati.commands[-1] == (0x0000, 0) and not ati.streaming
        # The liveliness token is gone with the process.
        replies = list(zenoh_hub.liveliness().get(Keys(cell).alive("sensor_gw"), timeout=1.0))
        assert not [r for r in replies if r.ok is not None]
