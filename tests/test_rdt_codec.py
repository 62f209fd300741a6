"""The gateway's RDT and netft codecs against the byte layout of shared/protocols.md, by hand."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import ConfigError, from_mapping
from services.sensor_gw import netft, rdt
from services.sensor_gw.config import SensorGwConfig
from services.sensor_gw.gateway import Processor
from services.sensor_gw.netft import Calibration, NetFtError


def record_bytes(seq: int, ft: int, status: int, counts: tuple[int, ...]) -> bytes:
    """One record written out field by field: three u32 then six i32, big-endian."""
    out = seq.to_bytes(4, "big") + ft.to_bytes(4, "big") + status.to_bytes(4, "big")
    for c in counts:
        out += c.to_bytes(4, "big", signed=True)
    return out


def test_requests_are_eight_bytes_big_endian() -> None:
    assert rdt.encode_request(0x0002, 0) == bytes([0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0])
    assert rdt.encode_request(0x0000) == bytes([0x12, 0x34, 0, 0, 0, 0, 0, 0])
    assert rdt.encode_request(0x0003, 10) == bytes([0x12, 0x34, 0x00, 0x03, 0, 0, 0, 10])
    assert rdt.encode_request(0x0042) == bytes([0x12, 0x34, 0x00, 0x42, 0, 0, 0, 0])
    assert rdt.encode_request(0x0041, 0x01020304)[4:] == bytes([1, 2, 3, 4])
    assert rdt.decode_request(bytes([0x12, 0x34, 0, 2, 0, 0, 1, 0])) == (2, 256)
    with pytest.raises(rdt.RdtError):
        rdt.decode_request(bytes([0x43, 0x21, 0, 2, 0, 0, 0, 0]))
    with pytest.raises(rdt.RdtError):
        rdt.encode_request(0x10000)


def test_command_codes() -> None:
    assert (rdt.CMD_STOP, rdt.CMD_START_REALTIME, rdt.CMD_START_BUFFERED) == (0x0000, 0x0002, 0x0003)
    assert (rdt.CMD_RESET_THRESHOLD_LATCH, rdt.CMD_SET_SOFTWARE_BIAS) == (0x0041, 0x0042)
    assert rdt.RDT_PORT == 49152


def test_a_record_written_by_hand_decodes() -> None:
    counts = (1_500_000, -2_000_000, 2**31 - 1, -(2**31), 0, -1)
    data = record_bytes(0xFFFFFFFF, 123456, 0x80000001, counts)
    assert len(data) == 36
    (rec,) = rdt.decode_datagram(data)
    assert rec == rdt.Record(0xFFFFFFFF, 123456, 0x80000001, counts)
    assert rdt.encode_record(rec) == data


def test_buffered_datagram_holds_records_in_order() -> None:
    data = b"".join(record_bytes(i, 10 * i, 0, (i, -i, 0, 0, 0, 0)) for i in range(1, 41))
    recs = rdt.decode_datagram(data)
    assert [r.rdt_sequence for r in recs] == list(range(1, 41))
    assert recs[4].counts[:2] == (5, -5)


@pytest.mark.parametrize("n", [0, 1, 35, 37, 71, 36 * 41])
def test_wrong_lengths_are_refused(n: int) -> None:
    with pytest.raises(rdt.RdtError):
        rdt.decode_datagram(bytes(n))


def test_status_bits_named() -> None:
    assert rdt.Status.ERROR == 1 << 31 and rdt.Status.FT_OUT_OF_RANGE == 1 << 30
    assert rdt.Status.SIMULATED_ERROR == 1 << 28 and rdt.Status.MONITOR_LATCHED == 1 << 16
    assert rdt.Status.GAGE_OUT_OF_RANGE == 1 << 27 and rdt.Status.BUSY == 1 << 3
    assert rdt.status_names(0x80000001 | 1 << 7) == ["TEMPERATURE", "bit7", "ERROR"]
    assert rdt.is_error(1 << 31) and rdt.is_error(1 << 30) and rdt.is_error(1 << 2)
    assert not rdt.is_error(1 << 16)  # a latched monitor condition is not a measurement error
    assert not rdt.is_error(0)


CAL = Calibration(counts_per_n=1e6, counts_per_nm=1e6, counts_per_force=1e6, counts_per_torque=1e6,
                  force_units="N", torque_units="Nm")


def processor(**kw: object) -> Processor:
    return Processor(CAL, SensorGwConfig(**kw))  # type: ignore[arg-type]


def flat(messages: list) -> list:
    """Every record the messages carry, in order."""
    return [s for m in messages for s in m.samples()]


def test_processor_converts_and_marks_errors_invalid() -> None:
    p = processor()
    good = record_bytes(1, 7, 0, (1_500_000, -2_000_000, 10_000_000, 100_000, 200_000, -300_000))
    bad = record_bytes(2, 8, 1 << 31, (5_000_000,) * 6)
    (msg,) = p.drain([(good, 11), (bad, 12)])  # one message: the newest, and the one before
    w1, w2 = msg.samples()
    assert w1.valid and w1.force == (1.5, -2.0, 10.0) and w1.torque == pytest.approx((0.1, 0.2, -0.3))
    assert (w1.rdt_sequence, w1.ft_sequence, w1.recv_ns, msg.seq) == (1, 7, 11, 1)
    assert not w2.valid and w2.force == (0.0, 0.0, 0.0) and w2.status == 1 << 31
    assert p.invalid == 1


def test_every_new_record_is_published_in_messages_of_at_most_n_in_order() -> None:
    p = processor(max_samples_per_message=4)
    batch = [(record_bytes(i, i, 0, (i, 0, 0, 0, 0, 0)), i) for i in range(1, 4)]
    (m,) = p.drain(batch)
    assert m.rdt_sequence == 3 and [s.rdt_sequence for s in m.earlier] == [1, 2]
    batch = [(record_bytes(i, i, 0, (i, 0, 0, 0, 0, 0)), i) for i in range(4, 14)]  # a backlog of 10
    out = p.drain(batch)
    assert [len(m.samples()) for m in out] == [4, 4, 2] and [m.seq for m in out] == [2, 3, 4]
    assert [s.rdt_sequence for s in flat(out)] == list(range(4, 14))  # none skipped, none reordered
    assert p.published == 13 and p.messages == 4 and p.stats.lost == 0


def test_a_retired_setting_is_refused_with_what_to_write_now() -> None:
    with pytest.raises(ConfigError, match=r"\$\.backlog_records: no longer a setting: every record"):
        from_mapping({"backlog_records": 8}, SensorGwConfig, "sensor_gw.yaml")


def test_duplicates_and_late_records_are_not_published() -> None:
    p = processor()
    rec = {i: record_bytes(i, i, 0, (0,) * 6) for i in range(1, 5)}
    out = flat(p.drain([(rec[1], 0), (rec[3], 0), (rec[2], 0), (rec[3], 0), (rec[4], 0)]))
    assert [w.rdt_sequence for w in out] == [1, 3, 4]
    assert (p.stats.lost, p.stats.reordered, p.stats.duplicate) == (0, 1, 1)


def test_software_tare_averages_last_valid_samples() -> None:
    p = processor(tare_samples=4)
    assert not p.tare_software().ok  # not enough samples yet: refused, nothing guessed
    p.drain([(record_bytes(i, i, 0, (1_000_000 * i, 0, 0, 0, 0, 500_000)), 0) for i in range(1, 5)])
    assert p.tare_software().ok
    (w,) = p.drain([(record_bytes(5, 5, 0, (2_500_000, 0, 0, 0, 0, 500_000)), 0)])
    assert w.biased and w.force[0] == pytest.approx(0.0) and w.torque[2] == pytest.approx(0.0)
    assert p.clear_bias().ok and not p.biased


def test_no_automatic_tare_unless_configured() -> None:
    batch = [(record_bytes(i, i, 0, (3_000_000, 0, 0, 0, 0, 0)), 0) for i in range(1, 70)]
    assert not any(w.biased for w in processor().drain(batch))
    p = processor(tare_at_start=True, tare_samples=8)
    out = flat(p.drain(batch))  # the tare falls on the 8th record: the records after it are biased
    assert out[6].force[0] == pytest.approx(3.0) and out[8].force[0] == pytest.approx(0.0)
    assert p.biased and out[-1].force[0] == pytest.approx(0.0)


bad_length = st.binary(max_size=1500).filter(lambda b: len(b) == 0 or len(b) % 36 or len(b) > 1440)
any_bytes = st.one_of(st.binary(max_size=200), st.binary(min_size=36, max_size=36),
                      st.binary(min_size=1440, max_size=1500))


@settings(max_examples=300, deadline=None)
@given(st.lists(bad_length, max_size=8))
def test_malformed_datagrams_are_counted_and_the_next_good_one_is_used(garbage: list[bytes]) -> None:
    p = processor()
    good = record_bytes(1, 1, 0, (2_000_000, 0, 0, 0, 0, 0))
    out = p.drain([(g, 0) for g in garbage] + [(good, 0)])
    assert p.malformed == len(garbage) and p.records == 1
    assert len(out) == 1 and out[0].rdt_sequence == 1 and out[0].force[0] == 2.0


@settings(max_examples=300, deadline=None)
@given(st.lists(any_bytes, max_size=8))
def test_fuzzed_datagrams_never_crash(garbage: list[bytes]) -> None:
    # A 36-byte multiple of garbage is indistinguishable from records: it is decoded and counted
    # as records (its status decides validity); every other length is counted malformed.
    p = processor()
    out = flat(p.drain([(g, 0) for g in garbage]))
    ok = [g for g in garbage if g and len(g) % 36 == 0 and len(g) <= 1440]
    assert p.malformed == len(garbage) - len(ok)
    assert p.records == sum(len(g) // 36 for g in ok)
    for w in out:
        assert w.valid == (not rdt.is_error(w.status))
        assert all(abs(x) < 2**31 / 1e6 + 1 for x in (*w.force, *w.torque))


API = (b'<?xml version="1.0"?><netFTApi><prodname>Axia80-M20</prodname><cfgcpf>1000000</cfgcpf>'
       b"<cfgcpt>1000000</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu><cfgmr>500;500;900;20;20;20</cfgmr>"
       b"<comrdtrate>7812</comrdtrate></netFTApi>")


def test_netft_parse_axia_page() -> None:
    cal = netft.calibration_from_fields(netft.parse_fields(API))
    assert (cal.counts_per_n, cal.counts_per_nm, cal.product_name) == (1e6, 1e6, "Axia80-M20")
    assert cal.ranges_si == (500, 500, 900, 20, 20, 20) and cal.rdt_rate_hz == 7812


@pytest.mark.parametrize(
    ("fu", "tu", "per_n", "per_nm"),
    [("lbf", "lbf-in", 1 / 4.4482216152605, 1 / (4.4482216152605 * 0.0254)),
     ("kN", "N-mm", 1e-3, 1e3), ("N", "N-m", 1.0, 1.0)],
)
def test_netft_units_convert_to_si(fu: str, tu: str, per_n: float, per_nm: float) -> None:
    fields = {"cfgcpf": "1000", "cfgcpt": "2000", "scfgfu": fu, "scfgtu": tu}
    cal = netft.calibration_from_fields(fields)
    assert cal.counts_per_n == pytest.approx(1000 * per_n)
    assert cal.counts_per_nm == pytest.approx(2000 * per_nm)


@pytest.mark.parametrize(
    "fields",
    [{"cfgcpt": "1", "scfgfu": "N", "scfgtu": "Nm"},
     {"cfgcpf": "0", "cfgcpt": "1", "scfgfu": "N", "scfgtu": "Nm"},
     {"cfgcpf": "nan", "cfgcpt": "1", "scfgfu": "N", "scfgtu": "Nm"},
     {"cfgcpf": "1", "cfgcpt": "1", "scfgfu": "stone", "scfgtu": "Nm"},
     {"cfgcpf": "1", "cfgcpt": "1", "scfgfu": "N"}],
)
def test_netft_missing_or_unknown_is_refused(fields: dict[str, str]) -> None:
    with pytest.raises(NetFtError):
        netft.calibration_from_fields(fields)


HOSTILE = [
    b'<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">'
    b'<!ENTITY c "&b;&b;&b;&b;&b;&b;">]><netft><prodname>&c;</prodname></netft>',  # billion laughs
    b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><r><cfgcpf>&x;</cfgcpf></r>',
    b'<?xml version="1.0"?><!DOCTYPE r SYSTEM "http://127.0.0.1:1/evil.dtd"><r/>',
    b"<a>" * 100_000 + b"</a>" * 100_000,  # deep nesting
    b"<r>" + b"<x/>" * 10_000 + b"</r>",  # too many elements
    b"<r>" + b" " * (300 * 1024) + b"</r>",  # oversize
    b"<r><cfgcpf>1</cfgcpf",  # truncated
    b"\x00\xff garbage",
]


@pytest.mark.parametrize("xml", HOSTILE)
def test_hostile_xml_is_refused_clearly(xml: bytes) -> None:
    with pytest.raises(NetFtError):
        netft.parse_fields(xml)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.binary(max_size=400), st.text(max_size=400).map(str.encode),
                 st.integers(0, len(API)).map(lambda n: API[:n]),
                 st.tuples(st.integers(0, len(API)), st.binary(max_size=20))
                 .map(lambda t: API[:t[0]] + t[1] + API[t[0]:])))
def test_fuzzed_xml_gives_a_calibration_or_a_clear_error(xml: bytes) -> None:
    try:
        cal = netft.calibration_from_fields(netft.parse_fields(xml))
    except NetFtError as exc:
        assert str(exc)
    else:
        assert cal.counts_per_n > 0 and cal.counts_per_nm > 0


def test_independent_struct_layout_matches() -> None:
    # The same bytes through the stdlib with an independently written format string.
    data = record_bytes(5, 6, 7, (-1, 2, -3, 4, -5, 6))
    assert struct.unpack("!3L6l", data) == (5, 6, 7, -1, 2, -3, 4, -5, 6)
